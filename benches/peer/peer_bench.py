#!/usr/bin/env python3
"""Peer benchmark: uavtraj against the same NLP written in CasADi (Ipopt 3.14 + MUMPS).

For every case and N, interleaved in one process tree: `uavtraj solve --json --emit-iterates`
(ours, a subprocess), then CasADi from our initial point; then `uavtraj peer-sequence` (ours: a
cold solve and a warm receding-horizon sequence) and CasADi on the same sequence from the same
shifted primal points, warm-started with its own previous multipliers. Run it through
`scripts/bench-peer`.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import casadi as ca
import numpy as np

from nlp import Nlp
from scenario import ObstacleModel, Scenario, effective_radii

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
T_TOL = 1e-6

# (name, scenario file relative to the workspace, overrides of transcription.*)
CASES = [
    ("lab/paper/time", "scenarios/lab.toml", {"constraint": "paper", "cost": "time"}),
    ("lab/paper/reg", "scenarios/lab.toml", {"constraint": "paper", "cost": "regularized"}),
    ("lab/paper-sq/time", "scenarios/lab.toml", {"constraint": "paper-squared", "cost": "time"}),
    ("lab/paper-sq/reg", "scenarios/lab.toml",
     {"constraint": "paper-squared", "cost": "regularized"}),
    ("lab/segment/time", "scenarios/lab.toml", {"constraint": "segment", "cost": "time"}),
    ("lab/segment/reg", "scenarios/lab.toml", {"constraint": "segment", "cost": "regularized"}),
    ("lab --paper", "scenarios/lab.toml", {"paper": True}),
    ("static", "scenarios/static.toml", {}),
    ("two-obstacles", "scenarios/two-obstacles.toml", {}),
    ("waypoints", "scenarios/waypoints.toml", {}),
    ("moving-obstacle", "scenarios/moving-obstacle.toml", {}),
    ("box (no obstacle)", "benches/peer/scenarios/box.toml", {}),
]
# `ipopt::default_warm_options` merged with `planner::warm::default_options`: what our warm
# solves use. Only with --casadi-warm ours (a diagnostic; the benchmark leaves CasADi untuned).
OUR_WARM_OPTIONS = {
    "warm_start_bound_push": 1e-9, "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9, "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9, "mu_init": 1e-9, "tol": 1e-7,
    "min_refinement_steps": 0,
}
# `planner::planner::COLD_MU_INIT`: where our cold solves start the barrier. Only with
# --casadi-cold ours (a diagnostic: how much of the cold ratio is that option, not the code).
OUR_COLD_OPTIONS = {"mu_init": 0.01}
# Ipopt's defaults of `max_iter` and `max_cpu_time` (3.11 and 3.14 alike), the limits CasADi's
# side runs with; `--our-limits ipopt` gives them to ours.
IPOPT_MAX_ITER = 3000
IPOPT_MAX_CPU_TIME = 1e6
QUICK_CASES = ["lab/paper/time", "lab/segment/reg", "static", "two-obstacles",
               "box (no obstacle)"]

SHORT_STATUS = {
    "solve_succeeded": "ok", "Solve_Succeeded": "ok",
    "solved_to_acceptable_level": "acc", "Solved_To_Acceptable_Level": "acc",
    "maximum_iterations_exceeded": "maxit", "Maximum_Iterations_Exceeded": "maxit",
    "maximum_cpu_time_exceeded": "cpu", "Maximum_CpuTime_Exceeded": "cpu",
    "maximum_wall_time_exceeded": "wall", "Maximum_WallTime_Exceeded": "wall",
    "infeasible_problem_detected": "infeas", "Infeasible_Problem_Detected": "infeas",
    "restoration_failed": "restfail", "Restoration_Failed": "restfail",
    "search_direction_becomes_too_small": "smallstep",
    "Search_Direction_Becomes_Too_Small": "smallstep",
    "user_requested_stop": "stop", "User_Requested_Stop": "stop",
    "error_in_step_computation": "steperr", "Error_In_Step_Computation": "steperr",
    "invalid_number_detected": "nan", "Invalid_Number_Detected": "nan",
}
OK = {"ok", "acc"}
# Statuses of a solve stopped by its time limit (whose iteration count varies between runs).
TIME_CAPPED = {"cpu", "wall"}


def short(status: str) -> str:
    return SHORT_STATUS.get(status, status[:9])


def case_flags(over: dict) -> list[str]:
    flags = []
    if over.get("paper"):
        flags.append("--paper")
    if "constraint" in over:
        flags += ["--constraint", over["constraint"]]
    if "cost" in over:
        flags += ["--cost", over["cost"]]
    return flags


def run_ours(cmd: list[str]) -> dict:
    """Run uavtraj; exit 0 (converged) and 1 (not converged) both print the JSON."""
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode not in (0, 1) or not r.stdout.strip():
        raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}): {r.stderr.strip()}")
    return json.loads(r.stdout)


def none_to_inf(v, sign):
    return np.array([sign * math.inf if x is None else x for x in v])


def max_abs_diff(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    both = np.isfinite(a) & np.isfinite(b)
    if not np.array_equal(np.isfinite(a), np.isfinite(b)):
        return math.inf
    return float(np.max(np.abs(a[both] - b[both]))) if both.any() else 0.0


def models_diff(ours: list[dict], mine: list[ObstacleModel]) -> float:
    """Largest difference between our emitted predictions and the Python ones."""
    if len(ours) != len(mine):
        return math.inf
    worst = 0.0
    for d, m in zip(ours, mine):
        o = ObstacleModel.from_json(d)
        if o.kind != m.kind:
            return math.inf
        vals = [o.radius - m.radius, o.t_ref - m.t_ref, o.turn_rate - m.turn_rate]
        vals += [o.position[a] - m.position[a] for a in range(3)]
        vals += [o.velocity[a] - m.velocity[a] for a in range(3)]
        worst = max(worst, max(abs(v) for v in vals))
    return worst


class Peer:
    """CasADi's side of one case at one degree."""

    def __init__(self, scn: Scenario, degree: int, warm_options: dict | None = None,
                 cold_options: dict | None = None):
        t = time.perf_counter()
        self.nlp = Nlp(scn, degree, warm_options, cold_options)
        self.build_s = time.perf_counter() - t
        self.scn = scn

    def problem(self, start, t0):
        models = self.scn.predictions(t0)
        lbx, ubx = self.nlp.x_bounds(start, t0)
        return models, self.nlp.params(models, start, t0), lbx, ubx

    def solve(self, x0, par, lbx, ubx, lam=None):
        solver = self.nlp.warm if lam is not None else self.nlp.cold
        kw = dict(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=self.nlp.lbg, ubg=self.nlp.ubg)
        if lam is not None:
            kw.update(lam_x0=lam[0], lam_g0=lam[1])
        t = time.perf_counter()
        sol = solver(**kw)
        ms = (time.perf_counter() - t) * 1e3
        st = solver.stats()
        x = np.array(sol["x"]).ravel()
        return {
            "status": st["return_status"],
            "short": short(st["return_status"]),
            "iterations": int(st["iter_count"]),
            "ms": ms,
            "x": x,
            "T": self.nlp.total_time(x),
            "lam": (np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()),
        }


def check_against_ours(peer: Peer, it: dict, start, t0, models, lbx, ubx) -> dict:
    """Does the Python problem equal the one our side emitted?"""
    nlp = peer.nlp
    prob = it["problem"]
    return {
        "tau": max_abs_diff(it["tau"], nlp.cgl.nodes),
        "sizes": (it["num_variables"], it["num_constraints"]) == (
            nlp.layout.num_variables(), nlp.num_constraints),
        "x_bounds": max(max_abs_diff(none_to_inf(it["x_lower"], -1), lbx),
                        max_abs_diff(none_to_inf(it["x_upper"], 1), ubx)),
        "g_bounds": max(max_abs_diff(none_to_inf(it["g_lower"], -1), nlp.lbg),
                        max_abs_diff(none_to_inf(it["g_upper"], 1), nlp.ubg)),
        "obstacles": models_diff(prob["obstacles"], models),
        "radii": max_abs_diff(prob["effective_radii"], effective_radii(models, start, t0))
        if models else 0.0,
    }


def our_kkt(nlp, x, mult, par, lbx, ubx) -> float:
    """KKT stationarity residual of our point with our multipliers, in CasADi's functions."""
    lam_x = np.array(mult["z_upper"]) - np.array(mult["z_lower"])
    return nlp.kkt_residual(x, par, np.array(mult["mult_g"]), lam_x, lbx, ubx)


def check_ok(chk: dict) -> bool:
    return chk["sizes"] and all(chk[k] <= 1e-12 for k in
                                ("tau", "x_bounds", "g_bounds", "obstacles", "radii"))


def cold_case(uavtraj, name, path, over, n, extra, warm_options,
              repeats=1, cold_options=None) -> tuple[dict, Peer]:
    cmd = [uavtraj, "solve", os.path.join(ROOT, path), "--nodes", str(n), "--json",
           "--emit-iterates"] + case_flags(over) + extra
    ours = run_ours(cmd)
    # Repeats (--cold-repeats): the same solve in fresh processes; its time is the median, so
    # one sample caught by a busy host does not decide the ratio. The answer must not change,
    # except where the solve stopped at its time cap: there the iteration it stops at depends
    # on the machine's speed, and only the status must repeat.
    ours_ms = [ours["solve_time_ms"]]
    for _ in range(repeats - 1):
        again = run_ours(cmd)
        capped = short(ours["status"]) in TIME_CAPPED
        if again["status"] != ours["status"] or (
                not capped and again["iterations"] != ours["iterations"]):
            raise RuntimeError(f"repeat gave {again['iterations']} iterations, "
                               f"{again['status']}; first {ours['iterations']}, {ours['status']}")
        ours_ms.append(again["solve_time_ms"])
    it = ours["iterates"]
    degree = len(it["tau"]) - 1
    scn = Scenario(os.path.join(ROOT, path), {**over, "nodes": n})
    peer = Peer(scn, degree, warm_options, cold_options)
    start, t0 = it["problem"]["start"], it["problem"]["t0"]
    models, par, lbx, ubx = peer.problem(start, t0)
    chk = check_against_ours(peer, it, start, t0, models, lbx, ubx)
    x_ours = np.array(it["solution_x"])
    theirs = peer.solve(np.array(it["initial_x"]), par, lbx, ubx)
    theirs_ms = [theirs["ms"]]
    for _ in range(repeats - 1):
        theirs_ms.append(peer.solve(np.array(it["initial_x"]), par, lbx, ubx)["ms"])
    theirs["ms"] = statistics.median(theirs_ms)
    ours["solve_time_ms"] = statistics.median(ours_ms)
    nlp = peer.nlp
    row = {
        "case": name, "N": n, "degree": degree, "variables": nlp.layout.num_variables(),
        "constraints": nlp.num_constraints, "same_problem": check_ok(chk), "checks": chk,
        "ours": {
            "status": ours["status"], "short": short(ours["status"]),
            "iterations": ours["iterations"], "ms": ours["solve_time_ms"], "T": ours["T"],
            "viol": nlp.violation(x_ours, par, lbx, ubx),
            "viol_reported": ours["constraint_violation"],
            "clearance": nlp.clearance(x_ours, models),
            "clearance_reported": ours["min_clearance_m"],
            "objective": nlp.objective(x_ours, par),
            "objective_reported": ours["objective"],
            "kkt": our_kkt(nlp, x_ours, it["multipliers"], par, lbx, ubx),
            "linear_solver": it.get("linear_solver"), "ipopt": it.get("ipopt_version"),
            "ms_samples": ours_ms,
        },
        "casadi": {
            "status": theirs["status"], "short": theirs["short"],
            "iterations": theirs["iterations"], "ms": theirs["ms"], "T": theirs["T"],
            "viol": nlp.violation(theirs["x"], par, lbx, ubx),
            "clearance": nlp.clearance(theirs["x"], models),
            "objective": nlp.objective(theirs["x"], par),
            "kkt": nlp.kkt_residual(theirs["x"], par, *theirs["lam"][::-1], lbx, ubx),
            "build_s": peer.build_s,
            "ms_samples": theirs_ms,
        },
    }
    row["dT"] = theirs["T"] - ours["T"]
    row["max_abs_dx"] = float(np.max(np.abs(theirs["x"] - x_ours)))
    row["mirror_dx"] = mirror_distance(nlp, scn, x_ours, theirs["x"])
    row["ratio"] = ours["solve_time_ms"] / theirs["ms"] if theirs["ms"] > 0 else math.nan
    if abs(row["dT"]) > T_TOL:
        row["diagnosis"] = diagnose(peer, row, x_ours, theirs, par, lbx, ubx)
    row["_cold_lam"] = theirs["lam"]
    row["_initial_x"] = it["initial_x"]
    return row, peer


def mirror_distance(nlp, scn, xa, xb):
    """max |xa − mirror(xb)| for the mirror z ↦ z_lo + z_hi − z of the position box, when the
    problem is symmetric under it (box, route and every obstacle centre at mid height); else None.
    The two mirror images have the same T, so two solvers may pick either."""
    lo, hi = scn.position_box[0][2], scn.position_box[1][2]
    mid = 0.5 * (lo + hi)
    cl, cu = scn.control_box[0][2], scn.control_box[1][2]
    pts = scn.legs(scn.start) + [o.position(0.0) for o in scn.obstacles]
    if abs(cl + cu - 2 * mid) > 1e-12 or any(abs(p[2] - mid) > 1e-12 for p in pts):
        return None
    if any(o.velocity(0.0)[2] != 0.0 for o in scn.obstacles):
        return None
    lay = nlp.layout
    m = np.array(xb, dtype=float)
    for p in range(lay.phases):
        for i in range(lay.nodes):
            m[lay.x(p, i, 2)] = 2 * mid - m[lay.x(p, i, 2)]
            m[lay.u(p, i, 2)] = 2 * mid - m[lay.u(p, i, 2)]
    return float(np.max(np.abs(np.asarray(xa) - m)))


def diagnose(peer, row, x_ours, theirs, par, lbx, ubx) -> dict:
    """Why do the two T differ? Restart CasADi from our solution and compare objectives."""
    again = peer.solve(x_ours, par, lbx, ubx)
    o, c = row["ours"], row["casadi"]
    d = {
        "casadi_from_our_solution": {"short": again["short"], "T": again["T"],
                                     "iterations": again["iterations"]},
        "objective_ours": o["objective"], "objective_casadi": c["objective"],
    }
    feas_o = o["short"] in OK and o["viol"] < 1e-6
    feas_c = c["short"] in OK and c["viol"] < 1e-6
    if not (o["short"] in OK and c["short"] in OK):
        d["verdict"] = f"different status (ours {o['short']}, CasADi {c['short']})"
    elif abs(again["T"] - o["T"]) <= T_TOL and again["short"] in OK:
        d["verdict"] = ("two KKT points: CasADi started at our solution stays there "
                        f"({again['iterations']} it)")
    elif abs(again["T"] - c["T"]) <= T_TOL:
        d["verdict"] = "two KKT points; CasADi started at our solution moves to its own"
    else:
        d["verdict"] = "two KKT points; CasADi started at our solution moves elsewhere"
    d["both_feasible"] = feas_o and feas_c
    d["lower_objective"] = "ours" if o["objective"] < c["objective"] else "casadi"
    return d


def warm_case(uavtraj, name, path, over, n, extra, steps, peer: Peer, cold_row) -> dict:
    cmd = [uavtraj, "peer-sequence", os.path.join(ROOT, path), "--nodes", str(n),
           "--steps", str(steps)] + case_flags(over) + extra
    seq = run_ours(cmd)
    nlp = peer.nlp
    # CasADi's multipliers for step 1: its cold solve of the same problem from the same point.
    lam = cold_row["_cold_lam"] if cold_row["casadi"]["short"] in OK else None
    same_x0 = max_abs_diff(seq["cold"]["initial_x"], cold_row["_initial_x"]) == 0.0
    if not same_x0:
        models, par, lbx, ubx = peer.problem(seq["iterates"]["problem"]["start"], 0.0)
        r = peer.solve(np.array(seq["cold"]["initial_x"]), par, lbx, ubx)
        lam = r["lam"] if r["short"] in OK else None
    rows = []
    mismatch = 0.0
    for st in seq["steps"]:
        prob = st["problem"]
        start, t0 = prob["start"], prob["t0"]
        models, par, lbx, ubx = peer.problem(start, t0)
        mismatch = max(mismatch, models_diff(prob["obstacles"], models))
        if st.get("warm_x0") is not None:
            r = peer.solve(np.array(st["warm_x0"]), par, lbx, ubx, lam)
            kind = "warm" if lam is not None else "primal"
        else:
            r = peer.solve(np.array(st["cold_x0"]), par, lbx, ubx)
            kind = "cold"
        if r["short"] in OK:
            lam = r["lam"]
        x_ours = np.array(st["solution_x"])
        diag = None
        dT = r["T"] - st["T"]
        if abs(dT) > T_TOL and r["short"] in OK and short(st["status"]) in OK:
            again = peer.solve(x_ours, par, lbx, ubx)
            fo, fc = nlp.objective(x_ours, par), nlp.objective(r["x"], par)
            if again["short"] in OK and abs(again["T"] - st["T"]) <= T_TOL:
                verdict = "casadi stays at ours"
            elif abs(again["T"] - r["T"]) <= T_TOL:
                verdict = "casadi moves to its own"
            else:
                verdict = "casadi moves elsewhere"
            diag = {"verdict": verdict, "objective_ours": fo, "objective_casadi": fc,
                    "kkt_ours": our_kkt(nlp, x_ours, st["multipliers"], par, lbx, ubx),
                    "kkt_casadi": nlp.kkt_residual(r["x"], par, r["lam"][1], r["lam"][0],
                                                   lbx, ubx),
                    "viol_ours": nlp.violation(x_ours, par, lbx, ubx),
                    "viol_casadi": nlp.violation(r["x"], par, lbx, ubx),
                    "casadi_from_our_solution": {"short": again["short"], "T": again["T"]},
                    "lower": "ours" if fo < fc else "casadi"}
        rows.append({
            "diagnosis": diag,
            "step": st["step"], "t0": t0, "casadi_start": kind,
            "ours": {"short": short(st["status"]), "iterations": st["total_iterations"],
                     "ms": st["solve_time_ms"], "T": st["T"], "retried_cold": st["retried_cold"],
                     "warm": st["attempts"][0]["warm"],
                     "viol": nlp.violation(x_ours, par, lbx, ubx),
                     "clearance": nlp.clearance(x_ours, models)},
            "casadi": {"short": r["short"], "iterations": r["iterations"], "ms": r["ms"],
                       "T": r["T"], "viol": nlp.violation(r["x"], par, lbx, ubx),
                       "clearance": nlp.clearance(r["x"], models)},
            "dT": dT,
        })

    def side(k):
        xs = [r[k] for r in rows]
        ms = [x["ms"] for x in xs]
        return {
            "converged": sum(x["short"] in OK for x in xs),
            "mean_iterations": statistics.fmean(x["iterations"] for x in xs) if xs else math.nan,
            "median_ms": statistics.median(ms) if ms else math.nan,
            "worst_ms": max(ms) if ms else math.nan,
            "max_viol": max(x["viol"] for x in xs) if xs else math.nan,
            "min_clearance": min(x["clearance"] for x in xs) if xs else math.nan,
        }

    both = [r for r in rows if r["ours"]["short"] in OK and r["casadi"]["short"] in OK]
    out = {
        "case": name, "N": n, "degree": cold_row["degree"], "steps": len(rows),
        "ours": side("ours"), "casadi": side("casadi"),
        "ours_retried_cold": sum(r["ours"]["retried_cold"] for r in rows),
        "ours_started_cold": sum(not r["ours"]["warm"] for r in rows),
        "casadi_not_warm": sum(r["casadi_start"] != "warm" for r in rows),
        "max_abs_dT": max((abs(r["dT"]) for r in both), default=math.nan),
        "steps_dT_over_tol": sum(abs(r["dT"]) > T_TOL for r in both),
        "casadi_higher_T": sum(r["dT"] > T_TOL for r in both),
        "casadi_lower_T": sum(r["dT"] < -T_TOL for r in both),
        "verdicts": {v: sum(1 for r in rows if r["diagnosis"] and r["diagnosis"]["verdict"] == v)
                     for v in ("casadi stays at ours", "casadi moves to its own",
                               "casadi moves elsewhere")},
        "max_kkt_disagreeing": max((max(r["diagnosis"]["kkt_ours"], r["diagnosis"]["kkt_casadi"])
                                    for r in rows if r["diagnosis"]), default=None),
        "max_viol_disagreeing": max((max(r["diagnosis"]["viol_ours"],
                                         r["diagnosis"]["viol_casadi"])
                                     for r in rows if r["diagnosis"]), default=None),
        "prediction_mismatch": mismatch,
        "rows": rows,
    }
    c = out["casadi"]["median_ms"]
    out["ratio"] = out["ours"]["median_ms"] / c if c > 0 else math.nan
    return out


def fmt_g(v, w=9, p=3):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return f"{'-':>{w}}"
    if isinstance(v, float) and math.isinf(v):
        return f"{'inf':>{w}}"
    return f"{v:>{w}.{p}g}"


def print_cold(rows, out):
    out("Cold solves from our initial guess (ms: ours = solve_time_ms, CasADi = wall time "
        "around the solver call)")
    h = (f"{'case':<18} {'N':>3} {'deg':>3} | {'ours':<6} {'it':>4} {'ms':>8} {'T':>11} "
         f"{'viol':>8} {'clear':>8} | {'casadi':<6} {'it':>4} {'ms':>8} {'T':>11} {'viol':>8} "
         f"{'clear':>8} | {'dT':>9} {'ratio':>6}")
    out(h)
    out("-" * len(h))
    for r in rows:
        if "error" in r:
            out(f"{r['case']:<18} {r['N']:>3}     | error: {r['error']}")
            continue
        o, c = r["ours"], r["casadi"]
        flag = "" if r["same_problem"] else "  (!) problem mismatch"
        if "diagnosis" in r:
            flag += "  *"
        if r["max_abs_dx"] > 1e-4:
            m = r["mirror_dx"]
            flag += (f"  mirror image (|dx| {m:.0e})" if m is not None and m < 1e-4
                     else f"  |dx| {r['max_abs_dx']:.2g}")
        out(f"{r['case']:<18} {r['N']:>3} {r['degree']:>3} | {o['short']:<6} {o['iterations']:>4} "
            f"{o['ms']:>8.2f} {o['T']:>11.7f} {o['viol']:>8.1e} {o['clearance']:>8.4f} | "
            f"{c['short']:<6} {c['iterations']:>4} {c['ms']:>8.2f} {c['T']:>11.7f} "
            f"{c['viol']:>8.1e} {c['clearance']:>8.4f} | {r['dT']:>9.1e} {r['ratio']:>6.2f}{flag}")


def print_warm(rows, out, steps):
    out(f"Warm receding-horizon sequence: {steps} re-solves, 0.1 s apart, from the same shifted "
        "primal (conv = converged steps; it = mean iterations; ms = median, worst = max;")
    out(f"clear = min clearance over the steps; hi/lo = steps where CasADi's T is above/below "
        f"ours by > {T_TOL:g}; ratio = median ms ours/CasADi)")
    h = (f"{'case':<18} {'N':>3} {'deg':>3} | {'conv':>5} {'it':>5} {'ms':>8} {'worst':>8} "
         f"{'clear':>8} | {'conv':>5} {'it':>5} {'ms':>8} {'worst':>8} {'clear':>8} | "
         f"{'max|dT|':>8} {'hi/lo':>5} {'ratio':>6}")
    out(f"{'':<26} | {'ours':<39} | {'casadi':<39} |")
    out(h)
    out("-" * len(h))
    for r in rows:
        if "error" in r:
            out(f"{r['case']:<18} {r['N']:>3}     | error: {r['error']}")
            continue
        o, c = r["ours"], r["casadi"]
        notes = []
        if r["ours_retried_cold"]:
            notes.append(f"ours retried cold {r['ours_retried_cold']}x")
        if r["ours_started_cold"]:
            notes.append(f"ours started cold {r['ours_started_cold']}x")
        if r["casadi_not_warm"]:
            notes.append(f"casadi not warm {r['casadi_not_warm']}x")
        if r["prediction_mismatch"] > 1e-12:
            notes.append("(!) prediction mismatch")
        v = {k: n for k, n in r["verdicts"].items() if n}
        if v:
            notes.append(", ".join(f"{k} {n}" for k, n in v.items()))
        n = r["steps"]
        out(f"{r['case']:<18} {r['N']:>3} {r['degree']:>3} | {o['converged']:>2}/{n:<2} "
            f"{o['mean_iterations']:>5.1f} {o['median_ms']:>8.2f} {o['worst_ms']:>8.2f} "
            f"{o['min_clearance']:>8.4f} | {c['converged']:>2}/{n:<2} {c['mean_iterations']:>5.1f} "
            f"{c['median_ms']:>8.2f} {c['worst_ms']:>8.2f} {c['min_clearance']:>8.4f} | "
            f"{fmt_g(r['max_abs_dT'], 8, 2)} {r['casadi_higher_T']:>2}/{r['casadi_lower_T']:<2} "
            f"{r['ratio']:>6.2f}"
            + ("  " + "; ".join(notes) if notes else ""))


def casadi_ipopt_version() -> str:
    """The Ipopt version and linear solver CasADi uses (from Ipopt's banner)."""
    import contextlib
    import io
    x = ca.SX.sym("x")
    s = ca.nlpsol("v", "ipopt", {"x": x, "f": x * x}, {"print_time": False,
                                                      "ipopt.print_level": 5})
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        s(x0=1.0)
    for line in buf.getvalue().splitlines():
        if "Ipopt version" in line:
            return line.strip().removeprefix("This is ").rstrip(".")
    return "Ipopt (version unknown)"


def cpu_ticks():
    """(all, stolen) CPU ticks of the machine from /proc/stat's `cpu` line (as `uavtraj bench`
    reads them), or None where there is none."""
    try:
        with open("/proc/stat") as f:
            for line in f:
                fields = line.split()
                if fields and fields[0] == "cpu" and len(fields) >= 9:
                    ticks = [int(x) for x in fields[1:9]]
                    return sum(ticks), ticks[7]
    except (OSError, ValueError):
        pass
    return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--uavtraj", default=os.path.join(ROOT, "target", "release", "uavtraj"))
    ap.add_argument("--quick", action="store_true",
                    help=f"N = 8, 16, cases {', '.join(QUICK_CASES)}, 10 warm steps")
    ap.add_argument("--nodes", help="comma-separated N (default 8,16,32,64)")
    ap.add_argument("--cases", help="comma-separated substrings of case names (see --list)")
    ap.add_argument("--steps", type=int, help="warm re-solves per sequence (default 20)")
    ap.add_argument("--no-warm", action="store_true", help="cold solves only")
    ap.add_argument("--linear-solver", choices=["mumps", "builtin"],
                    help="our side's linear solver (default: the scenario's)")
    ap.add_argument("--our-max-time", type=float, metavar="S",
                    help="our side's CPU-time cap per solve (default: the scenario's, 1 s)")
    ap.add_argument("--our-limits", choices=["scenario", "ipopt"], default="scenario",
                    help="our side's iteration and CPU-time caps: the scenario's real-time ones "
                         "(default; the lab's: 500 cold, 100 warm, 1 s), or Ipopt's defaults, "
                         "the limits CasADi runs with (max_iter 3000, max_cpu_time 1e6 s) "
                         "(--our-max-time still wins over either)")
    ap.add_argument("--casadi-warm", choices=["default", "ours"], default="default",
                    help="CasADi's warm options: its defaults + warm_start_init_point (default), "
                         "or ours (mu_init 1e-9, tol 1e-7, pushes 1e-9, min_refinement_steps 0), "
                         "a diagnostic")
    ap.add_argument("--casadi-cold", choices=["default", "ours"], default="default",
                    help="CasADi's cold options: its defaults (default), or our mu_init 0.01 "
                         "(planner::planner::COLD_MU_INIT), a diagnostic")
    ap.add_argument("--cold-repeats", type=int, default=1, metavar="K",
                    help="solve each cold case K times on each side and compare medians "
                         "(default 1; 3 on a busy or virtual machine)")
    ap.add_argument("--json", metavar="FILE", help="write every number to FILE")
    ap.add_argument("--list", action="store_true", help="list the cases and exit")
    a = ap.parse_args(argv)
    if a.list:
        for name, path, over in CASES:
            print(f"{name:<18} {path} {case_flags(over)}")
        return 0
    nodes = [int(x) for x in a.nodes.split(",")] if a.nodes else (
        [8, 16] if a.quick else [8, 16, 32, 64])
    steps = a.steps if a.steps is not None else (10 if a.quick else 20)
    cases = CASES
    if a.quick and not a.cases:
        cases = [c for c in CASES if c[0] in QUICK_CASES]
    if a.cases:
        want = [w.strip() for w in a.cases.split(",")]
        cases = [c for c in CASES if any(w == c[0] or w in c[0] for w in want)]
        if not cases:
            print(f"no case matches {a.cases!r} (see --list)", file=sys.stderr)
            return 2
    # Our certificate refinement re-solves with inflated radii when a plan cuts a sphere between
    # nodes, and a failed solve is followed by an elastic re-solve: both a different NLP from
    # CasADi's. Off here, so both sides solve the same problem.
    # The direct solve from the shared initial point: the coarse start (solver.coarse_degree)
    # would begin ours elsewhere than the peer.
    extra = ["--max-refinements", "0", "--no-elastic", "--coarse-degree", "0"]
    if a.linear_solver:
        extra += ["--linear-solver", a.linear_solver]
    # uavtraj takes each flag once: --our-max-time replaces the CPU cap of --our-limits ipopt.
    if a.our_limits == "ipopt":
        extra += ["--max-iterations", str(IPOPT_MAX_ITER),
                  "--warm-max-iterations", str(IPOPT_MAX_ITER)]
    max_time = a.our_max_time if a.our_max_time is not None else (
        IPOPT_MAX_CPU_TIME if a.our_limits == "ipopt" else None)
    if max_time is not None:
        extra += ["--max-time", str(max_time)]
    warm_options = OUR_WARM_OPTIONS if a.casadi_warm == "ours" else None
    cold_options = OUR_COLD_OPTIONS if a.casadi_cold == "ours" else None
    if not os.access(a.uavtraj, os.X_OK):
        print(f"{a.uavtraj} is not executable; build it with "
              "`cargo build --release -p cli --bin uavtraj`", file=sys.stderr)
        return 2

    if a.cold_repeats < 1:
        print("--cold-repeats must be at least 1", file=sys.stderr)
        return 2
    # A full run takes minutes: find out now, not after it, that the JSON file cannot be
    # written (its folder, `out/`, is not in a fresh clone).
    if a.json:
        folder = os.path.dirname(os.path.abspath(a.json))
        try:
            os.makedirs(folder, exist_ok=True)
        except OSError as e:
            print(f"cannot create the folder of --json {a.json}: {e}", file=sys.stderr)
            return 2
        if not os.access(folder, os.W_OK) or (
                os.path.exists(a.json) and not os.access(a.json, os.W_OK)):
            print(f"cannot write --json {a.json}", file=sys.stderr)
            return 2
    out = print
    started = time.time()
    ticks_before = cpu_ticks()
    meta = {
        "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} CPUs",
        "python": platform.python_version(), "casadi": ca.__version__,
        "casadi_ipopt": casadi_ipopt_version(), "numpy": np.__version__,
        "nodes": nodes, "steps": steps, "casadi_warm_options": warm_options or "default",
        "casadi_cold_options": cold_options or "default",
        "cases": [c[0] for c in cases],
        "argv": sys.argv[1:], "our_max_time_s": a.our_max_time, "our_limits": a.our_limits,
        "cold_repeats": a.cold_repeats,
    }
    cold_rows, warm_rows = [], []
    for name, path, over in cases:
        for n in nodes:
            print(f"[{time.time() - started:7.1f} s] {name} N={n} cold", file=sys.stderr,
                  flush=True)
            try:
                row, peer = cold_case(a.uavtraj, name, path, over, n, extra, warm_options,
                                      a.cold_repeats, cold_options)
            except Exception as e:  # a failed case is reported, the run goes on
                cold_rows.append({"case": name, "N": n, "error": str(e)})
                continue
            cold_rows.append(row)
            if a.no_warm or steps == 0:
                continue
            print(f"[{time.time() - started:7.1f} s] {name} N={n} warm x{steps}",
                  file=sys.stderr, flush=True)
            try:
                warm_rows.append(warm_case(a.uavtraj, name, path, over, n, extra, steps, peer,
                                           row))
            except Exception as e:
                warm_rows.append({"case": name, "N": n, "error": str(e)})
    ours_meta = next((r["ours"] for r in cold_rows if "ours" in r), {})
    meta["ours_ipopt"] = ours_meta.get("ipopt")
    meta["ours_linear_solver"] = ours_meta.get("linear_solver")
    meta["wall_s"] = time.time() - started
    ticks_after = cpu_ticks()
    meta["steal_share"] = (
        (ticks_after[1] - ticks_before[1]) / (ticks_after[0] - ticks_before[0])
        if ticks_before and ticks_after and ticks_after[0] > ticks_before[0] else None)

    out(f"peer benchmark, {meta['date_utc']}, {meta['machine']}")
    limits = ("Ipopt's default limits" if a.our_limits == "ipopt"
              else "the scenario's iteration and time caps")
    out(f"ours: uavtraj, Ipopt {meta['ours_ipopt']}, linear solver {meta['ours_linear_solver']}"
        f", {limits} | CasADi {meta['casadi']}, {meta['casadi_ipopt']}, "
        + ("defaults" if warm_options is None else "OUR warm options (diagnostic)")
        + ("" if cold_options is None else ", OUR cold mu_init (diagnostic)"))
    out("")
    print_cold(cold_rows, out)
    diag = [r for r in cold_rows if "diagnosis" in r]
    if diag:
        out("")
        out(f"* |dT| > {T_TOL:g}:")
        for r in diag:
            d = r["diagnosis"]
            out(f"  {r['case']} N={r['N']}: {d['verdict']}; objective ours "
                f"{d['objective_ours']:.9g}, CasADi {d['objective_casadi']:.9g}; KKT residual "
                f"ours {r['ours']['kkt']:.1e}, CasADi {r['casadi']['kkt']:.1e}; CasADi from "
                f"our solution: {d['casadi_from_our_solution']['short']} T = "
                f"{d['casadi_from_our_solution']['T']:.9g}")
    bad = [r for r in cold_rows if "same_problem" in r and not r["same_problem"]]
    for r in bad:
        out(f"(!) {r['case']} N={r['N']}: the Python problem differs from ours: {r['checks']}")
    if warm_rows:
        out("")
        print_warm(warm_rows, out, steps)
        dis = [r for r in warm_rows if "rows" in r and r["max_kkt_disagreeing"] is not None]
        if dis:
            kkt = max(r["max_kkt_disagreeing"] for r in dis)
            viol = max(r["max_viol_disagreeing"] for r in dis)
            out(f"At every warm step with |dT| > {T_TOL:g} and both converged, both points are "
                f"KKT points of the CasADi NLP to {kkt:.1e} (stationarity, with each side's "
                f"own multipliers) and feasible to {viol:.1e}; 'casadi stays at ours' counts "
                "the steps where CasADi (defaults) started at our solution stays there.")
    steal = meta["steal_share"]
    out(f"\n({meta['wall_s']:.0f} s"
        + (f"; {100 * steal:.1f} % of the machine's CPU time stolen by its hypervisor"
           if steal is not None else "")
        + (f"; each cold time the median of {a.cold_repeats} solves" if a.cold_repeats > 1
           else "")
        + ")")
    if a.json:
        def clean(o):
            if isinstance(o, dict):
                return {k: clean(v) for k, v in o.items() if not k.startswith("_")}
            if isinstance(o, list):
                return [clean(v) for v in o]
            if isinstance(o, float) and not math.isfinite(o):
                return None
            if isinstance(o, (np.floating, np.integer)):
                return clean(o.item())
            return o
        text = json.dumps(clean({"meta": meta, "cold": cold_rows, "warm": warm_rows}), indent=1)
        try:
            with open(a.json, "w") as f:
                f.write(text)
            out(f"wrote {a.json}")
        except OSError as e:
            # Keep the run's numbers even if the file went away during the run.
            fd, spare = tempfile.mkstemp(prefix="peer-benchmark-", suffix=".json")
            with os.fdopen(fd, "w") as f:
                f.write(text)
            print(f"cannot write {a.json} ({e}); wrote {spare} instead", file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
