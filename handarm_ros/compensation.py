"""Designing gravity compensation (the thesis' conclusion of section 6.4: "a system of counterweights or a
system of elastic elements") for chosen servos over a scenario.

For each chosen servo joint the design has a counterweight on the body the joint turns (mass and position in
that body's frame) and/or a zero-free-length spring (a spring led over a pulley, the balancer arrangement)
from a point of the parent body near the joint to a point of the body the joint turns, each within bounds
(:class:`Bounds`). The problem, solved by :func:`scipy.optimize.minimize` (Powell, bounded, which needs
no gradient of this max of maxima) from several starts, over the chosen servos:

* minimise the worst torque-speed load over the scenario, the sizing of :mod:`handarm_ros.sizing` (|M|
  against the line stall M (1 - |w| / no-load w)) of the efforts of the compensated model;
* subject to the holding load at rest over each joint's range, |M| / stall M with the joint swept over its
  admissible range, the others at the scenario's first pose, at rest, being at most the holding limit (1:
  the stall torque; less leaves the position loop a margin): the arm must stay where it stops (a penalty,
  :func:`score`).

Both are ratios to the same rating: the design meets the ratings when both are <= 1.
Everything about the elements' mechanics is the model's (:mod:`.core.compensation`); this module only
chooses their parameters.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from .core import config_schema as cs
from .core.compensation import with_compensation
from .core.dynamics import efforts
from .core.elements import WORLD, ZERO_FREE_LENGTH, Compensation, Counterweight, LinearSpring
from .core.errors import ConfigError
from .core.model import CONTROL_NAMES, Model
from .sizing import size_actuators

KINDS = ("counterweight", "spring", "both")
SERVOS = CONTROL_NAMES[:8]
HOLD_SAMPLES = 25  # poses of each joint's range for the holding load
# A variable this close to a bound (relative to the bound's span) is reported as at it.
ACTIVE_TOL = 1e-3
HOLD_PENALTY = 10.0
PROGRESS_EVERY = 250  # evaluations between two progress lines within a start


@dataclass(frozen=True)
class Bounds:
    """Bounds of the design variables, the same for every chosen joint. A coordinate whose bounds are equal
    is held there. mass kg; position m in the frame of the body the joint turns; stiffness N/m; anchor m
    from the joint's point, in the parent body's frame (the global frame for arm_joint_1); attach m in the
    frame of the body the joint turns."""

    mass: tuple[float, float] = (0.0, 1.0)
    position: tuple[tuple[float, float], ...] = ((-0.15, -0.01), (0.0, 0.0), (0.0, 0.0))
    stiffness: tuple[float, float] = (1.0, 3000.0)
    anchor: tuple[tuple[float, float], ...] = ((-0.1, 0.1), (-0.1, 0.1), (-0.1, 0.1))
    attach: tuple[tuple[float, float], ...] = ((0.01, 0.15), (0.0, 0.0), (-0.15, 0.15))

    def within(self, reach: float) -> Bounds:
        """These bounds with every free position coordinate clipped to [-reach, reach] (a held one kept)."""
        def clip(triple: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
            out = []
            for lo, hi in triple:
                a, b = lo, hi
                if hi > lo:
                    a, b = max(lo, -reach), min(hi, reach)
                    if a > b:
                        raise ValueError(f"--reach {reach:g} m leaves nothing of the bounds [{a:g}, {b:g}] m")
                out.append((a, b))
            return tuple(out)

        return Bounds(self.mass, clip(self.position), self.stiffness, clip(self.anchor), clip(self.attach))


def _pair(value: Any, key: str, lower_positive: bool = False, lower_nonneg: bool = False) -> tuple[float, float]:
    lo, hi = cs.vector(value, key, 2)
    if lo > hi:
        raise ConfigError(key, f"lower bound {lo:g} is above upper bound {hi:g}")
    if lower_positive and lo <= 0.0:
        raise ConfigError(key, f"lower bound must be positive, got {lo:g}")
    if lower_nonneg and lo < 0.0:
        raise ConfigError(key, f"must not be negative, got lower bound {lo:g}")
    return float(lo), float(hi)


def _triple(value: Any, key: str) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, list) or len(value) != 3:
        raise ConfigError(key, f"expected 3 [lower, upper] pairs (x, y, z), got {cs.shown(value)}")
    return tuple(_pair(v, f"{key}[{i}]") for i, v in enumerate(value))


def bounds_from_yaml(data: Any, key: str = "") -> Bounds:
    """Bounds from a mapping {counterweight: {mass, position}, spring: {stiffness, anchor, attach}}, each key
    optional (the default of :class:`Bounds` where absent)."""
    top = cs.mapping({} if data is None else data, key, (), ("counterweight", "spring"))
    b = Bounds()
    out: dict[str, Any] = {}
    pre = f"{key}." if key else ""
    if "counterweight" in top:
        cw = cs.mapping(top["counterweight"], f"{pre}counterweight", (), ("mass", "position"))
        if "mass" in cw:
            out["mass"] = _pair(cw["mass"], f"{pre}counterweight.mass", lower_nonneg=True)
        if "position" in cw:
            out["position"] = _triple(cw["position"], f"{pre}counterweight.position")
    if "spring" in top:
        sp = cs.mapping(top["spring"], f"{pre}spring", (), ("stiffness", "anchor", "attach"))
        if "stiffness" in sp:
            out["stiffness"] = _pair(sp["stiffness"], f"{pre}spring.stiffness", lower_positive=True)
        for k in ("anchor", "attach"):
            if k in sp:
                out[k] = _triple(sp[k], f"{pre}spring.{k}")
    return Bounds(**{**b.__dict__, **out})


@dataclass(frozen=True)
class Variable:
    element: int  # index in the design's element list
    field: str  # "mass", "position", "stiffness", "anchor", "attach"
    coord: int  # 0..2, or -1 for a scalar
    lo: float
    hi: float
    label: str
    unit: str


@dataclass(frozen=True)
class _Slot:
    kind: str  # "counterweight" or "spring"
    joint: str
    body: int
    parent: int
    origin: np.ndarray  # the joint's point in the parent's frame (global for frame 0)


class Problem:
    """The design problem: the model (without compensation), the chosen servo joints, the element kind, the
    bounds and the scenario samples (t, q, qd, qdd)."""

    def __init__(self, model: Model, joints: Sequence[str], kind: str, bounds: Bounds, t: npt.ArrayLike,
                 q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike,
                 hold_samples: int = HOLD_SAMPLES, hold_limit: float = 1.0) -> None:
        if model.compensation:
            raise ValueError("the model already carries compensation elements: design from one without")
        if kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
        joints = list(joints)
        if not joints:
            raise ValueError("name at least one servo joint")
        for j in joints:
            if j not in SERVOS:
                raise ValueError(f"unknown servo joint {j!r} (one of {', '.join(SERVOS)}; the linear actuators "
                                 "hold their rods by their lead screws)")
        if len(set(joints)) != len(joints):
            raise ValueError(f"a joint is named twice in {', '.join(joints)}")
        if not (np.isfinite(hold_limit) and hold_limit > 0.0):
            raise ValueError(f"the holding limit must be a positive fraction of the stall torque, got {hold_limit!r}")
        self.model, self.joints, self.kind, self.bounds = model, joints, kind, bounds
        self.hold_limit = float(hold_limit)
        self.t, self.q, self.qd, self.qdd = (np.asarray(x, dtype=float) for x in (t, q, qd, qdd))
        self.index = [CONTROL_NAMES.index(j) for j in joints]
        self.slots: list[_Slot] = []
        self.variables: list[Variable] = []
        for j in joints:
            jt = model.joints[model.joint_index(j)]
            kinds = ("counterweight", "spring") if kind == "both" else (kind,)
            for k in kinds:
                self.slots.append(_Slot(k, j, jt.child, jt.parent, np.array(jt.origin, dtype=float)))
                e = len(self.slots) - 1
                body = model.body_names[jt.child]
                if k == "counterweight":
                    self._add(e, "mass", -1, bounds.mass, f"counterweight on {body}: mass", "kg")
                    for c in range(3):
                        self._add(e, "position", c, bounds.position[c], f"counterweight on {body}: {'xyz'[c]}", "m")
                else:
                    self._add(e, "stiffness", -1, bounds.stiffness, f"spring of {j}: stiffness", "N/m")
                    for c in range(3):
                        self._add(e, "anchor", c, bounds.anchor[c], f"spring of {j}: anchor {'xyz'[c]}", "m")
                    for c in range(3):
                        self._add(e, "attach", c, bounds.attach[c], f"spring of {j}: attach {'xyz'[c]} on {body}",
                                  "m")
        # the holding poses: each chosen joint over its admissible range, the others at the first pose, at rest
        q0 = self.q[0]
        poses = []
        for i in self.index:
            lo, hi = model.admissible_ranges[i]
            qs = np.tile(q0, (hold_samples, 1))
            qs[:, i] = np.linspace(lo, hi, hold_samples)
            poses.append(qs)
        self.hold_q = np.concatenate(poses)
        self.stall = np.array([model.actuators[i].params["stall_torque"] for i in self.index])
        self.evaluations = 0

    def _add(self, element: int, fld: str, coord: int, bound: tuple[float, float], label: str, unit: str) -> None:
        self.variables.append(Variable(element, fld, coord, float(bound[0]), float(bound[1]), label, unit))

    @property
    def free(self) -> list[int]:
        return [i for i, v in enumerate(self.variables) if v.hi > v.lo]

    def full(self, x_free: npt.ArrayLike) -> np.ndarray:
        x = np.array([v.lo for v in self.variables])
        x[self.free] = x_free
        return x

    def design(self, x: np.ndarray) -> Compensation:
        """The elements for the full variable vector x."""
        vals: list[dict[str, Any]] = [{"position": np.zeros(3), "anchor": np.zeros(3), "attach": np.zeros(3)}
                            for _ in self.slots]
        for v, xi in zip(self.variables, x, strict=True):
            if v.coord < 0:
                vals[v.element][v.field] = float(xi)
            else:
                vals[v.element][v.field][v.coord] = float(xi)
        cws, springs = [], []
        for s, d in zip(self.slots, vals, strict=True):
            body = self.model.body_names[s.body]
            if s.kind == "counterweight":
                if d["mass"] > 1e-9:  # kg: a zero-mass (lower bound) counterweight is no counterweight
                    cws.append(Counterweight(f"counterweight_{body}", s.body, d["mass"], d["position"],
                                             np.zeros((3, 3))))
            else:
                anchor = s.origin + d["anchor"]
                springs.append(LinearSpring(f"spring_{s.joint}", WORLD if s.parent < 0 else s.parent, anchor,
                                            s.body, d["attach"], d["stiffness"], 0.0, 0.0, ZERO_FREE_LENGTH))
        return Compensation(tuple(cws), (), tuple(springs))

    def compensated(self, x: np.ndarray) -> Model:
        return with_compensation(self.model, self.design(x))

    def loads(self, model: Model) -> tuple[np.ndarray, np.ndarray]:
        """Per chosen joint: the worst torque-speed load over the scenario, and the worst holding load."""
        self.evaluations += 1
        eff = efforts(model, self.q, self.qd, self.qdd)
        reports = size_actuators(model, self.t, eff, self.qd)
        scen = np.array([reports[i].envelope_ratio for i in self.index])
        hold = np.abs(efforts(model, self.hold_q)[:, self.index])
        n = hold.shape[0] // len(self.index)
        held = np.array([hold[k * n:(k + 1) * n, k].max() for k in range(len(self.index))]) / self.stall
        return scen, held

    def objective(self, x_free: np.ndarray) -> float:
        scen, held = self.loads(self.compensated(self.full(x_free)))
        return score(scen, held, self.hold_limit)


def score(scen: np.ndarray, held: np.ndarray, hold_limit: float = 1.0) -> float:
    """The worst scenario load, plus HOLD_PENALTY per unit of holding load above the rating: the holding
    load is a constraint (at or under the rating: the arm stays where it stops), the scenario load the
    objective. Where the constraint cannot be met the penalty dominates and the holding load is minimised."""
    return float(np.max(scen) + HOLD_PENALTY * max(0.0, float(np.max(held)) - hold_limit))


@dataclass
class Result:
    problem: Problem
    x: np.ndarray  # full variable vector of the best design
    objective: float
    compensation: Compensation
    model: Model
    before: tuple[np.ndarray, np.ndarray]  # (scenario, holding) loads of the chosen joints without compensation
    after: tuple[np.ndarray, np.ndarray]
    starts: list[float] = field(default_factory=list)  # best objective of each start
    active: list[str] = field(default_factory=list)  # the bounds the best design sits on

    @property
    def met(self) -> bool:
        return bool(np.max(self.after[0]) <= 1.0 and np.max(self.after[1]) <= self.problem.hold_limit)


def optimise(problem: Problem, starts: int = 4, seed: int = 0, maxfev: int = 1500,
             progress: Callable[[str], None] | None = None) -> Result:
    """Minimise the problem's objective from ``starts`` starting points (the middle of the bounds; for both
    kinds, the same with the counterweights at their least mass; then uniform random ones), each a bounded
    Powell search of at most ``maxfev`` evaluations; the best is kept."""
    from scipy.optimize import minimize

    free = problem.free
    lo = np.array([problem.variables[i].lo for i in free])
    hi = np.array([problem.variables[i].hi for i in free])
    rng = np.random.default_rng(seed)
    before = problem.loads(problem.model)
    best_x: np.ndarray | None = None
    best_f = np.inf
    per_start = []
    for s in range(max(1, starts)):
        if s == 0:
            x0 = 0.5 * (lo + hi)
        elif s == 1 and problem.kind == "both":  # the springs alone: the counterweights at their least mass
            x0 = 0.5 * (lo + hi)
            masses = [k for k, i in enumerate(free) if problem.variables[i].field == "mass"]
            x0[masses] = lo[masses]
        else:
            x0 = lo + rng.random(lo.size) * (hi - lo)
        if not free:
            f, xs = problem.objective(x0), x0
        else:
            seen = {"n": 0, "best": np.inf}

            def objective(x: np.ndarray, s: int = s, seen: dict[str, float] = seen) -> float:
                f = problem.objective(x)
                seen["n"] += 1
                seen["best"] = min(seen["best"], f)
                if progress is not None and seen["n"] % PROGRESS_EVERY == 0:
                    progress(f"start {s + 1} of {starts}: {seen['n']} evaluations, score {100 * seen['best']:.1f} %")
                return f

            res = minimize(objective, x0, method="Powell", bounds=list(zip(lo, hi, strict=True)),
                           options={"maxfev": maxfev, "xtol": 1e-6, "ftol": 1e-9})
            f, xs = float(res.fun), np.clip(res.x, lo, hi)
        per_start.append(f)
        if best_x is None or f < best_f:  # the first start is kept even if its score is inf or nan
            best_f, best_x = f, xs
        if progress is not None:
            progress(f"start {s + 1} of {starts}: score {100 * f:.1f} % (best {100 * best_f:.1f} %), "
                     f"{problem.evaluations} evaluations")
    assert best_x is not None  # at least one start ran
    x = problem.full(best_x)
    model = problem.compensated(x)
    after = problem.loads(model)
    active = []
    for i in free:
        v = problem.variables[i]
        span = v.hi - v.lo
        for side, b in (("lower", v.lo), ("upper", v.hi)):
            if abs(x[i] - b) <= ACTIVE_TOL * span:
                active.append(f"{v.label} at its {side} bound {b:g} {v.unit}")
    return Result(problem, x, best_f, model.compensation, model, before, after,
                  per_start, active)
