"""A direct-dynamics run of chapter 7, (7.26), streamed, with its end-stop events.

The first-order system (7.25)-(7.27) in the 26 states is integrated by scipy's error-controlled methods
(DOP853, Dormand-Prince 8(5,3), by default: the motion is smooth and not stiff, and at the tolerances
that reproduce the imposed motion to 1e-6 (rtol ~1e-10) an 8th-order method needs several times fewer
right-hand sides than RK45) or by RK4 at a fixed step (:mod:`.integrators`; the coupled mode, whose
sampled controllers restart the integrator at each tick, steps it in compiled chunks,
:mod:`.direct_kernel`). The efforts come from :mod:`.effort_inputs` or :mod:`.coupling`, the equations
of motion from :mod:`.eom`, the outputs are gathered by :mod:`.direct_outputs`.

The module is somewhat over 600 lines, one algorithm that reads better whole: the stepping, the
location of stops and releases within a step, the plastic impacts and the active set of held contacts
act on the same state and restart the same integration, and split apart each would need the others'
internals.
"""
from __future__ import annotations

import collections
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.integrate
import scipy.linalg
import scipy.optimize

from . import direct_kernel, dynamics
from .direct_outputs import SOLVE_ERRORS, Chunk, OutputBuffer, OutputFailed
from .dynamics import Loads
from .effort_inputs import EffortInput, vector13
from .eom import EffortFn, StateEom, mass_matrix_and_bias, solve_accelerations
from .errors import AssemblyError
from .integrators import METHODS, RK4, rk4_dense
from .model import CONTROL_NAMES, N_CONTROL, Model
from .timegrid import TimeArray, TimeGrid

Array = npt.NDArray[np.float64]
Bools = npt.NDArray[np.bool_]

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
STOP_TOLERANCE = direct_kernel.STOP_TOLERANCE  # the compiled stepper's too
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

    t: Array
    q: Array
    qd: Array
    qdd: Array
    efforts: Array
    nfev: int
    message: str
    success: bool
    events: list[StopEvent] = field(default_factory=list)  # in time order
    held: Bools | None = None  # (K, 13) bool: held at an end stop at that sample


Times = TimeGrid | TimeArray


class _Cursor:
    """The next output time of a DirectRun, read from its grid a block at a time."""

    BLOCK = 4096

    def __init__(self, grid: Times | None):
        self.grid = grid
        self.k = 0
        self.k0 = 0
        self.block = np.zeros(0)
        self.next: float | None = None
        if grid is not None and grid.size:
            self._load()

    def _load(self) -> None:
        assert self.grid is not None
        self.k0 = self.k
        self.block = self.grid.times(self.k, min(self.k + self.BLOCK, self.grid.size))
        self.next = float(self.block[0]) if self.block.size else None

    def advance(self) -> None:
        assert self.grid is not None
        self.k += 1
        if self.k >= self.grid.size:
            self.next = None
        elif self.k - self.k0 >= self.block.size:
            self._load()
        else:
            self.next = float(self.block[self.k - self.k0])

    def take(self, t_hi: float) -> Array:
        """The output times up to t_hi not taken yet, in order (the block's slice when it holds them)."""
        parts = []
        while self.next is not None and self.next <= t_hi:
            i = self.k - self.k0
            j = int(np.searchsorted(self.block, t_hi, side="right"))
            parts.append(self.block[i:j])
            self.k += j - i - 1
            self.advance()
        return np.concatenate(parts) if parts else np.zeros(0)


class _Interpolant:
    """The dense output of a solver's last step, made when first needed."""

    def __init__(self, solver: Any):
        self.solver = solver
        self.fn: Callable[[Any], Array] | None = None

    def __call__(self, t: Any) -> Array:
        if self.fn is None:
            self.fn = self.solver.dense_output()
        out: Array = self.fn(t)
        return out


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

    def __init__(self, model: Model, efforts: EffortInput, t_span: npt.ArrayLike, q0: npt.ArrayLike,
                 qd0: npt.ArrayLike, *, loads: Loads | None = None, free: npt.ArrayLike | None = None,
                 t_eval: Times | npt.ArrayLike | None = None, method: str = "DOP853", rtol: float = 1e-10,
                 atol: float = 1e-12, efforts_fn: EffortFn | None = None, max_step: float = np.inf,
                 stops: bool | npt.ArrayLike | None = True, min_step: float = MIN_STEP, step: float | None = None,
                 chunk: int = CHUNK, progress: Callable[[float], None] | None = None):
        self.model = model
        self.efforts = efforts
        self.loads = loads
        self.efforts_fn = efforts_fn or dynamics.efforts
        self._eom: StateEom | None = None  # made at the first right-hand side
        self.q0 = vector13(q0, "q0")
        qd0a = vector13(qd0, "qd0")
        free_a = np.ones(N_CONTROL, bool) if free is None else np.asarray(free, bool)
        if free_a.shape != (N_CONTROL,):
            raise ValueError(f"free must be 13 booleans, got shape {free_a.shape}")
        self.free = free_a
        self.qd0 = np.where(free_a, qd0a, 0.0)
        span = np.asarray(t_span, dtype=float).reshape(-1)
        self.t0, self.t1 = float(span[0]), float(span[-1])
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
        self.grid: Times | None = (None if t_eval is None else t_eval if isinstance(t_eval, TimeGrid | TimeArray)
                                   else TimeArray(t_eval))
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

    def _accel(self, t: float, q: Array, qd: Array, free_eff: Bools) -> tuple[Array, Array, Array, Array]:
        if self.efforts_fn is dynamics.efforts:
            if self._eom is None:
                self._eom = StateEom(self.model, self.loads)
            A, D = self._eom(q, qd)
        else:
            A, D = mass_matrix_and_bias(self.model, q, qd, self.loads, self.efforts_fn)
        self.nfev += 1
        Q = self.efforts(t, q, qd)
        return A, D, Q, solve_accelerations(A, D, Q, None if free_eff.all() else free_eff)

    def _rhs(self, free_eff: Bools, b: float | None = None) -> Callable[[float, Array], Array]:
        # Within a segment ending on a breakpoint b the efforts are their left
        # limit there: the last stage of a step landing on b must not see the
        # jump (or kink) that belongs to the next segment, or every such step
        # is rejected down to ~1e-10 s.
        b_left = None if b is None or self.efforts.breakpoints is None else np.nextafter(b, -np.inf)

        compiled = direct_kernel.StateRhs(self.model, self.loads) if self.efforts_fn is dynamics.efforts else None
        free_c = np.ascontiguousarray(free_eff, dtype=np.bool_)
        imposed = self.efforts.imposed
        if imposed is not None and imposed.loads is not self.loads:
            imposed = None  # the efforts are the inverse dynamics under other loads than the run's

        def rhs(t: float, x: Array) -> Array:
            te = t if b_left is None else min(t, b_left)
            if compiled is not None and imposed is not None:
                out = compiled.imposed(np.array(imposed.at(te)), x, free_c)
                if out is not None:
                    self.nfev += 1
                    return out
            q, qd = x[:N_CONTROL], x[N_CONTROL:]
            if compiled is not None and imposed is None:
                out = compiled(x, self.efforts(te, q, qd), free_c)
                if out is not None:
                    self.nfev += 1
                    return out
            return np.concatenate([qd, self._accel(te, q, qd, free_eff)[3]])

        return rhs

    def _push(self, t: float, x: Array, held: Bools, side: Array, free_eff: Bools) -> Array:
        """Force each held stop must exert to hold its parameter, positive when
        pushing it back inside (A qdd + D = Q + lambda, (7.12) with the stop)."""
        q, qd = x[:N_CONTROL], x[N_CONTROL:]
        A, D, Q, qdd = self._accel(t, q, qd, free_eff)
        lam = A @ qdd + D - Q
        return np.where(held, -side * lam, np.inf)

    # ------------------------------------------------------------------ the run

    def chunks(self) -> Iterator[Chunk]:
        """Iterate the output samples as :class:`Chunk` objects."""
        efforts = self.efforts
        x = np.concatenate([self.q0, self.qd0])
        t = self.t0
        held = np.zeros(N_CONTROL, bool)
        side = np.zeros(N_CONTROL)  # -1 at the lower stop, +1 at the upper
        free_eff = self.free.copy()
        buf = OutputBuffer(self)
        cursor = _Cursor(self.grid)

        def emit(t_hi: float, interp: _Interpolant | None, x_hi: Array) -> None:
            """The outputs in (last, t_hi], from the step's interpolant: one call for all of them (scipy's
            dense outputs take an array of times; a call per output cost more than the step)."""
            times = cursor.take(t_hi)
            if not times.size:
                return
            xs = np.empty((times.size, x_hi.size))
            xs[:] = x_hi
            inner = times != t_hi
            if interp is not None and inner.any():
                xs[inner] = np.asarray(interp(times[inner])).T
            buf.add_many(times, xs, held)

        def latch() -> None:
            buf.settle()  # the outputs so far had the previous period's drive
            assert efforts.latch is not None  # only a sampled input has periods
            efforts.latch(t, x[:N_CONTROL], x[N_CONTROL:])

        def finish(message: str, success: bool) -> None:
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
            stepper = self._compiled_stepper()
            slow = False  # the next segment stepped in Python (the compiled stepper left a step to it)
            while t < self.t1:
                if stepper is not None and not slow:
                    buf.settle()  # the outputs so far have the drive latched now, which the stepper changes
                    done = stepper.steps(t, x, free_eff, held, side, self._steps_for(self.chunk - buf.size))
                    self.nfev += done.nfev
                    if done.n:
                        self._emit_steps(done, cursor, buf, held, stepper)
                        x, t = done.x_end.copy(), float(done.t[-1, 1])
                        if self.progress is not None:
                            self.progress(t)
                        yield from buf.full()
                    if done.needs_latch:
                        latch()
                    slow = done.status != direct_kernel.DONE
                    continue
                slow = False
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
                            short = RK4(self._rhs(free_eff, b), t_old, x_old, te, te - t_old)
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
        except OutputFailed as out:
            finish(out.message, False)
            t = out.t
        except SOLVE_ERRORS as exc:
            finish(self.failure(t, x, exc), False)
        except KeyboardInterrupt:
            finish(f"interrupted at t = {t:.9g} s", False)
            self.interrupted = True
        self.t_reached = t
        try:
            yield from buf.flush()
        except OutputFailed as out:  # an output the integrator passed but whose accelerations fail
            if self.success:
                finish(out.message, False)
            self.t_reached = min(self.t_reached, out.t)

    def _compiled_stepper(self) -> direct_kernel.CoupledStepper | None:
        """The compiled RK4 of the coupled mode, when this run is one (sampled controllers, the compiled
        equations of motion, a step the stall detector cannot catch); else None."""
        coupled = self.efforts.coupled
        if (self.method != "RK4" or coupled is None or self.efforts.breakpoints is not None
                or self.efforts_fn is not dynamics.efforts or not self.step >= STALL_MEAN_STEP):
            return None
        return direct_kernel.CoupledStepper(self.model, self.loads, coupled, self.t0, self.t1, self.step, self.stops,
                                            self.chunk)

    def _steps_for(self, outputs: int) -> int | None:
        """How many steps give about this many outputs (None: as many as the stepper holds)."""
        if isinstance(self.grid, TimeGrid):
            return max(1, int(outputs * self.grid.dt / self.step))
        return None

    def _emit_steps(self, done: direct_kernel.Steps, cursor: _Cursor, buf: OutputBuffer, held: Bools,
                    stepper: direct_kernel.CoupledStepper) -> None:
        """The outputs within the compiled steps: at a step's end its state, efforts and accelerations as the
        stepper computed them; within a step, RK4's continuous extension, the efforts of its drive."""
        ends = done.t[:, 1]
        if self.grid is None:
            buf.add_block(ends.copy(), done.x[:, 1].copy(), held, done.efforts.copy(), done.qdd.copy())
            return
        times = cursor.take(float(ends[-1]))
        if not times.size:
            return
        i = np.searchsorted(ends, times, side="left")
        at_end = ends[i] == times
        if at_end.all():
            buf.add_block(times, done.x[i, 1], held, done.efforts[i], done.qdd[i])
            return
        x = done.x[i, 1].copy()
        eff = done.efforts[i].copy()
        bank = stepper.drive.bank
        for j in np.flatnonzero(~at_end):
            s = i[j]
            t_old, t_new = done.t[s]
            k1, k2, k3, k4 = done.k[s]
            x[j] = rk4_dense(t_old, t_new - t_old, done.x[s, 0], k1, k2, k3, k4, times[j])
            eff[j] = bank.effort(done.u[s], x[j, N_CONTROL:])
        buf.add_block(times, x, held, eff, None)

    def failure(self, t: float, x: Array, exc: BaseException) -> str:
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

    def _is_tick(self, t: float) -> bool:
        assert self.efforts.period is not None  # only a sampled input has ticks
        n = (t - self.t0) / self.efforts.period
        return abs(n - round(n)) < 1e-6

    interrupted = False

    def _boundary(self, t: float) -> float:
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

    def _solver(self, rhs: Callable[[float, Array], Array], t: float, x: Array, b: float,
                h_last: float | None) -> Any:
        if self.method == "RK4":
            return RK4(rhs, t, x, b, self.step)
        cls = getattr(scipy.integrate, self.method)
        opts = dict(self.options)
        if h_last is not None and b > t:
            opts["first_step"] = min(h_last, b - t)
        return cls(rhs, t, x, b, **opts)

    def _event(self, t_old: float, x_old: Array, t_new: float, x_new: Array, interp: _Interpolant, held: Bools,
               side: Array, free_eff: Bools) -> tuple[float, Array, tuple[str, int, str, float]] | None:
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
                def g(tt: float, k: int = int(k), limit: float = limit, inward: float = inward) -> float:
                    return inward * (interp(tt)[k] - limit) + 0.5 * STOP_TOLERANCE
                g_old = inward * (x_old[k] - limit) + 0.5 * STOP_TOLERANCE
                te = t_old if g_old <= 0.0 else \
                    scipy.optimize.brentq(g, t_old, t_new, xtol=1e-14 * max(1.0, abs(t_new)), rtol=1e-15)
                if best is None or te < best[0]:
                    best = (te, ("stop", int(k), end, float(limit)))
        if held.any():
            push = self._push(t_new, x_new, held, side, free_eff)
            for k in np.flatnonzero(held & (push < 0.0)):
                def p(tt: float, k: int = int(k)) -> float:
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

    def _apply(self, te: float, xe: Array, what: tuple[str, int, str, float], held: Bools,
               side: Array) -> tuple[Array, Bools, Array]:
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

    def _contacts(self, t: float, x: Array, candidates: Bools, side: Array) -> Bools:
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
    def _scale(self) -> Array:
        # compare a force on a rod (N) with a torque on a servo (N m) per metre of lever
        return np.where(self._linear, 1e-2, 1.0)

    def _stalled(self, t: float, x: Array, free_eff: Bools, what: str) -> str:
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
    def _linear(self) -> Bools:
        return np.array([a.kind == "linear" for a in self.model.actuators])


def simulate(model: Model, efforts: EffortInput, t_span: npt.ArrayLike, q0: npt.ArrayLike, qd0: npt.ArrayLike, *,
             loads: Loads | None = None, free: npt.ArrayLike | None = None,
             t_eval: Times | npt.ArrayLike | None = None, method: str = "DOP853", rtol: float = 1e-10,
             atol: float = 1e-12, efforts_fn: EffortFn | None = None, max_step: float = np.inf,
             stops: bool | npt.ArrayLike | None = True, min_step: float = MIN_STEP,
             step: float | None = None) -> Simulation:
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


