"""The actuators' ratings and the load ratios measured against them: the one sizing rule.

An actuator is rated by an effort and a speed, at its nominal supply voltage (``actuators:`` of the
model file, from the datasheets, docs/actuators.md):

* a servo (LFD-06): its stall torque (N m) and no-load speed (rad/s); its DC motor's torque-speed
  line, stall_torque (1 - |w| / no_load_speed), is part of the rating;
* a linear actuator: its nominal force (N) and nominal (no-load) speed (m/s); its DC motor's
  force-speed line, stall_force (1 - |v| / nominal_speed), is reported beside the ratings, not counted
  (a motion planned at exactly the thesis' 15 mm/s is on that line under any load).

The ratios are ``load`` = |effort| / effort rating, ``speed`` = |rate| / speed rating and the envelope
ratio, |effort| over what the motor has left at |rate| on its line (:func:`.drive.envelope_ratio`, the
compiled rule the plant applies too). A ratio above 1 + :data:`RATIO_TOL` exceeds the rating: a demand
equal to its rating to within that relative distance is at the rating, so a motion planned at exactly
the rated speed is not flagged by rounding.

:mod:`handarm_ros.sizing` reports a whole scenario with these ratios; :class:`.stream.ActuatorLoad`
applies them per sample for the nodes' diagnostics.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .drive import envelope_ratio_v
from .model import CONTROL_NAMES, ActuatorSpec, Model

SERVO = "servo"
LINEAR = "linear"
# A demand within this relative distance of its rating is at the rating.
RATIO_TOL = 1e-9
# The largest ratio that is still within the rating.
LIMIT = 1.0 + RATIO_TOL
# (effort unit, speed unit) of each kind
UNITS = {SERVO: ("N m", "rad/s"), LINEAR: ("N", "m/s")}

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Rating:
    """One actuator's ratings at its nominal supply voltage.

    ``effort``: stall torque (servo, N m) or nominal force (linear, N); ``speed``: no-load speed (rad/s)
    or nominal speed (m/s); ``stall``: the effort of the motor's line at rest, the stall torque (servo,
    equal to ``effort``) or the stall force (linear)."""

    name: str
    kind: str
    model: str
    effort: float
    speed: float
    stall: float

    @property
    def servo(self) -> bool:
        return self.kind == SERVO

    @property
    def units(self) -> tuple[str, str]:
        """(effort unit, speed unit)."""
        return UNITS[self.kind]


def rating(spec: ActuatorSpec) -> Rating:
    """The ratings of one actuator of the model file; ValueError for an unknown kind."""
    p = spec.params
    if spec.kind == SERVO:
        ts = float(p["stall_torque"])
        return Rating(spec.name, spec.kind, spec.model, ts, float(p["no_load_speed"]), ts)
    if spec.kind == LINEAR:
        return Rating(spec.name, spec.kind, spec.model, float(p["nominal_force"]), float(p["nominal_speed"]),
                      float(p["stall_force"]))
    raise ValueError(f"{spec.name}: unknown actuator kind {spec.kind!r}")


def ratings(model: Model) -> tuple[Rating, ...]:
    """The ratings of the model's 13 actuators in CONTROL_NAMES order; ValueError naming the control
    parameters without actuator data, or an actuator of unknown kind."""
    specs = {a.name: a for a in model.actuators}
    missing = [nm for nm in CONTROL_NAMES if nm not in specs]
    if missing:
        raise ValueError(f"the model has no actuator data for {missing}")
    return tuple(rating(specs[nm]) for nm in CONTROL_NAMES)


@dataclass(frozen=True)
class RatingArrays:
    """The ratings of :func:`ratings` as arrays (13,) in CONTROL_NAMES order, for per-sample use."""

    servo: npt.NDArray[np.bool_]
    effort: Array
    speed: Array
    stall: Array


def rating_arrays(rs: Iterable[Rating]) -> RatingArrays:
    rs = tuple(rs)
    return RatingArrays(np.array([r.servo for r in rs], dtype=bool), np.array([r.effort for r in rs], dtype=float),
                        np.array([r.speed for r in rs], dtype=float), np.array([r.stall for r in rs], dtype=float))


def above(ratio: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Where a ratio exceeds its rating (above 1 + RATIO_TOL)."""
    return np.asarray(ratio) > LIMIT


def load_ratio(effort: npt.ArrayLike, rated_effort: npt.ArrayLike) -> Array:
    """|effort| / the effort rating."""
    return np.abs(np.asarray(effort, dtype=float)) / np.asarray(rated_effort, dtype=float)


def envelope_ratio(effort: npt.ArrayLike, rate: npt.ArrayLike, stall: npt.ArrayLike,
                   no_load_speed: npt.ArrayLike) -> Array:
    """|effort| / stall (1 - |rate| / no_load_speed), the effort left on the motor's line at that speed
    (inf where nothing is left): the torque-speed ratio of a servo, the force-speed ratio of a linear
    actuator (:func:`.drive.envelope_ratio`)."""
    return np.asarray(envelope_ratio_v(stall, no_load_speed, effort, rate), dtype=float)


def reachable_speed(effort: npt.ArrayLike, stall: npt.ArrayLike, no_load_speed: npt.ArrayLike) -> Array:
    """The speed the motor reaches under |effort| on its line, no_load_speed (1 - |effort| / stall)
    (negative beyond the stall effort: it cannot move that load)."""
    return np.asarray(no_load_speed, dtype=float) * (1.0 - np.abs(np.asarray(effort, dtype=float))
                                                       / np.asarray(stall, dtype=float))
