"""The efforts that drive the direct dynamics (chapter 7), as functions of time (and of the state):
constants, callables, sampled tables, and the round trip's inverse dynamics of an imposed motion.
The coupled mode's actuator-driven efforts are in :mod:`.coupling`."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import scipy.interpolate

from . import dynamics
from .dynamics import Loads
from .model import CONTROL_NAMES, N_CONTROL, Model

if TYPE_CHECKING:
    from .coupling import CoupledDrive
    from .eom import EffortFn

Array = npt.NDArray[np.float64]
# q, qd, qdd (13,) each at one time
MotionAt = Callable[[float], tuple[Array, Array, Array]]


@dataclass(frozen=True)
class ImposedMotion:
    """A motion at one time and the loads of its inverse dynamics (dynamics.efforts)."""

    at: MotionAt
    loads: Loads | None


@dataclass(frozen=True)
class EffortInput:
    """The 13 efforts (N m for servos, N for linear actuators) as a function of time."""

    fn: Callable[..., Array]
    description: str
    state_dependent: bool = False  # fn(t, q, qd) rather than fn(t)
    # times where the efforts have a kink or a jump: the integrator restarts there
    breakpoints: Array | None = None
    # the same for K samples at once, batch(t (K,), q (K, 13), qd (K, 13)) -> (K, 13)
    batch: Callable[..., Array] | None = None
    # sampled controllers: latch(t, q, qd) is called at t0 and every period
    # (the integrator restarts there); fn then uses what was latched
    period: float | None = None
    latch: Callable[..., None] | None = None
    # the coupled mode's drive, for the compiled stepping of a run (core.coupling.coupled_efforts)
    coupled: CoupledDrive | None = None
    # the efforts are the compiled inverse dynamics of this motion (the round trip): a run computes them
    # in the same compiled call as its right-hand side
    imposed: ImposedMotion | None = None

    def __call__(self, t: float, q: Array | None = None, qd: Array | None = None) -> Array:
        return self.fn(t, q, qd) if self.state_dependent else self.fn(t)

    def at(self, t: npt.ArrayLike, q: Array | None = None, qd: Array | None = None) -> Array:
        """The efforts at K samples, (K, 13): one batched call when there is one."""
        t = np.asarray(t, dtype=float).reshape(-1)
        if self.batch is not None:
            return np.asarray(self.batch(t, q, qd), dtype=float).reshape(t.size, N_CONTROL)
        if not self.state_dependent:
            return np.array([self.fn(x) for x in t]).reshape(t.size, N_CONTROL)
        assert q is not None and qd is not None  # a state-dependent input is given the states
        return np.array([self.fn(x, a, b) for x, a, b in zip(t, q, qd, strict=True)]).reshape(t.size, N_CONTROL)

    @classmethod
    def constant(cls, values: npt.ArrayLike) -> EffortInput:
        v = vector13(values, "constant efforts")
        return cls(lambda t: v, "constant")

    @classmethod
    def from_callable(cls, fn: Callable[[float], npt.ArrayLike]) -> EffortInput:
        def checked(t: float) -> Array:
            return vector13(fn(t), f"efforts at t = {t}")

        return cls(checked, "callable")

    @classmethod
    def from_table(cls, t: npt.ArrayLike, values: npt.ArrayLike, kind: str = "cubic") -> EffortInput:
        """Sampled efforts (e.g. read from a recording) at increasing times t.

        kind 'cubic': a C2 cubic spline through the samples (not-a-knot ends),
        whose error is O(dt^4) for smooth efforts; 'linear': straight lines,
        O(dt^2); 'previous': zero-order hold, as a controller applies them.
        Outside the table the end values are held.
        """
        t = np.asarray(t, dtype=float)
        values = np.asarray(values, dtype=float)
        if t.ndim != 1 or t.size < 2 or values.shape != (t.size, N_CONTROL):
            raise ValueError(f"an effort table needs times (K,) and values (K, 13), got {t.shape} and {values.shape}")
        if np.any(np.diff(t) <= 0) or not np.all(np.isfinite(values)):
            raise ValueError("effort table times must increase strictly and values be finite")
        spline: Callable[[Any], Array]
        if kind == "cubic":
            spline = scipy.interpolate.CubicSpline(t, values, axis=0, extrapolate=False)
        elif kind in ("linear", "previous"):
            spline = scipy.interpolate.interp1d(t, values, kind=kind, axis=0, assume_sorted=True)
        else:
            raise ValueError(f"interpolation must be 'cubic', 'linear' or 'previous', got {kind!r}")
        t0, t1 = t[0], t[-1]

        def fn(tt: float) -> Array:
            return spline(min(max(tt, t0), t1))

        def batch(tt: Array, q: Array | None = None, qd: Array | None = None) -> Array:
            return spline(np.clip(tt, t0, t1))

        return cls(fn, f"table of {t.size} samples, {kind}", breakpoints=None if kind == "cubic" else t,
                   batch=batch)


def vector13(v: npt.ArrayLike, what: str) -> Array:
    """v as 13 finite floats, or a ValueError naming ``what``."""
    a = np.asarray(v, dtype=float)
    if a.shape != (N_CONTROL,):
        raise ValueError(f"{what} must be 13 numbers ({', '.join(CONTROL_NAMES)}), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{what} contains non-finite values")
    return a


def motion_at(motion: Any) -> MotionAt:
    """A function t -> (q, qd, qdd) each (13,) for one time, as
    ``motion.evaluate`` gives them: for a Motion, core.playback.MotionSampler
    (bitwise the same and cheaper: the integrator asks for one time at a time,
    thousands of times); else through ``evaluate``."""
    from .motion import Motion

    if isinstance(motion, Motion):
        from .playback import MotionSampler

        sample: MotionAt = MotionSampler(motion).sample
        return sample

    def at(t: float) -> tuple[Array, Array, Array]:
        q, qd, qdd = motion.evaluate(np.array([float(t)]))
        return q[0], qd[0], qdd[0]

    return at


def round_trip_efforts(model: Model, motion: Any, loads: Loads | None = None,
                       efforts_fn: EffortFn | None = None) -> EffortInput:
    """The efforts that inverse dynamics computes along ``motion``, as a
    callable of time: fed to ``simulate`` they must reproduce the motion.
    Past the motion's end (which holds its last waypoints at rest) they are
    the efforts that hold the final pose."""
    efforts_fn = efforts_fn or dynamics.efforts
    at = motion_at(motion)
    fn: Callable[[float], Array]
    if efforts_fn is dynamics.efforts:
        from .fast import efforts_one

        one = efforts_one(model, loads)

        def fn(t: float) -> Array:
            return one(*at(t))
    else:
        id_fn = efforts_fn

        def fn(t: float) -> Array:
            q, qd, qdd = at(t)
            return id_fn(model, q[None], qd[None], qdd[None], loads)[0]

    def batch(t: Array, q: Array | None = None, qd: Array | None = None) -> Array:
        qs, qds, qdds = motion.evaluate(np.asarray(t, dtype=float))
        return efforts_fn(model, qs, qds, qdds, loads)

    imposed = ImposedMotion(at, loads) if efforts_fn is dynamics.efforts else None
    return EffortInput(fn, "inverse dynamics of the imposed motion", batch=batch, imposed=imposed)
