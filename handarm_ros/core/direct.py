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

from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.integrate
import scipy.interpolate
import scipy.linalg

from .dynamics import Loads, inverse_dynamics
from .errors import HandarmError
from .kinematics import kinematics
from .model import CONTROL_NAMES, N_CONTROL, Model

EffortFn = Callable[[Model, np.ndarray, np.ndarray, np.ndarray, "Loads | None"], np.ndarray]


def efforts_numpy(model: Model, q, qd, qdd, loads: Loads | None = None) -> np.ndarray:
    """Motor efforts of the inverse dynamics (numpy reference), batched."""
    return inverse_dynamics(model, kinematics(model, q, qd, qdd), loads).efforts


def default_efforts_fn() -> EffortFn:
    """The compiled fast path when it is available, else the numpy reference."""
    try:
        from .fast import efforts_fast  # noqa: PLC0415 - optional accelerator
    except ImportError:
        return efforts_numpy
    return efforts_fast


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
    def spanning(cls, t0: float, t1: float, dt: float) -> "TimeGrid":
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

    def __call__(self, t: float, q=None, qd=None) -> np.ndarray:
        return self.fn(t, q, qd) if self.state_dependent else self.fn(t)

    @classmethod
    def constant(cls, values) -> "EffortInput":
        v = _vector13(values, "constant efforts")
        return cls(lambda t: v, "constant")

    @classmethod
    def from_callable(cls, fn: Callable[[float], np.ndarray]) -> "EffortInput":
        def checked(t):
            return _vector13(fn(t), f"efforts at t = {t}")

        return cls(checked, "callable")

    @classmethod
    def from_table(cls, t, values, kind: str = "cubic") -> "EffortInput":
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

        return cls(fn, f"table of {t.size} samples, {kind}", breakpoints=None if kind == "cubic" else t)


def _vector13(v, what):
    v = np.asarray(v, dtype=float)
    if v.shape != (N_CONTROL,):
        raise ValueError(f"{what} must be 13 numbers ({', '.join(CONTROL_NAMES)}), got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{what} contains non-finite values")
    return v


# --------------------------------------------------------------------------- equations of motion

_QDD14 = np.vstack([np.zeros(N_CONTROL), np.eye(N_CONTROL)])


def mass_matrix_and_bias(model: Model, q, qd, loads: Loads | None = None,
                         efforts_fn: EffortFn | None = None):
    """A (13 x 13) and D (13,) of (7.12) at one state, by (7.21)-(7.24)."""
    efforts_fn = efforts_fn or default_efforts_fn()
    q14 = np.broadcast_to(np.asarray(q, dtype=float), (N_CONTROL + 1, N_CONTROL))
    qd14 = np.broadcast_to(np.asarray(qd, dtype=float), (N_CONTROL + 1, N_CONTROL))
    Q = efforts_fn(model, q14, qd14, _QDD14, loads)
    D = Q[0]  # (7.22)
    A = (Q[1:] - D).T  # (7.24): column l from qdd = e_l
    return A, D


def mass_matrix_and_bias_batch(model: Model, q, qd, loads: Loads | None = None,
                               efforts_fn: EffortFn | None = None):
    """A (K, 13, 13) and D (K, 13) at K states, in one call of 14 K samples."""
    efforts_fn = efforts_fn or default_efforts_fn()
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    k = q.shape[0]
    m = N_CONTROL + 1
    Q = efforts_fn(model, np.repeat(q, m, axis=0), np.repeat(qd, m, axis=0), np.tile(_QDD14, (k, 1)), loads)
    Q = Q.reshape(k, m, N_CONTROL)
    D = Q[:, 0]
    return np.swapaxes(Q[:, 1:] - D[:, None], 1, 2), D


def solve_accelerations(A, D, Q, free=None):
    """qdd = A^-1 (Q - D), (7.17)-(7.20), by Cholesky; with ``free`` given,
    only those parameters move (the others have qdd = 0)."""
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(D)) and np.all(np.isfinite(Q))):
        raise DynamicsError("the equations of motion contain non-finite values (A, D or the efforts)")
    asym = np.abs(A - A.T).max()
    scale = np.abs(A).max()
    if not asym <= 1e-9 * scale:
        raise DynamicsError(f"mass matrix is not symmetric (asymmetry {asym:.3g} of {scale:.3g})")
    rhs = Q - D
    if free is not None:
        idx = np.flatnonzero(free)
        A = A[np.ix_(idx, idx)]
        rhs = rhs[idx]
    try:
        c = scipy.linalg.cho_factor(A, lower=True, check_finite=True)
    except np.linalg.LinAlgError as exc:
        raise DynamicsError(f"mass matrix is not positive definite: {exc}") from None
    x = scipy.linalg.cho_solve(c, rhs)
    if free is None:
        return x
    out = np.zeros(N_CONTROL)
    out[idx] = x
    return out


# --------------------------------------------------------------------------- simulation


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


def simulate(model: Model, efforts: EffortInput, t_span, q0, qd0, *, loads: Loads | None = None,
             free=None, t_eval=None, method: str = "DOP853", rtol: float = 1e-10, atol: float = 1e-12,
             efforts_fn: EffortFn | None = None, max_step: float = np.inf) -> Simulation:
    """Integrate (7.26) from (q0, qd0) over t_span under the given efforts.

    ``free`` (13 bools, default all): parameters not free are locked at their
    initial value. Returns the states at t_eval (default: the solver's steps)
    with the accelerations and efforts there.
    """
    efforts_fn = efforts_fn or default_efforts_fn()
    q0 = _vector13(q0, "q0")
    qd0 = _vector13(qd0, "qd0")
    free = np.ones(N_CONTROL, bool) if free is None else np.asarray(free, bool)
    if free.shape != (N_CONTROL,):
        raise ValueError(f"free must be 13 booleans, got shape {free.shape}")
    qd0 = np.where(free, qd0, 0.0)
    nfev = [0]

    def accel(t, q, qd):
        A, D = mass_matrix_and_bias(model, q, qd, loads, efforts_fn)
        nfev[0] += 1
        return solve_accelerations(A, D, efforts(t, q, qd), None if free.all() else free)

    def rhs(t, x):  # (7.26): X = [q, s], s = qd (7.25)
        q, qd = x[:N_CONTROL], x[N_CONTROL:]
        return np.concatenate([qd, accel(t, q, qd)])

    sol = _integrate(rhs, t_span, np.concatenate([q0, qd0]), efforts.breakpoints, method=method, rtol=rtol,
                     atol=atol, t_eval=t_eval, max_step=max_step)
    q = sol.y[:N_CONTROL].T
    qd = sol.y[N_CONTROL:].T
    n_solver = nfev[0]
    eff = np.array([efforts(t, qq, vv) for t, qq, vv in zip(sol.t, q, qd)]) if sol.t.size else np.zeros((0, 13))
    qdd = np.zeros_like(q)
    if sol.t.size:  # the accelerations at the outputs, all states in one batched call
        A, D = mass_matrix_and_bias_batch(model, q, qd, loads, efforts_fn)
        idx = np.flatnonzero(free)
        qdd[:, idx] = np.linalg.solve(A[:, idx][:, :, idx], (eff - D)[:, idx, None])[..., 0]
    return Simulation(sol.t, q, qd, qdd, eff, n_solver, sol.message, bool(sol.success))


@dataclass
class _Solution:
    t: np.ndarray
    y: np.ndarray
    message: str
    success: bool


def _integrate(rhs, t_span, x0, breakpoints, *, t_eval=None, **kw) -> _Solution:
    """solve_ivp, restarted at each breakpoint inside t_span: an error-controlled
    method that steps over a kink of its right-hand side (a linearly
    interpolated or held table) wastes hundreds of rejected steps on it."""
    t0, t1 = float(t_span[0]), float(t_span[1])
    cuts = [t0] + ([] if breakpoints is None else [float(b) for b in breakpoints if t0 < b < t1]) + [t1]
    te_all = None if t_eval is None else np.asarray(t_eval, dtype=float)
    ts, ys = [], []
    x = np.asarray(x0, dtype=float)
    message = ""
    for i, (a, b) in enumerate(zip(cuts[:-1], cuts[1:])):
        last = i == len(cuts) - 2
        te, drop_end = None, not last
        if te_all is not None:
            # each segment ends on b, whose state starts the next one; b is an
            # output of the segment after it (or of the last, if asked for)
            te = te_all[(te_all >= a) & ((te_all <= b) if last else (te_all < b))]
            drop_end = te.size == 0 or te[-1] != b
            if drop_end:
                te = np.append(te, b)
        sol = scipy.integrate.solve_ivp(rhs, (a, b), x, t_eval=te, **kw)
        message = sol.message
        if not sol.success:
            ts.append(sol.t)
            ys.append(sol.y)
            return _Solution(np.concatenate(ts), np.concatenate(ys, axis=1), message, False)
        x = sol.y[:, -1]
        keep = slice(0, -1) if drop_end else slice(None)
        ts.append(sol.t[keep])
        ys.append(sol.y[:, keep])
    return _Solution(np.concatenate(ts), np.concatenate(ys, axis=1), message, True)


def round_trip_efforts(model: Model, motion, loads: Loads | None = None,
                       efforts_fn: EffortFn | None = None) -> EffortInput:
    """The efforts that inverse dynamics computes along ``motion``, as a
    callable of time: fed to ``simulate`` they must reproduce the motion."""
    efforts_fn = efforts_fn or default_efforts_fn()

    def fn(t):
        q, qd, qdd = motion.evaluate(np.array([t]))
        return efforts_fn(model, q, qd, qdd, loads)[0]

    return EffortInput(fn, "inverse dynamics of the imposed motion")


# --------------------------------------------------------------------------- coupled mode


def coupled_efforts(model: Model, commands, voltages=None) -> EffortInput:
    """Efforts delivered by the 13 actuator models driven by position commands.

    ``commands`` has ``evaluate(t) -> (q, qd, qdd)`` like a Motion (q is
    used). Each actuator is a DC motor whose position loop sets the voltage
    (actuators.ServoModel.effort, LinearActuatorModel.effort): the effort it
    delivers depends on the command and on its own position and speed, within
    its envelope, so a servo too weak for the motion visibly lags. With
    ``simulate`` this is the coupled mode.
    """
    from .actuators import actuator_models

    acts = actuator_models(model)
    volts = [None] * N_CONTROL if voltages is None else [
        float(v) for v in np.broadcast_to(np.asarray(voltages, float), (N_CONTROL,))]

    def fn(t, q, qd):
        cmd = commands.evaluate(np.array([t]))[0][0]
        return np.array([float(a.effort(c, x, v, u)) for a, c, x, v, u in zip(acts, cmd, q, qd, volts)])

    return EffortInput(fn, "actuator models driven by position commands", state_dependent=True)


def actuator_states(model: Model, sim: Simulation, commands, voltages=None):
    """Per sample and actuator, the status (actuators.Status values) of a
    coupled run: limited when its loop asks for more than full voltage."""
    from .actuators import actuator_models

    acts = actuator_models(model)
    volts = [None] * N_CONTROL if voltages is None else [
        float(v) for v in np.broadcast_to(np.asarray(voltages, float), (N_CONTROL,))]
    cmd = commands.evaluate(sim.t)[0]
    out = np.empty(sim.q.shape, dtype=object)
    for k, a in enumerate(acts):
        out[:, k] = [a.status_at(c, x, v, volts[k]).value for c, x, v in zip(cmd[:, k], sim.q[:, k], sim.qd[:, k])]
    return out
