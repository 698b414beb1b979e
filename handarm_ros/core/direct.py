"""Direct dynamics (chapter 7): the motion that given efforts produce.

The equations of motion are linear in the accelerations, (7.11)-(7.12):
A(q) qdd + D(q, qd) = Q. Following (7.21)-(7.24), the inverse dynamics gives
them directly: D = Q(q, qd, qdd = 0) and column l of A is
Q(q, qd, qdd = e_l) - D. The 14 right-hand sides are one batched call; A is
checked symmetric positive definite and factorised by Cholesky; then
qdd = A^-1 (Q - D), (7.17)-(7.20), and the first-order system (7.25)-(7.27)
in the 26 states is integrated with an error-controlled method.

Integrator: scipy's DOP853 (Dormand-Prince 8(5,3)) by default. The motion is
smooth and not stiff, and at the tolerances that reproduce the imposed motion
to 1e-6 (rtol ~1e-10) an 8th-order method needs several times fewer
right-hand sides than RK45, each of which costs 14 inverse dynamics.
The coupled mode (servo torques from their envelopes) uses the same.
"""
from __future__ import annotations

import collections
from dataclasses import dataclass, field
from functools import cached_property
from collections.abc import Callable

import numpy as np
import scipy.integrate
import scipy.interpolate
import scipy.linalg
import scipy.optimize

from . import drive, dynamics
from .dynamics import Loads
from .errors import AssemblyError, HandarmError
from .model import CONTROL_NAMES, N_CONTROL, Model

# The efforts of the inverse dynamics, (N, 13) for (N, 13) q, qd, qdd: dynamics.efforts unless a caller
# passes another (a test, the virtual powers of (6.28) as an independent check).
EffortFn = Callable[[Model, np.ndarray, np.ndarray, np.ndarray, "Loads | None"], np.ndarray]


class DynamicsError(HandarmError, ArithmeticError):
    """The equations of motion cannot be solved (A not positive definite, ...)."""


# --------------------------------------------------------------------------- output times


@dataclass(frozen=True)
class TimeGrid:
    """Output times t0, t0 + dt, t0 + 2 dt, ... and, when dt does not divide
    the interval, its end t1 as a last, shorter step: every run ends on its
    end time. Never materialised whole: :meth:`times` gives a slice, so a
    grid of millions of samples costs nothing until used."""

    t0: float
    dt: float
    n_regular: int  # samples t0 + k dt, k = 0 ... n_regular - 1
    t_last: float | None = None  # the end, when it is not on the regular grid

    @classmethod
    def spanning(cls, t0: float, t1: float, dt: float) -> TimeGrid:
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if not (np.isfinite(t0) and np.isfinite(t1) and t1 >= t0):
            raise ValueError(f"the interval must be finite and increasing, got {t0!r} ... {t1!r}")
        steps = (t1 - t0) / dt
        n = int(np.floor(steps + 1e-9))
        # the same samples as Motion.sample_times(dt), plus t1 if it is off the grid
        extra = t1 if steps - n > 1e-6 and t1 > t0 + dt * n else None
        return cls(float(t0), float(dt), n + 1, None if extra is None else float(extra))

    @classmethod
    def count(cls, t0: float, t1: float, dt: float) -> float:
        """How many samples :meth:`spanning` would make (a float: it may be astronomical)."""
        return float(np.floor((t1 - t0) / dt + 1e-9)) + 2.0

    @property
    def size(self) -> int:
        return self.n_regular + (self.t_last is not None)

    def __len__(self) -> int:
        return self.size

    @property
    def t_end(self) -> float:
        return self.t_last if self.t_last is not None else self.t0 + self.dt * (self.n_regular - 1)

    def times(self, k0: int = 0, k1: int | None = None) -> np.ndarray:
        k1 = self.size if k1 is None else min(k1, self.size)
        k0 = max(0, min(k0, k1))
        t = self.t0 + self.dt * np.arange(k0, min(k1, self.n_regular), dtype=float)
        if self.t_last is not None and k1 > self.n_regular:
            t = np.append(t, self.t_last)
        return t

    def chunks(self, size: int):
        """(k0, k1) index ranges of at most ``size`` samples covering the grid."""
        for k0 in range(0, self.size, size):
            yield k0, min(k0 + size, self.size)


# --------------------------------------------------------------------------- effort inputs


@dataclass(frozen=True)
class EffortInput:
    """The 13 efforts (N m for servos, N for linear actuators) as a function of time."""

    fn: Callable[..., np.ndarray]
    description: str
    state_dependent: bool = False  # fn(t, q, qd) rather than fn(t)
    # times where the efforts have a kink or a jump: the integrator restarts there
    breakpoints: np.ndarray | None = None
    # the same for K samples at once, batch(t (K,), q (K, 13), qd (K, 13)) -> (K, 13)
    batch: Callable[..., np.ndarray] | None = None
    # sampled controllers: latch(t, q, qd) is called at t0 and every period
    # (the integrator restarts there); fn then uses what was latched
    period: float | None = None
    latch: Callable[..., None] | None = None

    def __call__(self, t: float, q=None, qd=None) -> np.ndarray:
        return self.fn(t, q, qd) if self.state_dependent else self.fn(t)

    def at(self, t, q=None, qd=None) -> np.ndarray:
        """The efforts at K samples, (K, 13): one batched call when there is one."""
        t = np.asarray(t, dtype=float).reshape(-1)
        if self.batch is not None:
            return np.asarray(self.batch(t, q, qd), dtype=float).reshape(t.size, N_CONTROL)
        if not self.state_dependent:
            return np.array([self.fn(x) for x in t]).reshape(t.size, N_CONTROL)
        return np.array([self.fn(x, a, b) for x, a, b in zip(t, q, qd)]).reshape(t.size, N_CONTROL)

    @classmethod
    def constant(cls, values) -> EffortInput:
        v = _vector13(values, "constant efforts")
        return cls(lambda t: v, "constant")

    @classmethod
    def from_callable(cls, fn: Callable[[float], np.ndarray]) -> EffortInput:
        def checked(t):
            return _vector13(fn(t), f"efforts at t = {t}")

        return cls(checked, "callable")

    @classmethod
    def from_table(cls, t, values, kind: str = "cubic") -> EffortInput:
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
        if kind == "cubic":
            spline = scipy.interpolate.CubicSpline(t, values, axis=0, extrapolate=False)
        elif kind in ("linear", "previous"):
            spline = scipy.interpolate.interp1d(t, values, kind=kind, axis=0, assume_sorted=True)
        else:
            raise ValueError(f"interpolation must be 'cubic', 'linear' or 'previous', got {kind!r}")
        t0, t1 = t[0], t[-1]

        def fn(tt):
            return spline(min(max(tt, t0), t1))

        def batch(tt, q=None, qd=None):
            return spline(np.clip(tt, t0, t1))

        return cls(fn, f"table of {t.size} samples, {kind}", breakpoints=None if kind == "cubic" else t,
                   batch=batch)


def _vector13(v, what):
    v = np.asarray(v, dtype=float)
    if v.shape != (N_CONTROL,):
        raise ValueError(f"{what} must be 13 numbers ({', '.join(CONTROL_NAMES)}), got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{what} contains non-finite values")
    return v


# --------------------------------------------------------------------------- equations of motion

_QDD14 = np.vstack([np.zeros(N_CONTROL), np.eye(N_CONTROL)])
THESIS = "thesis"  # mass_matrix_and_bias's method: (7.23)-(7.24), 13 more inverse dynamics for A
JACOBIANS = "jacobians"  # A from the body Jacobians (core.eom_kernel), the default


def _compiled_eom(model: Model, q, qd, loads: Loads | None, thesis: bool):
    """A (K, 13, 13), D (K, 13) at K states by the compiled assembly (core.eom_kernel), or raise what
    dynamics.efforts raises for the first state it cannot take (a non-finite input, a loop that cannot
    close)."""
    from . import eom_kernel, fast, packed

    q = fast.as_f64(np.atleast_2d(q))
    qd = fast.as_f64(np.atleast_2d(qd))
    k = q.shape[0]
    if q.shape != (k, N_CONTROL) or qd.shape != q.shape:
        raise ValueError(f"q and qd must be (K, 13), got {q.shape} and {qd.shape}")
    g, tf, tm = fast.load_arrays(model, loads, k)
    A = np.empty((k, N_CONTROL, N_CONTROL))
    D = np.empty((k, N_CONTROL))
    st = np.zeros((k, 6), dtype=np.int64)
    sd = np.empty((k, 6, 3))
    kernel = eom_kernel.eom_batch_thesis if thesis else eom_kernel.eom_batch
    done = kernel(*packed.of(model).blobs, q, qd, g, tf, tm, A, D, st, sd)
    if done < k:
        dynamics.efforts(model, q[done:done + 1], qd[done:done + 1], None, loads)  # raises, naming it
        raise AssertionError("the compiled equations of motion refused a state the inverse dynamics took")
    return A, D


class _OneStateEom:
    """mass_matrix_and_bias(model, q, qd, loads) at one state, the loads checked once: what the integrator
    asks for at every right-hand side (_compiled_eom checks the loads and builds its arrays per call, more
    than the kernel's own cost)."""

    def __init__(self, model: Model, loads: Loads | None):
        from . import eom_kernel, fast, packed

        self.model, self.loads = model, loads
        self._kernel = eom_kernel.eom_batch
        self._blobs = packed.of(model).blobs
        self._g, self._tf, self._tm = fast.load_arrays(model, loads, 1)
        self._st = np.zeros((1, 6), dtype=np.int64)
        self._sd = np.empty((1, 6, 3))

    def __call__(self, q, qd):
        # writeable C arrays, the kernel's one specialisation (a read-only view of the integrator's state
        # would load another from the cache, inside the integration)
        q1 = np.array(q, dtype=np.float64).reshape(1, N_CONTROL)
        qd1 = np.array(qd, dtype=np.float64).reshape(1, N_CONTROL)
        A = np.empty((1, N_CONTROL, N_CONTROL))
        D = np.empty((1, N_CONTROL))
        if self._kernel(*self._blobs, q1, qd1, self._g, self._tf, self._tm, A, D, self._st, self._sd) < 1:
            return _compiled_eom(self.model, q1, qd1, self.loads, False)  # raises, naming the cause
        return A[0], D[0]


def mass_matrix_and_bias(model: Model, q, qd, loads: Loads | None = None,
                         efforts_fn: EffortFn | None = None, method: str = JACOBIANS):
    """A (13 x 13) and D (13,) of (7.12) at one state: D by one inverse dynamics at qdd = 0 (7.22), A from
    the body Jacobians (core.eom_kernel) or, with ``method`` THESIS or another ``efforts_fn``, by the
    thesis' (7.23)-(7.24): column l = Q(q, qd, e_l) - D, 13 more inverse dynamics (the check)."""
    if efforts_fn is None or efforts_fn is dynamics.efforts:
        A, D = _compiled_eom(model, q, qd, loads, method == THESIS)
        return A[0], D[0]
    q14 = np.broadcast_to(np.asarray(q, dtype=float), (N_CONTROL + 1, N_CONTROL))
    qd14 = np.broadcast_to(np.asarray(qd, dtype=float), (N_CONTROL + 1, N_CONTROL))
    Q = efforts_fn(model, q14, qd14, _QDD14, loads)
    D = Q[0]  # (7.22)
    A = (Q[1:] - D).T  # (7.24): column l from qdd = e_l
    return A, D


def mass_matrix_and_bias_batch(model: Model, q, qd, loads: Loads | None = None,
                               efforts_fn: EffortFn | None = None):
    """A (K, 13, 13) and D (K, 13) at K states (one compiled call; with another ``efforts_fn``, one call
    of 14 K samples by (7.23)-(7.24))."""
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    if efforts_fn is None or efforts_fn is dynamics.efforts:
        return _compiled_eom(model, q, qd, loads, False)
    k = q.shape[0]
    m = N_CONTROL + 1
    Q = efforts_fn(model, np.repeat(q, m, axis=0), np.repeat(qd, m, axis=0), np.tile(_QDD14, (k, 1)), loads)
    Q = Q.reshape(k, m, N_CONTROL)
    D = Q[:, 0]
    return np.swapaxes(Q[:, 1:] - D[:, None], 1, 2), D


def solve_accelerations(A, D, Q, free=None):
    """qdd = A^-1 (Q - D), (7.17)-(7.20), by Cholesky (core.eom_kernel.solve, the one the plant's step
    runs); with ``free`` given, only those parameters move (the others have qdd = 0)."""
    from . import eom_kernel, fast

    A = fast.as_f64(A)
    D = fast.as_f64(D)
    Q = fast.as_f64(Q)
    fr = np.ones(N_CONTROL, bool) if free is None else np.ascontiguousarray(free, dtype=bool)
    x = np.empty(N_CONTROL)
    status = eom_kernel.solve(A, D, Q, fr, np.empty((N_CONTROL, N_CONTROL)), np.empty(N_CONTROL), x)
    if status:
        raise DynamicsError(eom_error(status, A))
    return x


def eom_error(status: int, A) -> str:
    """The message of a status of core.eom_kernel.solve."""
    from . import eom_kernel

    if status == eom_kernel.NOT_FINITE:
        return "the equations of motion contain non-finite values (A, D or the efforts)"
    if status == eom_kernel.NOT_SYMMETRIC:
        A = np.asarray(A)
        return (f"mass matrix is not symmetric (asymmetry {np.abs(A - A.T).max():.3g} of "
                f"{np.abs(A).max():.3g})")
    return (f"mass matrix is not positive definite: the {(status - eom_kernel.NOT_POSITIVE) // 16}-th leading "
            "minor is not positive")


# --------------------------------------------------------------------------- simulation

# Integration never grinds: it ends, with the time and the cause, when
# MIN_STEP_COUNT accepted steps in a row are shorter than MIN_STEP, or when STALL_STEPS steps in a row
# advance less than STALL_STEPS * STALL_MEAN_STEP (e.g. an end stop chattering,
# or a slider-crank near its dead centre where the equations turn singular).
MIN_STEP = 1e-12  # s
MIN_STEP_COUNT = 100  # steps in a row below MIN_STEP
STALL_STEPS = 1000
STALL_MEAN_STEP = 1e-7  # s
# A parameter is at an end stop once it is this far beyond it (m or rad): the
# rounding of a parameter released exactly on its stop is not a new impact.
STOP_TOLERANCE = 1e-12
STILL_EVENTS = 50  # end-stop events in a row at one instant: a chatter, not a motion
# A parameter caught by its stop more than CHATTER_STOPS times within CHATTER_WINDOW s of
# simulated time (2,000 impacts a second) chatters: the time advances, slowly, between
# impacts the step cannot resolve. Sampled efforts may legitimately re-press a stop at each
# tick, so the count allowed is at least twice the ticks in the window.
CHATTER_STOPS = 200
CHATTER_WINDOW = 0.1  # s
CHUNK = 200  # output samples per Chunk: the accelerations there are one batched call


@dataclass(frozen=True)
class StopEvent:
    """A control parameter reaching an end of its admissible range (the
    servo's mechanical range, the rod's usable stroke) and held there, or
    released when its effort pulls it back inside."""

    t: float
    index: int  # in CONTROL_NAMES
    end: str  # "lower" or "upper"
    kind: str  # "stop" or "release"
    position: float  # the end, rad or m
    speed: float  # rad/s or m/s just before a stop (0 for a release)

    @property
    def name(self) -> str:
        return CONTROL_NAMES[self.index]


@dataclass
class Simulation:
    """Result of a direct-dynamics run: samples at t (K,), arrays (K, 13)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    efforts: np.ndarray
    nfev: int
    message: str
    success: bool
    events: list = field(default_factory=list)  # StopEvent, in time order
    held: np.ndarray | None = None  # (K, 13) bool: held at an end stop at that sample


@dataclass
class Chunk:
    """Consecutive output samples of a run: t (K,), q, qd, qdd, efforts (K, 13)
    and held (K, 13), True where the parameter is held at an end stop."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    efforts: np.ndarray
    held: np.ndarray


class _Times:
    """Output times given as an array (simulate's t_eval), read like a TimeGrid."""

    def __init__(self, t):
        self._t = np.asarray(t, dtype=float).reshape(-1)
        if self._t.size and (not np.all(np.isfinite(self._t)) or np.any(np.diff(self._t) <= 0.0)):
            raise ValueError("t_eval must be finite and increase strictly")
        self.size = self._t.size

    def times(self, k0=0, k1=None):
        return self._t[k0:k1]


class _RK4(scipy.integrate.OdeSolver):
    """The classical 4th-order Runge-Kutta method at a fixed step h (the last
    step shortened to end on t_bound), with its 3rd-order continuous
    extension for the outputs. Four right-hand sides a step, no error control:
    for the coupled mode, whose right-hand side is smooth between the
    actuator controllers' ticks and whose fastest dynamics (~60 1/s) stay far
    inside its stability region at h = 1 ms (|h lambda| < 0.1 << 2.8)."""

    def __init__(self, fun, t0, y0, t_bound, h, **_ignored):
        super().__init__(fun, t0, y0, t_bound, vectorized=False)
        if not (np.isfinite(h) and h > 0.0):
            raise ValueError(f"RK4 needs a positive step, got {h!r}")
        self.h = float(h)
        self.k = None

    def _step_impl(self):
        t, y = self.t, self.y  # type: ignore[has-type]  # set by scipy's OdeSolver
        h = min(self.h, self.t_bound - t)
        landing = t + h >= self.t_bound - 1e-12 * self.h  # land exactly on the bound
        if landing:
            h = self.t_bound - t
        k1 = self.fun(t, y)
        k2 = self.fun(t + h / 2, y + h / 2 * k1)
        k3 = self.fun(t + h / 2, y + h / 2 * k2)
        k4 = self.fun(t + h, y + h * k3)
        self.k = (k1, k2, k3, k4)
        self.y_old = y
        self.y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        self.t = self.t_bound if landing else t + h
        return True, None

    def _dense_output_impl(self):
        return _RK4Dense(self.t_old, self.t, self.y_old, self.k)


class _RK4Dense(scipy.integrate.DenseOutput):
    # b_i(theta) of the classical RK4's continuous extension (order 3)
    def __init__(self, t_old, t, y_old, k):
        super().__init__(t_old, t)
        self.y_old, self.k, self.h = y_old, k, t - t_old

    def _call_impl(self, t):
        th = (np.asarray(t, dtype=float) - self.t_old) / self.h
        b1 = th - 1.5 * th**2 + (2.0 / 3.0) * th**3
        b23 = th**2 - (2.0 / 3.0) * th**3
        b4 = -0.5 * th**2 + (2.0 / 3.0) * th**3
        k1, k2, k3, k4 = self.k
        if th.ndim == 0:
            return self.y_old + self.h * (b1 * k1 + b23 * (k2 + k3) + b4 * k4)
        return (self.y_old[:, None] + self.h * (np.outer(k1, b1) + np.outer(k2 + k3, b23) + np.outer(k4, b4)))


SCIPY_METHODS = ("DOP853", "RK45", "RK23", "LSODA", "Radau", "BDF")
METHODS = SCIPY_METHODS + ("RK4",)


class DirectRun:
    """One direct-dynamics run of (7.26), streamed: iterate :meth:`chunks` for
    the output samples, CHUNK at a time, in memory independent of the length.

    Outputs at the times of ``t_eval`` (a TimeGrid or an increasing array;
    None: every accepted step). ``method``: a scipy integrator (error
    controlled, stepped here so the outputs stream) or "RK4" at the fixed
    step ``step``. The integrator restarts at the efforts' breakpoints (a
    table's kinks) and, for sampled efforts (``efforts.period``: the actuator
    controllers of the coupled mode), at each controller tick, where
    ``efforts.latch`` samples the command and the state.

    End stops (``stops``: True for model.admissible_ranges, an (13, 2) array,
    or False): a free parameter reaching an end is stopped there by a plastic
    impact (the impulse on that parameter that zeroes its speed, which the
    mass matrix carries over to the others: delta qd = -A^-1 e_k qd_k /
    (A^-1)_kk), then held (qdd = 0) while the stop must push to hold it; it is
    released when the effort pulls it back inside (the holding force changes
    sign). Both are located within the step (root of the interpolant) and
    listed in ``events``.

    The run ends early, with ``success`` False and ``message`` naming the time
    and the cause, when the integrator fails, when it grinds (a step below
    ``min_step``, or STALL_STEPS steps advancing less than STALL_MEAN_STEP
    each on average), when the equations cannot be solved (a mass matrix not
    positive definite, a loop that cannot assemble) or on Ctrl-C; the outputs
    up to there are still produced. ``progress(t)``, if given, is called after
    every step.
    """

    def __init__(self, model: Model, efforts: EffortInput, t_span, q0, qd0, *, loads: Loads | None = None,
                 free=None, t_eval=None, method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-12,
                 efforts_fn: EffortFn | None = None, max_step: float = np.inf, stops=True,
                 min_step: float = MIN_STEP, step: float | None = None, chunk: int = CHUNK, progress=None):
        self.model = model
        self.efforts = efforts
        self.loads = loads
        self.efforts_fn = efforts_fn or dynamics.efforts
        self._eom: _OneStateEom | None = None  # made at the first right-hand side
        self.q0 = _vector13(q0, "q0")
        qd0 = _vector13(qd0, "qd0")
        free = np.ones(N_CONTROL, bool) if free is None else np.asarray(free, bool)
        if free.shape != (N_CONTROL,):
            raise ValueError(f"free must be 13 booleans, got shape {free.shape}")
        self.free = free
        self.qd0 = np.where(free, qd0, 0.0)
        self.t0, self.t1 = float(t_span[0]), float(t_span[1])
        if not (np.isfinite(self.t0) and np.isfinite(self.t1) and self.t1 >= self.t0):
            raise ValueError(f"t_span must be finite and increasing, got {t_span!r}")
        if method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        self.method = method
        self.step = step if step is not None else (efforts.period or 1e-3)
        self.options = dict(rtol=rtol, atol=atol, max_step=max_step)
        if stops is True:
            stops = model.admissible_ranges
        self.stops = None if stops is False or stops is None else np.asarray(stops, dtype=float).reshape(N_CONTROL, 2)
        self.min_step = float(min_step)
        self.grid = None if t_eval is None else (t_eval if hasattr(t_eval, "times") else _Times(t_eval))
        self.chunk = int(chunk)
        self.progress = progress
        # what the run found, filled while iterating
        self.events: list[StopEvent] = []
        self.nfev = 0
        self.success = True
        self.message = ""
        self.t_reached = self.t0

    # ------------------------------------------------------------------ equations

    def _stop_at(self, k: int, side: float) -> float:
        """Parameter k's end stop on ``side`` (< 0: lower)."""
        assert self.stops is not None  # stop events happen only with end stops
        return float(self.stops[k, 0 if side < 0 else 1])
    def _accel(self, t, q, qd, free_eff):
        if self.efforts_fn is dynamics.efforts:
            if self._eom is None:
                self._eom = _OneStateEom(self.model, self.loads)
            A, D = self._eom(q, qd)
        else:
            A, D = mass_matrix_and_bias(self.model, q, qd, self.loads, self.efforts_fn)
        self.nfev += 1
        Q = self.efforts(t, q, qd)
        return A, D, Q, solve_accelerations(A, D, Q, None if free_eff.all() else free_eff)

    def _rhs(self, free_eff, b=None):
        # Within a segment ending on a breakpoint b the efforts are their left
        # limit there: the last stage of a step landing on b must not see the
        # jump (or kink) that belongs to the next segment, or every such step
        # is rejected down to ~1e-10 s.
        b_left = None if b is None or self.efforts.breakpoints is None else np.nextafter(b, -np.inf)

        def rhs(t, x):
            q, qd = x[:N_CONTROL], x[N_CONTROL:]
            return np.concatenate([qd, self._accel(t if b_left is None else min(t, b_left), q, qd, free_eff)[3]])
        return rhs

    def _push(self, t, x, held, side, free_eff):
        """Force each held stop must exert to hold its parameter, positive when
        pushing it back inside (A qdd + D = Q + lambda, (7.12) with the stop)."""
        q, qd = x[:N_CONTROL], x[N_CONTROL:]
        A, D, Q, qdd = self._accel(t, q, qd, free_eff)
        lam = A @ qdd + D - Q
        return np.where(held, -side * lam, np.inf)

    # ------------------------------------------------------------------ the run
    def chunks(self):
        """Iterate the output samples as :class:`Chunk` objects."""
        efforts = self.efforts
        x = np.concatenate([self.q0, self.qd0])
        t = self.t0
        held = np.zeros(N_CONTROL, bool)
        side = np.zeros(N_CONTROL)  # -1 at the lower stop, +1 at the upper
        free_eff = self.free.copy()
        buf = _Buffer(self)
        cursor = _Cursor(self.grid)

        def emit(t_hi, interp, x_hi):
            """The outputs in (last, t_hi], from the step's interpolant: one call for all of them (scipy's
            dense outputs take an array of times; a call per output cost more than the step)."""
            times = []
            while cursor.next is not None and cursor.next <= t_hi:
                times.append(cursor.next)
                cursor.advance()
            inner = [te for te in times if te != t_hi] if interp is not None else []
            xs = iter(np.asarray(interp(np.array(inner))).T if inner else ())
            for te in times:
                buf.add(te, x_hi if te == t_hi or interp is None else next(xs), held)

        def latch():
            buf.settle()  # the outputs so far had the previous period's drive
            assert efforts.latch is not None  # only a sampled input has periods
            efforts.latch(t, x[:N_CONTROL], x[N_CONTROL:])

        def finish(message, success):
            self.success, self.message = success, message

        try:
            if efforts.latch is not None:
                latch()
            emit(t, None, x)
            if self.grid is None:
                buf.add(t, x, held)
            yield from buf.full()
            h_next = None
            stall_t, stall_n, tiny, still = t, 0, 0, 0
            chatter = max(CHATTER_STOPS, int(2 * CHATTER_WINDOW / efforts.period) if efforts.period else 0)
            stop_times: list[collections.deque[float]] = [collections.deque(maxlen=chatter) for _ in range(N_CONTROL)]
            while t < self.t1:
                b = self._boundary(t)
                solver = self._solver(self._rhs(free_eff, b), t, x, b, h_next)
                restart = False
                while solver.status == "running" and not restart:
                    t_old, x_old = solver.t, solver.y.copy()
                    msg = solver.step()
                    if solver.status == "failed":
                        finish(f"the integrator failed at t = {t_old:.9g} s: {msg}", False)
                        break
                    t_new, x_new = solver.t, solver.y
                    h = t_new - t_old
                    if t_new < b:  # a step cut short by the segment's end proposes too short a next one
                        h_next = getattr(solver, "h_abs", None) or h
                    interp = _Interpolant(solver)
                    event = self._event(t_old, x_old, t_new, x_new, interp, held, side, free_eff)
                    if event is not None:
                        te, xe, what = event
                        if self.method == "RK4" and t_old < te < t_new:  # one exact RK4 step to the event
                            short = _RK4(self._rhs(free_eff, b), t_old, x_old, te, te - t_old)
                            short.step()
                            xe = short.y
                        emit(te, interp, xe)
                        x, held, side = self._apply(te, xe, what, held, side)
                        t = te
                        free_eff = self.free & ~held
                        restart = True
                        still = still + 1 if te <= t_old else 0
                        if still >= STILL_EVENTS:
                            names = sorted({ev.name for ev in self.events[-still:]})
                            finish(f"the integration stalled at t = {t:.9g} s: end stops of {', '.join(names)} "
                                   f"caught and let go {still} times without the time advancing", False)
                            break
                        if what[0] == "stop":
                            caught = stop_times[what[1]]
                            caught.append(te)
                            if len(caught) == chatter and te - caught[0] < CHATTER_WINDOW:
                                finish(f"the integration stalled at t = {t:.9g} s: the end stop of "
                                       f"{CONTROL_NAMES[what[1]]} chatters, {chatter} impacts in "
                                       f"{te - caught[0]:.3g} s of simulated time (more than {chatter} in "
                                       f"{CHATTER_WINDOW:g} s): a step too long for the impacts", False)
                                break
                    else:
                        emit(t_new, interp, x_new)
                        if self.grid is None:
                            buf.add(t_new, x_new, held)
                        x, t = x_new, t_new
                    if self.progress is not None:
                        self.progress(t)
                    yield from buf.full()
                    # the stall detector (a last step cut short by the segment's end does not
                    # count, nor the few tiny first steps a stiff method may start with)
                    tiny = tiny + 1 if (0.0 < h < self.min_step and t_new < b and not restart) else 0
                    if tiny >= MIN_STEP_COUNT:
                        finish(self._stalled(t, x, free_eff, f"{tiny} steps in a row below the minimum "
                                                            f"{self.min_step:g} s (the last {h:.3g} s)"), False)
                        break
                    stall_n += 1
                    if stall_n >= STALL_STEPS:
                        if t - stall_t < STALL_STEPS * STALL_MEAN_STEP:
                            finish(self._stalled(t, x, free_eff, f"{STALL_STEPS} steps advanced only "
                                                                f"{t - stall_t:.3g} s"), False)
                            break
                        stall_t, stall_n = t, 0
                if not self.success:
                    break
                if not restart and t >= b and t < self.t1 and efforts.latch is not None and \
                        efforts.period and self._is_tick(t):
                    latch()
            else:
                finish("The solver successfully reached the end of the integration interval.", True)
        except _OutputFailed as out:
            finish(out.message, False)
            t = out.t
        except SOLVE_ERRORS as exc:
            finish(self._failure(t, x, exc), False)
        except KeyboardInterrupt:
            finish(f"interrupted at t = {t:.9g} s", False)
            self.interrupted = True
        self.t_reached = t
        try:
            yield from buf.flush()
        except _OutputFailed as out:  # an output the integrator passed but whose accelerations fail
            if self.success:
                finish(out.message, False)
            self.t_reached = min(self.t_reached, out.t)

    def _failure(self, t: float, x: np.ndarray, exc: BaseException) -> str:
        """Why the run stopped at time t in state x, in words a user acts on: the time and the finger whose
        linkage left its assembly range, or the parameters that are no longer finite."""
        q, qd = x[:N_CONTROL], x[N_CONTROL:]
        bad = [CONTROL_NAMES[k] for k in range(N_CONTROL) if not (np.isfinite(q[k]) and np.isfinite(qd[k]))]
        if bad:
            return (f"the state is no longer finite at t = {t:.9g} s ({', '.join(bad)}): the efforts or the "
                    f"integrator's steps are too large for the model")
        if isinstance(exc, AssemblyError):
            who = "the thumb rotation" if exc.finger is None else f"finger {exc.finger}"
            k = 7 if exc.finger is None else 7 + exc.finger
            lo, hi = self.model.admissible_ranges[k]
            unit = "rad" if k == 7 else "m"
            return (f"the motion left the assembly range at t = {t:.9g} s: the {exc.loop} loop of {who} cannot "
                    f"close ({exc.reason}) near {CONTROL_NAMES[k]} = {q[k]:.6g} {unit}, its admissible range "
                    f"being [{lo:.6g}, {hi:.6g}] {unit}")
        return f"the equations of motion could not be solved at t = {t:.9g} s: {' '.join(str(exc).split())}"

    def _is_tick(self, t):
        n = (t - self.t0) / self.efforts.period
        return abs(n - round(n)) < 1e-6

    interrupted = False

    def _boundary(self, t):
        """End of the segment starting at t: the next breakpoint of the efforts
        or controller tick after t, or the end."""
        b = self.t1
        bp = self.efforts.breakpoints
        if bp is not None and len(bp):
            i = int(np.searchsorted(bp, t, side="right"))
            while i < len(bp) and bp[i] <= t * (1 + 1e-15) + 1e-15:
                i += 1
            if i < len(bp):
                b = min(b, float(bp[i]))
        period = self.efforts.period
        if period:
            n = np.floor((t - self.t0) / period + 1e-9) + 1.0
            b = min(b, self.t0 + n * period)
        return b

    def _solver(self, rhs, t, x, b, h_last):
        if self.method == "RK4":
            return _RK4(rhs, t, x, b, self.step)
        cls = getattr(scipy.integrate, self.method)
        opts = dict(self.options)
        if h_last is not None and b > t:
            opts["first_step"] = min(h_last, b - t)
        return cls(rhs, t, x, b, **opts)

    def _event(self, t_old, x_old, t_new, x_new, interp, held, side, free_eff):
        """The first stop or release within the step, or None:
        (t, state there, ("stop", k, end, limit) or ("release", k, end, limit))."""
        best = None
        if self.stops is not None:
            q = x_new[:N_CONTROL]
            lo, hi = self.stops[:, 0], self.stops[:, 1]
            for k in np.flatnonzero(free_eff & ((q < lo - STOP_TOLERANCE) | (q > hi + STOP_TOLERANCE))):
                end = "lower" if q[k] < lo[k] else "upper"
                limit = lo[k] if end == "lower" else hi[k]
                inward = 1.0 if end == "lower" else -1.0
                # how far inside, less half the tolerance: positive on the stop itself
                # (a parameter just let go there), negative once beyond by the tolerance
                def g(tt, k=k, limit=limit, inward=inward):
                    return inward * (interp(tt)[k] - limit) + 0.5 * STOP_TOLERANCE
                g_old = inward * (x_old[k] - limit) + 0.5 * STOP_TOLERANCE
                te = t_old if g_old <= 0.0 else \
                    scipy.optimize.brentq(g, t_old, t_new, xtol=1e-14 * max(1.0, abs(t_new)), rtol=1e-15)
                if best is None or te < best[0]:
                    best = (te, ("stop", int(k), end, float(limit)))
        if held.any():
            push = self._push(t_new, x_new, held, side, free_eff)
            for k in np.flatnonzero(held & (push < 0.0)):
                def p(tt, k=k):
                    return self._push(tt, interp(tt), held, side, free_eff)[k]
                p_old = self._push(t_old, x_old, held, side, free_eff)[k]
                # held though pulled inside already (a contact re-made this instant): let
                # go at the step's end, so that the time advances
                te = t_new if p_old <= 0.0 else scipy.optimize.brentq(
                    p, t_old, t_new, xtol=1e-12 * max(1.0, abs(t_new)), rtol=1e-12)
                if best is None or te < best[0]:
                    end = "lower" if side[k] < 0 else "upper"
                    best = (te, ("release", int(k), end, self._stop_at(int(k), side[k])))
        if best is None:
            return None
        te, what = best
        return float(te), (x_new if te == t_new else interp(te)), what

    def _apply(self, te, xe, what, held, side):
        """The state and the parameters held after an event at te: at a stop,
        the parameter set on its end and the plastic impact; then which of the
        parameters at an end are held (:meth:`_contacts`). Records the events."""
        kind, k, end, limit = what
        x = np.array(xe, dtype=float)
        before = held.copy()
        if kind == "stop":
            x[k] = limit
            q, qd = x[:N_CONTROL], x[N_CONTROL:]
            speed = float(qd[k])
            movable = self.free & ~held
            A, _ = mass_matrix_and_bias(self.model, q, qd, self.loads, self.efforts_fn)
            idx = np.flatnonzero(movable)
            y = scipy.linalg.cho_solve(scipy.linalg.cho_factor(A[np.ix_(idx, idx)], lower=True),
                                       (idx == k).astype(float))
            kk = int(np.flatnonzero(idx == k)[0])
            qd[idx] -= y * (qd[k] / y[kk])
            qd[k] = 0.0
            x[N_CONTROL:] = qd
            self.events.append(StopEvent(te, k, end, "stop", limit, speed))
            side = side.copy()
            side[k] = -1.0 if end == "lower" else 1.0
            candidates = held.copy()
            candidates[k] = True
        else:  # let go at the root of its holding force; its neighbours are settled anew
            candidates = held.copy()
            candidates[k] = False
        new_held = self._contacts(te, x, candidates, side)
        if kind == "stop" and not new_held[k]:
            self.events.append(StopEvent(te, k, end, "release", limit, 0.0))
        for j in np.flatnonzero(before & ~new_held):
            self.events.append(StopEvent(te, int(j), "lower" if side[j] < 0 else "upper", "release",
                                         self._stop_at(int(j), side[j]), 0.0))
        new_side = np.where(new_held, side, 0.0)
        return x, new_held, new_side

    def _contacts(self, t, x, candidates, side):
        """Which of the candidates (parameters on an end, at rest) are held: each
        held one must be pushed by its stop (holding force >= 0) and each let go
        must not accelerate outwards. Several contacts interact through the mass
        matrix, so this is settled together (an active set: release the one
        pulled hardest, recompute), not one parameter at a time, which could let
        go and catch again at the same instant without end."""
        held = candidates.copy()
        for _ in range(2 * N_CONTROL + 1):
            free_eff = self.free & ~held
            push = self._push(t, x, held, side, free_eff)
            bad = held & (push < 0.0)
            if bad.any():
                held[int(np.argmin(np.where(bad, push * self._scale, np.inf)))] = False
                continue
            qdd = self._accel(t, x[:N_CONTROL], x[N_CONTROL:], free_eff)[3]
            out = candidates & ~held & (side * qdd > 0.0)
            if not out.any():
                break
            held[int(np.argmax(np.where(out, np.abs(qdd) / self._scale, -np.inf)))] = True
        return held

    @cached_property
    def _scale(self):
        # compare a force on a rod (N) with a torque on a servo (N m) per metre of lever
        return np.where(self._linear, 1e-2, 1.0)

    def _stalled(self, t, x, free_eff, what):
        """The message of a grinding run: the time, the steps, and the
        parameter with the largest acceleration there (the likely cause)."""
        q, qd = x[:N_CONTROL], x[N_CONTROL:]
        detail = ""
        try:
            A, D, Q, qdd = self._accel(t, q, qd, free_eff)
            k = int(np.argmax(np.abs(qdd) / np.where(self._linear, 1e-3, 1.0)))
            unit = ("m", "m/s^2") if self._linear[k] else ("rad", "rad/s^2")
            cond = np.linalg.cond(A)
            detail = (f"; largest acceleration {CONTROL_NAMES[k]} ({qdd[k]:.3g} {unit[1]} at q = {q[k]:.6g} "
                      f"{unit[0]}), mass matrix condition number {cond:.3g}")
        except Exception as exc:  # noqa: BLE001 - the diagnosis must not hide the stall
            detail = f"; the equations there: {' '.join(str(exc).split())}"
        return f"the integration stalled at t = {t:.9g} s: {what}{detail}"

    @cached_property
    def _linear(self):
        return np.array([a.kind == "linear" for a in self.model.actuators])


class _Cursor:
    """The next output time of a DirectRun, read from its grid a block at a time."""

    BLOCK = 4096

    def __init__(self, grid):
        self.grid = grid
        self.k = 0
        self.k0 = 0
        self.block = np.zeros(0)
        self.next = None
        if grid is not None and grid.size:
            self._load()

    def _load(self):
        self.k0 = self.k
        self.block = self.grid.times(self.k, min(self.k + self.BLOCK, self.grid.size))
        self.next = float(self.block[0]) if self.block.size else None

    def advance(self):
        self.k += 1
        if self.k >= self.grid.size:
            self.next = None
        elif self.k - self.k0 >= self.block.size:
            self._load()
        else:
            self.next = float(self.block[self.k - self.k0])


class _Interpolant:
    """The dense output of a solver's last step, made when first needed."""

    def __init__(self, solver):
        self.solver = solver
        self.fn = None

    def __call__(self, t):
        if self.fn is None:
            self.fn = self.solver.dense_output()
        return self.fn(t)


# What a failed evaluation of the equations of motion raises (a loop that cannot close, a mass matrix not
# positive definite, a non-finite value): the run ends there and keeps its outputs so far.
SOLVE_ERRORS = (HandarmError, ValueError, ArithmeticError, np.linalg.LinAlgError)


class _OutputFailed(Exception):
    """The outputs of a chunk could not all be evaluated: those before ``t`` were yielded."""

    def __init__(self, t: float, message: str):
        super().__init__(message)
        self.t, self.message = t, message


class _Buffer:
    """Output samples of a DirectRun gathered until a chunk is full; the
    efforts there in batches (before the drive of sampled controllers
    changes: :meth:`settle`), the accelerations of the chunk in one batched
    call."""

    def __init__(self, run: DirectRun):
        self.run = run
        self.t: list[float] = []
        self.x: list[np.ndarray] = []
        self.held: list[np.ndarray] = []
        self.eff: list[np.ndarray] = []
        self.settled = 0

    def add(self, t, x, held):
        self.t.append(float(t))
        self.x.append(np.array(x, dtype=float))
        self.held.append(held.copy())

    def settle(self):
        """The efforts of the samples added since the last call."""
        k = self.settled
        if k < len(self.t):
            x = np.array(self.x[k:])
            self.eff.append(self.run.efforts.at(np.array(self.t[k:]), x[:, :N_CONTROL], x[:, N_CONTROL:]))
            self.settled = len(self.t)

    def full(self):
        if len(self.t) >= self.run.chunk:
            yield from self.flush()

    def flush(self):
        """Yield the gathered outputs as one Chunk. When some cannot be evaluated (a state that left the
        assembly range, or is no longer finite), yield those before the first such output and raise
        _OutputFailed naming it."""
        if not self.t:
            return
        t = np.array(self.t)
        x = np.array(self.x)
        held = np.array(self.held)
        try:
            self.settle()
            eff = np.concatenate(self.eff)
            chunk = self._chunk(t, x, held, eff)
        except SOLVE_ERRORS:
            self.t, self.x, self.held, self.eff = [], [], [], []
            self.settled = 0
            yield from self._salvage(t, x, held)
            return
        self.t, self.x, self.held, self.eff = [], [], [], []
        self.settled = 0
        yield chunk

    def _salvage(self, t, x, held):
        """One output at a time up to the first that fails (rare: a run that is failing anyway)."""
        run = self.run
        for i in range(t.size):
            try:
                eff = run.efforts.at(t[i:i + 1], x[i:i + 1, :N_CONTROL], x[i:i + 1, N_CONTROL:])
                self._chunk(t[i:i + 1], x[i:i + 1], held[i:i + 1], eff)
            except SOLVE_ERRORS as exc:
                if i:
                    eff = run.efforts.at(t[:i], x[:i, :N_CONTROL], x[:i, N_CONTROL:])
                    yield self._chunk(t[:i], x[:i], held[:i], eff)
                raise _OutputFailed(float(t[i]), run._failure(float(t[i]), x[i], exc)) from None
        eff = run.efforts.at(t, x[:, :N_CONTROL], x[:, N_CONTROL:])  # pragma: no cover - all passed alone
        yield self._chunk(t, x, held, eff)

    def _chunk(self, t, x, held, eff):
        run = self.run
        q, qd = x[:, :N_CONTROL], x[:, N_CONTROL:]
        qdd = np.zeros_like(q)
        A, D = mass_matrix_and_bias_batch(run.model, q, qd, run.loads, run.efforts_fn)
        free = run.free[None, :] & ~held
        for mask in np.unique(free, axis=0):
            rows = np.flatnonzero(np.all(free == mask, axis=1))
            idx = np.flatnonzero(mask)
            if idx.size:
                qdd[np.ix_(rows, idx)] = np.linalg.solve(A[rows][:, idx][:, :, idx],
                                                         (eff[rows] - D[rows])[:, idx, None])[..., 0]
        return Chunk(t, q, qd, qdd, eff, held)


def simulate(model: Model, efforts: EffortInput, t_span, q0, qd0, *, loads: Loads | None = None,
             free=None, t_eval=None, method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-12,
             efforts_fn: EffortFn | None = None, max_step: float = np.inf, stops=True,
             min_step: float = MIN_STEP, step: float | None = None) -> Simulation:
    """Integrate (7.26) from (q0, qd0) over t_span under the given efforts.

    ``free`` (13 bools, default all): parameters not free are locked at their
    initial value. Returns the states at t_eval (default: the solver's steps)
    with the accelerations and efforts there, and the end-stop events. The
    whole run in memory: for long runs iterate :class:`DirectRun` instead.
    """
    run = DirectRun(model, efforts, t_span, q0, qd0, loads=loads, free=free, t_eval=t_eval, method=method,
                    rtol=rtol, atol=atol, efforts_fn=efforts_fn, max_step=max_step, stops=stops,
                    min_step=min_step, step=step)
    parts = list(run.chunks())
    if parts:
        cat = {f: np.concatenate([getattr(c, f) for c in parts]) for f in ("t", "q", "qd", "qdd", "efforts", "held")}
    else:
        z = np.zeros((0, N_CONTROL))
        cat = dict(t=np.zeros(0), q=z, qd=z, qdd=z, efforts=z, held=np.zeros((0, N_CONTROL), bool))
    return Simulation(cat["t"], cat["q"], cat["qd"], cat["qdd"], cat["efforts"], run.nfev, run.message,
                      run.success, list(run.events), cat["held"])


def motion_at(motion):
    """A function t -> (q, qd, qdd) each (13,) for one time, as
    ``motion.evaluate`` gives them: for a Motion, core.playback.MotionSampler
    (bitwise the same, ~15 us instead of ~600: the integrator asks for one
    time at a time, thousands of times); else through ``evaluate``."""
    from .motion import Motion

    if isinstance(motion, Motion):
        from .playback import MotionSampler

        return MotionSampler(motion).sample

    def at(t):
        q, qd, qdd = motion.evaluate(np.array([float(t)]))
        return q[0], qd[0], qdd[0]

    return at


def round_trip_efforts(model: Model, motion, loads: Loads | None = None,
                       efforts_fn: EffortFn | None = None) -> EffortInput:
    """The efforts that inverse dynamics computes along ``motion``, as a
    callable of time: fed to ``simulate`` they must reproduce the motion.
    Past the motion's end (which holds its last waypoints at rest) they are
    the efforts that hold the final pose."""
    efforts_fn = efforts_fn or dynamics.efforts

    at = motion_at(motion)

    if efforts_fn is dynamics.efforts:
        from .fast import efforts_one

        one = efforts_one(model, loads)

        def fn(t):
            return one(*at(t))
    else:
        def fn(t):
            q, qd, qdd = at(t)
            return efforts_fn(model, q[None], qd[None], qdd[None], loads)[0]

    def batch(t, q=None, qd=None):
        qs, qds, qdds = motion.evaluate(np.asarray(t, dtype=float))
        return efforts_fn(model, qs, qds, qdds, loads)

    return EffortInput(fn, "inverse dynamics of the imposed motion", batch=batch)


# --------------------------------------------------------------------------- coupled mode


@dataclass(frozen=True)
class ActuatorBank:
    """The 13 actuator models' drive, vectorised: each is a DC motor whose
    position loop sets the fraction u of the supply (proportional to the
    error, saturating at +-1, off within the deadband), delivering the
    effort E_s (u - w / w_0) of its envelope (actuators.ServoModel.effort and
    LinearActuatorModel.effort, written once for all 13: the same formula,
    with the command clipped to the servo's range or to the rod's stroke)."""

    stall: np.ndarray  # (13,) stall torque (N m) or force (N) at the supply voltage
    w0: np.ndarray  # (13,) no-load speed (rad/s, m/s) at the supply voltage
    gain: np.ndarray
    deadband: np.ndarray
    lower: np.ndarray  # where the command is clipped
    upper: np.ndarray
    linear: np.ndarray  # (13,) bool

    @classmethod
    def of(cls, model: Model, voltages=None) -> ActuatorBank:
        from .actuators import actuator_models

        acts = actuator_models(model)
        volts = [None] * N_CONTROL if voltages is None else [
            float(v) for v in np.broadcast_to(np.asarray(voltages, float), (N_CONTROL,))]
        lim = np.array([a.limits(v) for a, v in zip(acts, volts)])
        linear = np.array([a.kind == "linear" for a in model.actuators])
        lower = np.array([0.0 if lin else a.lower for a, lin in zip(acts, linear)])
        upper = np.array([a.stroke if lin else a.upper for a, lin in zip(acts, linear)])
        return cls(lim[:, 0], lim[:, 1], np.array([a.gain for a in acts]), np.array([a.deadband for a in acts]),
                   lower, upper, linear)

    def duty(self, command, position):
        """u of each loop at (command, position), (..., 13): core.drive.duty."""
        return drive.duty_v(self.gain, self.w0, self.deadband, self.lower, self.upper, command, position)

    def effort(self, duty, speed):
        return drive.effort_v(self.stall, self.w0, duty, speed)

    def status(self, command, position, speed):
        """actuators.Status values (..., 13) by core.drive.status, the rule of ServoModel.status_at and
        LinearActuatorModel.status_at."""
        code = drive.status_v(self.linear, self.stall, self.w0, self.gain, self.deadband, self.lower, self.upper,
                              command, position, speed)
        return _STATUS_NAMES[code]


_STATUS_NAMES = np.array(drive.STATUS_NAMES, dtype=object)


def coupled_efforts(model: Model, commands, voltages=None, control_rate: float | None = None) -> EffortInput:
    """Efforts delivered by the 13 actuator models driven by position commands.

    ``commands`` has ``evaluate(t) -> (q, qd, qdd)`` like a Motion (q is
    used). Each actuator is a DC motor whose position loop sets the voltage
    (actuators.ServoModel.effort, LinearActuatorModel.effort): the effort it
    delivers depends on the command and on its own position and speed, within
    its envelope, so a servo too weak for the motion visibly lags. With
    ``simulate`` this is the coupled mode.

    ``control_rate`` (Hz): the controllers are sampled, as digital servo
    electronics are: at each tick they read the command and the position and
    hold the drive fraction u until the next (zero-order hold), while the
    motor's back-emf, -E_s w / w_0, acts continuously. Between ticks the
    right-hand side is then smooth: the deadbands and saturations switch
    only at ticks, where the integrator restarts, instead of inside its
    steps (an error-controlled method spends thousands of steps resolving
    each switch, and chatters along a deadband's edge). Without it the loops
    are continuous.
    """
    bank = ActuatorBank.of(model, voltages)
    at = motion_at(commands)

    def command(t):
        return commands.evaluate(np.asarray(t, dtype=float))[0]

    if control_rate is None:
        def fn(t, q, qd):
            return bank.effort(bank.duty(at(t)[0], q), qd)

        def batch(t, q, qd):
            return bank.effort(bank.duty(command(t), q), qd)

        return EffortInput(fn, "actuator models driven by position commands", state_dependent=True,
                           batch=batch)
    if not (np.isfinite(control_rate) and control_rate > 0.0):
        raise ValueError(f"control_rate must be a positive number of Hz, got {control_rate!r}")
    held = {"u": np.zeros(N_CONTROL)}

    def latch(t, q, qd):
        held["u"] = bank.duty(at(t)[0], q)

    def fn_zoh(t, q, qd):
        return bank.effort(held["u"], qd)

    def batch_zoh(t, q, qd):
        return bank.effort(held["u"][None, :], qd)

    return EffortInput(fn_zoh, f"actuator models driven by position commands, controllers at {control_rate:g} Hz",
                       state_dependent=True, batch=batch_zoh, period=1.0 / control_rate, latch=latch)


def actuator_status(model: Model, t, q, qd, commands, voltages=None, held=None) -> np.ndarray:
    """Per sample and actuator, the status (actuators.Status values) of a
    coupled run at the samples t (K,), q, qd (K, 13): limited when its loop
    asks for more than full voltage; "at stroke end" where ``held`` (K, 13)
    says the parameter is held at an end stop."""
    from .actuators import Status

    out = ActuatorBank.of(model, voltages).status(commands.evaluate(np.asarray(t, dtype=float))[0],
                                                  np.asarray(q), np.asarray(qd))
    if held is not None:
        out[np.asarray(held, bool)] = Status.AT_STROKE_END.value
    return out


def actuator_states(model: Model, sim: Simulation, commands, voltages=None):
    """Per sample and actuator, the status (actuators.Status values) of a
    coupled run: limited when its loop asks for more than full voltage."""
    return actuator_status(model, sim.t, sim.q, sim.qd, commands, voltages, held=sim.held)
