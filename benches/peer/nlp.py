"""The uavtraj NLP written independently in CasADi.

Mirrors, row by row, `planner/src/transcription.rs` and `planner/src/collocation.rs` (variables, bounds, collocation, velocity
rows, obstacle rows, phase chaining, cost), `planner/src/constraints.rs` (the three obstacle
constraint variants, the node constraint, the regularization), `planner/src/cgl.rs` (nodes,
differentiation matrix, Clenshaw–Curtis weights) and `planner/src/obstacle.rs` (predictions at
t_i = S + τ_i T). Obstacle predictions and the effective radii are parameters, so one solver
object serves a whole receding-horizon sequence.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from scenario import ObstacleModel, effective_radii, turn_integrals

# planner/src/transcription.rs
MIN_PHASE_DURATION = 1e-2
MAX_PHASE_DURATION = 1e4
# parameters per obstacle: position (3), velocity (3), t_ref, effective radius
PARAMS_PER_OBSTACLE = 8


class Cgl:
    """CGL nodes of degree n on [0, 1], ascending, with D, barycentric and CC weights."""

    def __init__(self, n: int):
        self.n = n
        m = n + 1
        self.nodes = np.array([self._node(n, i) for i in range(m)])
        self.bary = np.array(
            [(0.5 if i in (0, n) else 1.0) * (1.0 if i % 2 == 0 else -1.0) for i in range(m)]
        )
        d = np.zeros((m, m))
        for i in range(m):
            off = []
            for j in range(m):
                if i != j:
                    # τ_i − τ_j without cancellation
                    diff = math.sin(math.pi * (i + j) / (2 * n)) * math.sin(
                        math.pi * (i - j) / (2 * n)
                    )
                    d[i, j] = (self.bary[j] / self.bary[i]) / diff
                    off.append(d[i, j])
            off.sort(key=abs)
            d[i, i] = -sum(off)
        self.d = d
        self.quad = self._clenshaw_curtis(n)

    @staticmethod
    def _node(n: int, i: int) -> float:
        if 2 * i == n:
            return 0.5
        if 2 * i < n:
            s = math.sin(math.pi * i / (2 * n))
            return s * s
        s = math.sin(math.pi * (n - i) / (2 * n))
        return 1.0 - s * s

    @staticmethod
    def _clenshaw_curtis(n: int) -> np.ndarray:
        """Trefethen's clencurt, halved for [0, 1]."""
        w = np.zeros(n + 1)
        even = n % 2 == 0
        end = 1.0 / (n * n - 1.0) if even else 1.0 / (n * n)
        w[0] = w[n] = end
        for i in range(1, n):
            th = math.pi * i / n
            v = 1.0
            if even:
                for k in range(1, n // 2):
                    v -= 2.0 * math.cos(2 * k * th) / (4.0 * k * k - 1.0)
                v -= math.cos(n * th) / (n * n - 1.0)
            else:
                for k in range(1, (n - 1) // 2 + 1):
                    v -= 2.0 * math.cos(2 * k * th) / (4.0 * k * k - 1.0)
            w[i] = 2.0 * v / n
        return 0.5 * w

    def interpolate(self, values: np.ndarray, tau: float) -> np.ndarray:
        """Barycentric interpolation of node values (rows) at tau."""
        diff = tau - self.nodes
        hit = np.nonzero(diff == 0.0)[0]
        if hit.size:
            return values[hit[0]]
        c = self.bary / diff
        return (c @ values) / c.sum()


class Layout:
    """`planner::transcription::Layout`."""

    def __init__(self, nodes: int, phases: int):
        self.nodes = nodes
        self.phases = phases

    def phase_len(self):
        return 6 * self.nodes + 2

    def num_variables(self):
        return self.phases * self.phase_len()

    def x(self, p, i, a):
        return p * self.phase_len() + 3 * i + a

    def u(self, p, i, a):
        return p * self.phase_len() + 3 * self.nodes + 3 * i + a

    def t(self, p):
        return p * self.phase_len() + 6 * self.nodes

    def s(self, p):
        return p * self.phase_len() + 6 * self.nodes + 1


def _position_at(kind: str, omega: float, par, t):
    """Symbolic predicted centre at (symbolic) time t; par = [p(3), v(3), t_ref, R]."""
    p, v, t_ref = par[0:3], par[3:6], par[6]
    dt = t - t_ref
    if kind == "static":
        return [p[0], p[1], p[2]]
    if kind == "constant-velocity":
        return [dt * v[0] + p[0], dt * v[1] + p[1], dt * v[2] + p[2]]
    s, c = turn_integrals(omega, dt, ca.sin)
    return [s * v[0] - c * v[1] + p[0], c * v[0] + s * v[1] + p[1], dt * v[2] + p[2]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _sub(a, b):
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def segment_value(variant, a, b, radius, delta, eps):
    """`constraints::segment_value` (value ≤ 0 for every variant)."""
    e = _sub(b, a)
    s = -_dot(a, e) / (_dot(e, e) + eps * eps)

    def closest(s):
        return [a[0] + s * e[0], a[1] + s * e[1], a[2] + s * e[2]]

    gate = ca.tanh(s / delta) - ca.tanh((s - 1.0) / delta)
    if variant == "paper":
        c = closest(s)
        d = ca.sqrt(_dot(c, c) + eps * eps)
        return gate * (radius - d) * 0.5
    if variant == "paper-squared":
        c = closest(s)
        return gate * (radius * radius - _dot(c, c)) * 0.5
    if variant == "segment":
        sc = ca.if_else(s < 0.0, 0.0, ca.if_else(s > 1.0, 1.0, s))
        c = closest(sc)
        return radius * radius - _dot(c, c)
    raise ValueError(f"unknown constraint variant {variant}")


class Nlp:
    """The transcription of a scenario at `degree`, as CasADi functions and a solver pair."""

    def _symbols(self, scn, degree: int):
        """Sets the scenario, nodes, layout and predictions; returns the variables X and the
        obstacle parameters P."""
        self.scn = scn
        self.cgl = Cgl(degree)
        self.layout = lay = Layout(degree + 1, len(scn.waypoints) + 1)
        self.kinds = [scn.predictor] * len(scn.obstacles)
        self.omegas = [o.turn_rate() if scn.predictor == "turn-rate" else 0.0
                       for o in scn.obstacles]
        X = ca.SX.sym("x", lay.num_variables())
        P = ca.SX.sym("p", max(1, PARAMS_PER_OBSTACLE * len(scn.obstacles)))
        return X, P

    def _obstacle_rows(self, X, P, p: int):
        """The obstacle rows of phase p, (expression, lower, upper): every segment constraint,
        then every node constraint (the start node of the first phase excepted)."""
        scn, lay, tau = self.scn, self.layout, self.cgl.nodes
        nn = lay.nodes
        T, S = X[lay.t(p)], X[lay.s(p)]

        def node(i):
            return [X[lay.x(p, i, a)] for a in range(3)]

        for k in range(len(scn.obstacles)):
            par = P[PARAMS_PER_OBSTACLE * k: PARAMS_PER_OBSTACLE * (k + 1)]
            radius = par[7]
            pos = lambda t, k=k, par=par: _position_at(  # noqa: E731
                self.kinds[k], self.omegas[k], par, t)
            for i in range(nn - 1):
                a_ = _sub(node(i), pos(S + T * tau[i]))
                b_ = _sub(node(i + 1), pos(S + T * tau[i + 1]))
                yield (segment_value(scn.constraint, a_, b_, radius, scn.tr["delta"],
                                     scn.tr["epsilon"]), -math.inf, 0.0)
            for i in range(1 if p == 0 else 0, nn):
                r = _sub(node(i), pos(S + T * tau[i]))
                yield radius * radius - _dot(r, r), -math.inf, 0.0

    def __init__(self, scn, degree: int, warm_options: dict | None = None,
                 cold_options: dict | None = None):
        X, P = self._symbols(scn, degree)
        lay = self.layout
        nn = lay.nodes
        K = scn.gains
        D = self.cgl.d
        q = self.cgl.quad
        g, glo, ghi = [], [], []
        self.first_velocity_rows = None
        f = 0
        for p in range(lay.phases):
            T = X[lay.t(p)]
            xs = lambda i, a, p=p: X[lay.x(p, i, a)]  # noqa: E731
            us = lambda i, a, p=p: X[lay.u(p, i, a)]  # noqa: E731
            # collocation
            for i in range(nn):
                for a in range(3):
                    row = sum(D[i, j] * xs(j, a) for j in range(nn) if D[i, j] != 0.0)
                    g.append(row + T * (us(i, a) - xs(i, a)) * -K[a])
                    glo.append(0.0)
                    ghi.append(0.0)
            # velocity box
            for i in range(nn):
                if p == 0 and i == 0:
                    self.first_velocity_rows = [len(g), len(g) + 1, len(g) + 2]
                for a in range(3):
                    g.append(K[a] * us(i, a) - K[a] * xs(i, a))
                    glo.append(scn.velocity_box[0][a])
                    ghi.append(scn.velocity_box[1][a])
            # obstacles
            for expr, lo, hi in self._obstacle_rows(X, P, p):
                g.append(expr)
                glo.append(lo)
                ghi.append(hi)
            # phase chaining
            if p + 1 < lay.phases:
                g.append(X[lay.s(p + 1)] - X[lay.s(p)] - T)
                glo.append(0.0)
                ghi.append(0.0)
            # cost
            f = f + T
            if scn.cost == "regularized" and scn.regularization > 0.0:
                for i in range(nn):
                    vel2 = sum((K[a] * (us(i, a) - xs(i, a))) ** 2 for a in range(3))
                    f = f + T * vel2 * (scn.regularization * q[i])
        if scn.initial_speed is not None:
            # |ẋ(t_0) − start_velocity| ≤ initial_speed (start_velocity is zero in every scenario
            # file here, which makes it the plain initial-speed bound of the paper's lab)
            sv = scn.start_velocity
            for a, row in enumerate(self.first_velocity_rows):
                glo[row] = max(glo[row], sv[a] - scn.initial_speed[a])
                ghi[row] = min(ghi[row], sv[a] + scn.initial_speed[a])
        self.lbg = np.array(glo)
        self.ubg = np.array(ghi)
        G = ca.vertcat(*g)
        self.num_constraints = G.shape[0]
        self.f_fun = ca.Function("f", [X, P], [f])
        lam = ca.SX.sym("lam", G.shape[0])
        # ∇f + Jᵀ λ: the stationarity residual without the bound multipliers
        self.grad_l_fun = ca.Function("grad_l", [X, P, lam],
                                      [ca.gradient(f, X) + ca.jtimes(G, X, lam, True)])
        self.g_fun = ca.Function("g", [X, P], [G])
        nlp = {"x": X, "p": P, "f": f, "g": G}
        quiet = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
        cold = {f"ipopt.{k}": v for k, v in (cold_options or {}).items()}
        self.cold = ca.nlpsol("cold", "ipopt", nlp, {**quiet, **cold})
        warm = {"ipopt.warm_start_init_point": "yes"}
        warm.update({f"ipopt.{k}": v for k, v in (warm_options or {}).items()})
        self.warm = ca.nlpsol("warm", "ipopt", nlp, {**quiet, **warm})

    def params(self, models: list[ObstacleModel], start, t0: float) -> np.ndarray:
        radii = effective_radii(models, start, t0)
        out = []
        for m, r in zip(models, radii):
            out += list(m.position) + list(m.velocity) + [m.t_ref, r]
        return np.array(out if out else [0.0])

    def x_bounds(self, start, t0: float):
        """`Transcription::update`'s variable bounds for a solve from `start` at `t0`."""
        lay, scn = self.layout, self.scn
        lo = np.full(lay.num_variables(), -math.inf)
        hi = np.full(lay.num_variables(), math.inf)
        legs = scn.legs(start)
        for p in range(lay.phases):
            for i in range(lay.nodes):
                for a in range(3):
                    lo[lay.x(p, i, a)] = scn.position_box[0][a]
                    hi[lay.x(p, i, a)] = scn.position_box[1][a]
                    lo[lay.u(p, i, a)] = scn.control_box[0][a]
                    hi[lay.u(p, i, a)] = scn.control_box[1][a]
            for a in range(3):
                first, last = lay.x(p, 0, a), lay.x(p, lay.nodes - 1, a)
                lo[first] = hi[first] = legs[p][a]
                lo[last] = hi[last] = legs[p + 1][a]
            lo[lay.t(p)] = MIN_PHASE_DURATION
            hi[lay.t(p)] = MAX_PHASE_DURATION
            if p == 0:
                lo[lay.s(p)] = hi[lay.s(p)] = t0
        return lo, hi

    def violation(self, x, par, lbx, ubx) -> float:
        """Largest constraint or bound violation at x (the same measure for both sides)."""
        g = np.array(self.g_fun(x, par)).ravel()
        x = np.asarray(x)
        parts = [0.0]
        for v in (self.lbg - g, g - self.ubg, lbx - x, x - ubx):
            v = v[np.isfinite(v)]
            if v.size:
                parts.append(float(v.max()))
        return max(parts)

    def kkt_residual(self, x, par, lam_g, lam_x, lbx, ubx) -> float:
        """max |∇f + Jᵀ λ_g + λ_x| over the free variables (fixed ones are parameters to Ipopt),
        with λ_x = z_upper − z_lower (CasADi's sign convention)."""
        r = np.array(self.grad_l_fun(x, par, lam_g)).ravel() + np.asarray(lam_x)
        free = lbx != ubx
        return float(np.max(np.abs(r[free]))) if free.any() else 0.0

    def objective(self, x, par) -> float:
        return float(self.f_fun(x, par))

    def total_time(self, x) -> float:
        return float(sum(x[self.layout.t(p)] for p in range(self.layout.phases)))

    def clearance(self, x, models: list[ObstacleModel], samples: int = 20) -> float:
        """Min over obstacles of ‖x(t) − p(t)‖ − R on the dense polynomial, as
        `Trajectory::clearance` (20 samples per segment and the end point)."""
        if not models:
            return math.inf
        lay, tau = self.layout, self.cgl.nodes
        pts = []  # (time, position)
        for p in range(lay.phases):
            vals = np.array([[x[lay.x(p, i, a)] for a in range(3)] for i in range(lay.nodes)])
            S, T = x[lay.s(p)], x[lay.t(p)]
            for i in range(lay.nodes - 1):
                for s in range(samples):
                    tt = tau[i] + (tau[i + 1] - tau[i]) * s / samples
                    pts.append((S + tt * T, self.cgl.interpolate(vals, tt)))
            if p == lay.phases - 1:
                pts.append((S + T, vals[-1]))
        best = math.inf
        for m in models:
            for t, xp in pts:
                c = m.position_at(t)
                d = math.sqrt(sum((xp[a] - c[a]) ** 2 for a in range(3)))
                best = min(best, d - m.radius)
        return best
