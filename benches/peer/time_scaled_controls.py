#!/usr/bin/env python3
"""Experiment (issue 14): does removing the bilinear T·(u − x) terms cut Ipopt's iterations?

The transcription's collocation rows `D x − T K (u − x) = 0` are bilinear in T and the nodes, so
the Hessian of the Lagrangian couples T with every node, and cold solves of the lab spend tens of
iterations under inertia correction. With w = T (u − x) in place of u the collocation and
velocity rows become linear (`D x − K w = 0`, `T v_L ≤ K w ≤ T v_U`); only the control box
(`T (u_L − x) ≤ w ≤ T (u_U − x)`), the obstacle rows and the cost (`Σ q_i |K w_i|² / T`, convex)
stay nonlinear. Both forms are solved here with CasADi + Ipopt (MUMPS) from our initial point
(`uavtraj solve --emit-iterates`, converted to w for the second form), and the iterations are
printed beside ours:

    benches/peer/time_scaled_controls.py [--nodes 8 16 32] [--cases lab/segment/reg static ...]

Run it from the virtualenv of `scripts/bench-peer` (it needs casadi and numpy) after
`cargo build --release -p cli -p hsl`. Result, 2026-12-21: the w form takes more iterations
than the u form on the default constraint and fewer on the paper's; see README *Performance*.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys

import casadi as ca
import numpy as np

from nlp import Nlp
from scenario import Scenario

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))

CASES = {
    "lab/segment/reg": ("scenarios/lab.toml", {}, []),
    "lab/segment/time": ("scenarios/lab.toml", {"cost": "time"}, ["--cost", "time"]),
    "lab/paper/time": ("scenarios/lab.toml", {"constraint": "paper", "cost": "time"},
                       ["--constraint", "paper", "--cost", "time"]),
    "lab/paper/reg": ("scenarios/lab.toml", {"constraint": "paper"}, ["--constraint", "paper"]),
    "static": ("scenarios/static.toml", {}, []),
    "two-obstacles": ("scenarios/two-obstacles.toml", {}, []),
    "waypoints": ("scenarios/waypoints.toml", {}, []),
    "moving-obstacle": ("scenarios/moving-obstacle.toml", {}, []),
    "box": ("benches/peer/scenarios/box.toml", {}, []),
}


class TimeScaledNlp(Nlp):
    """`Nlp` with w = T (u − x) in the u slots of the layout."""

    def __init__(self, scn, degree: int):
        X, P = self._symbols(scn, degree)
        lay = self.layout
        nn = lay.nodes
        K, D, q = scn.gains, self.cgl.d, self.cgl.quad
        g, glo, ghi = [], [], []

        def row(expr, lo, hi):
            g.append(expr)
            glo.append(lo)
            ghi.append(hi)

        f = 0
        for p in range(lay.phases):
            T = X[lay.t(p)]
            xs = lambda i, a, p=p: X[lay.x(p, i, a)]  # noqa: E731
            ws = lambda i, a, p=p: X[lay.u(p, i, a)]  # noqa: E731
            for i in range(nn):
                for a in range(3):
                    dx = sum(D[i, j] * xs(j, a) for j in range(nn) if D[i, j] != 0.0)
                    row(dx - K[a] * ws(i, a), 0.0, 0.0)
            vlo, vhi = list(scn.velocity_box[0]), list(scn.velocity_box[1])
            for i in range(nn):
                lo, hi = vlo, vhi
                if p == 0 and i == 0 and scn.initial_speed is not None:
                    sv = scn.start_velocity
                    lo = [max(vlo[a], sv[a] - scn.initial_speed[a]) for a in range(3)]
                    hi = [min(vhi[a], sv[a] + scn.initial_speed[a]) for a in range(3)]
                for a in range(3):
                    row(K[a] * ws(i, a) - hi[a] * T, -math.inf, 0.0)
                    row(K[a] * ws(i, a) - lo[a] * T, 0.0, math.inf)
            for i in range(nn):
                for a in range(3):
                    row(ws(i, a) + T * (xs(i, a) - scn.control_box[1][a]), -math.inf, 0.0)
                    row(ws(i, a) + T * (xs(i, a) - scn.control_box[0][a]), 0.0, math.inf)
            for expr, lo, hi in self._obstacle_rows(X, P, p):
                row(expr, lo, hi)
            if p + 1 < lay.phases:
                row(X[lay.s(p + 1)] - X[lay.s(p)] - T, 0.0, 0.0)
            f = f + T
            if scn.cost == "regularized" and scn.regularization > 0.0:
                for i in range(nn):
                    w2 = sum((K[a] * ws(i, a)) ** 2 for a in range(3))
                    f = f + w2 * (scn.regularization * q[i]) / T
        self.lbg, self.ubg = np.array(glo), np.array(ghi)
        G = ca.vertcat(*g)
        self.num_constraints = G.shape[0]
        quiet = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
        self.cold = ca.nlpsol("cold", "ipopt", {"x": X, "p": P, "f": f, "g": G}, quiet)

    def x_bounds(self, start, t0: float):
        lo, hi = Nlp.x_bounds(self, start, t0)
        lay = self.layout
        for p in range(lay.phases):
            for i in range(lay.nodes):
                for a in range(3):
                    lo[lay.u(p, i, a)], hi[lay.u(p, i, a)] = -math.inf, math.inf
        return lo, hi

    def from_u_form(self, x0: np.ndarray) -> np.ndarray:
        x, lay = x0.copy(), self.layout
        for p in range(lay.phases):
            T = x0[lay.t(p)]
            for i in range(lay.nodes):
                for a in range(3):
                    x[lay.u(p, i, a)] = T * (x0[lay.u(p, i, a)] - x0[lay.x(p, i, a)])
        return x


def compare(name: str, n: int) -> str:
    path, over, flags = CASES[name]
    cmd = [os.path.join(ROOT, "target/release/uavtraj"), "solve", os.path.join(ROOT, path),
           "--nodes", str(n), "--json", "--emit-iterates", "--max-refinements", "0"] + flags
    ours = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    it = ours["iterates"]
    scn = Scenario(os.path.join(ROOT, path), {**over, "nodes": n})
    start, t0 = it["problem"]["start"], it["problem"]["t0"]
    x0 = np.array(it["initial_x"])
    out = [f"ours {ours['iterations']:4d} (T {ours['T']:.5f})"]
    for cls in (Nlp, TimeScaledNlp):
        nlp = cls(scn, n)
        models = scn.predictions(t0)
        par = nlp.params(models, start, t0)
        lbx, ubx = nlp.x_bounds(start, t0)
        start_x = nlp.from_u_form(x0) if cls is TimeScaledNlp else x0
        sol = nlp.cold(x0=start_x, p=par, lbx=lbx, ubx=ubx, lbg=nlp.lbg, ubg=nlp.ubg)
        st = nlp.cold.stats()
        x = np.array(sol["x"]).ravel()
        label = "u form" if cls is Nlp else "w form"
        out.append(f"{label} {st['iter_count']:4d} {st['return_status'][:15]:15s} "
                   f"(T {nlp.total_time(x):.5f})")
    return " | ".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nodes", type=int, nargs="+", default=[8, 16, 32])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    args = ap.parse_args(argv)
    for name in args.cases:
        for n in args.nodes:
            print(f"{name:18s} N = {n:2d}: {compare(name, n)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
