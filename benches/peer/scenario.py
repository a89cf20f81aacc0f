"""The project's scenario TOML files, read independently of the Rust code.

Mirrors `planner/sim/src/scenario/` and `planner/sim/src/world.rs` (schema, defaults, the `effective_*` choices, the true obstacle
motions and the predictions built from them) and `Scenario::problem_data`.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field

# planner/src/obstacle.rs
TURN_RATE_EPSILON = 1e-9


@dataclass
class ObstacleModel:
    """An obstacle as the planner sees it (`planner::obstacle::ObstacleModel`)."""

    position: list[float]
    radius: float
    kind: str  # "static" | "constant-velocity" | "turn-rate"
    velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    turn_rate: float = 0.0
    t_ref: float = 0.0

    def position_at(self, t: float) -> list[float]:
        """Predicted centre at time t (plain floats)."""
        p, v = self.position, self.velocity
        dt = t - self.t_ref
        if self.kind == "static":
            return list(p)
        if self.kind == "constant-velocity":
            return [p[a] + dt * v[a] for a in range(3)]
        s, c = turn_integrals(self.turn_rate, dt, math.sin)
        return [s * v[0] - c * v[1] + p[0], c * v[0] + s * v[1] + p[1], dt * v[2] + p[2]]

    @staticmethod
    def from_json(d: dict) -> "ObstacleModel":
        """From the serde form the Rust side emits."""
        pred = d["prediction"]
        if pred == "Static":
            return ObstacleModel(d["position"], d["radius"], "static", t_ref=d["t_ref"])
        if "ConstantVelocity" in pred:
            return ObstacleModel(
                d["position"], d["radius"], "constant-velocity",
                pred["ConstantVelocity"]["velocity"], t_ref=d["t_ref"],
            )
        c = pred["ConstantTurnRate"]
        return ObstacleModel(
            d["position"], d["radius"], "turn-rate", c["velocity"], c["turn_rate"], d["t_ref"]
        )


def turn_integrals(omega: float, dt, sin):
    """(sin θ / ω, (1 − cos θ) / ω) with θ = ω dt, as in obstacle.rs (series for tiny ω).

    `dt` may be a float or a CasADi expression; `sin` is the matching sine.
    """
    theta = dt * omega
    if abs(omega) < TURN_RATE_EPSILON:
        t2 = theta * theta
        s = dt * (1.0 - t2 * (1.0 / 6.0) + t2 * t2 * (1.0 / 120.0))
        c = dt * theta * (0.5 - t2 * (1.0 / 24.0) + t2 * t2 * (1.0 / 720.0))
        return s, c
    half = sin(theta * 0.5)
    return sin(theta) / omega, half * half * (2.0 / omega)


def _dist(a, b):
    return math.sqrt(sum((a[i] - b[i]) ** 2 for i in range(3)))


class ObstacleSpec:
    """An obstacle with its true motion (`ObstacleSpec` / `ObstacleMotion`)."""

    def __init__(self, d: dict):
        self.radius = float(d["radius"])
        self.motion = d["motion"]
        self.d = d

    def position(self, t: float) -> list[float]:
        d = self.d
        if self.motion == "static":
            return list(d["position"])
        if self.motion == "line":
            return [d["position"][a] + d["velocity"][a] * t for a in range(3)]
        if self.motion == "circle":
            ang = d["angular_speed"] * t + d.get("phase", 0.0)
            c = d["center"]
            r = d["circle_radius"]
            return [c[0] + r * math.cos(ang), c[1] + r * math.sin(ang), c[2]]
        if self.motion == "waypoints":
            return self._waypoint_state(t)[0]
        raise ValueError(f"unknown motion {self.motion}")

    def velocity(self, t: float) -> list[float]:
        d = self.d
        if self.motion == "static":
            return [0.0, 0.0, 0.0]
        if self.motion == "line":
            return list(d["velocity"])
        if self.motion == "circle":
            w = d["angular_speed"]
            ang = w * t + d.get("phase", 0.0)
            v = d["circle_radius"] * w
            return [-v * math.sin(ang), v * math.cos(ang), 0.0]
        if self.motion == "waypoints":
            return self._waypoint_state(t)[1]
        raise ValueError(f"unknown motion {self.motion}")

    def turn_rate(self) -> float:
        return self.d["angular_speed"] if self.motion == "circle" else 0.0

    def _waypoint_state(self, t: float):
        pts = self.d["points"]
        speed = self.d["speed"]
        cyclic = self.d.get("cyclic", False)
        n = len(pts)
        legs = n if cyclic else n - 1
        leg = lambda k: (pts[k], pts[(k + 1) % n])  # noqa: E731
        total = sum(_dist(*leg(k)) for k in range(legs))
        first = list(pts[0])
        s = speed * t
        if cyclic:
            s = s % total
        elif s < 0.0:
            return first, [0.0] * 3
        elif s >= total:
            return list(pts[-1]), [0.0] * 3
        for k in range(legs):
            a, b = leg(k)
            ln = _dist(a, b)
            if ln <= 0.0:
                continue
            if s < ln or k + 1 == legs:
                f = min(s / ln, 1.0)
                return ([a[i] + f * (b[i] - a[i]) for i in range(3)],
                        [speed * (b[i] - a[i]) / ln for i in range(3)])
            s -= ln
        return first, [0.0] * 3

    def prediction(self, t: float, kind: str) -> ObstacleModel:
        """The exact model of `kind` from the true state at t (`ObstacleSpec::prediction`)."""
        if kind == "static":
            return ObstacleModel(self.position(t), self.radius, "static", t_ref=t)
        if kind == "constant-velocity":
            return ObstacleModel(self.position(t), self.radius, kind, self.velocity(t), t_ref=t)
        return ObstacleModel(
            self.position(t), self.radius, "turn-rate", self.velocity(t), self.turn_rate(), t
        )


TRANSCRIPTION_DEFAULTS = {
    "nodes": 16,
    "delta": 0.05,
    "constraint": "segment",
    "cost": "regularized",
    "regularization": 1e-3,
    "epsilon": 1e-6,
    "paper": False,
}


class Scenario:
    """A scenario file with the schema defaults filled in."""

    def __init__(self, path: str, overrides: dict | None = None):
        with open(path, "rb") as f:
            d = tomllib.load(f)
        self.path = path
        self.name = d.get("name", "")
        u = d["uav"]
        self.start = [float(x) for x in u["start"]]
        self.goal = [float(x) for x in u["goal"]]
        self.waypoints = [[float(x) for x in w] for w in u.get("waypoints", [])]
        self.gains = [float(x) for x in u.get("gains", [1.0, 1.0, 1.0])]
        self.start_velocity = [float(x) for x in u.get("start_velocity", [0.0, 0.0, 0.0])]
        b = d["bounds"]
        self.position_box = (b["position_lower"], b["position_upper"])
        self.control_box = (b.get("control_lower", b["position_lower"]),
                            b.get("control_upper", b["position_upper"]))
        self.velocity_box = (b["velocity_lower"], b["velocity_upper"])
        self.initial_speed = b.get("initial_speed")
        self.obstacles = [ObstacleSpec(o) for o in d.get("obstacles", [])]
        t = dict(TRANSCRIPTION_DEFAULTS)
        t.update(d.get("transcription", {}))
        t.update(overrides or {})
        self.tr = t
        self.predictor_setting = d.get("experiment", {}).get("predictor", "turn-rate")

    @property
    def constraint(self) -> str:
        return "paper" if self.tr["paper"] else self.tr["constraint"]

    @property
    def cost(self) -> str:
        return "time" if self.tr["paper"] else self.tr["cost"]

    @property
    def regularization(self) -> float:
        return self.tr["regularization"] if self.cost == "regularized" else 0.0

    @property
    def predictor(self) -> str:
        return "static" if self.tr["paper"] else self.predictor_setting

    def predictions(self, t: float) -> list[ObstacleModel]:
        return [o.prediction(t, self.predictor) for o in self.obstacles]

    def legs(self, start) -> list[list[float]]:
        return [list(start)] + self.waypoints + [self.goal]


def effective_radii(obstacles: list[ObstacleModel], start, t0: float) -> list[float]:
    """`ProblemData::effective_radii`: shrink to 99 % of the separation if the start is inside."""
    out = []
    for o in obstacles:
        d = _dist(start, o.position_at(t0))
        out.append(0.99 * d if d < o.radius else o.radius)
    return out
