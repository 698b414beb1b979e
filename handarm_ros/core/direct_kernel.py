"""The coupled mode's RK4, compiled (numba): a chunk of fixed steps in one call.

Between the sampled controllers' ticks the coupled mode's right-hand side is (7.26) with the efforts
E_s (u - w / w_0) of the latched drive fractions u (core.drive, the one drive law): at each stage A and D
of (7.12) by :func:`.eom_kernel.assemble` and the solve of (7.17)-(7.20) on the free parameters by
:func:`.eom_kernel.solve_inline`, the assembly and solve the plant's step runs (there through
``mass_and_bias`` and ``solve``, the same code as functions). At each tick the controllers latch
u = duty(command, q). The steps are those of :class:`.integrators.RK4` (the same stages, the last step of
a segment landing on its end), so a run may switch between this and the Python stepping at any step.

A call stops, before taking it, at the first step whose end would need the run's event handling (a free
parameter past its end stop, or a held one whose stop would pull: :class:`.direct_run.DirectRun` locates
those), or that cannot be evaluated (a loop that cannot close, a mass matrix not positive definite); the
Python stepping then takes that step and reports what happened. It also stops when its output arrays are
full, or at a tick whose command it was not given.

:func:`_eom`, :func:`_inverse_dynamics`, :func:`_drive_solve` and the ``unpack`` and
:func:`.workspace.for_fm` of each entry point are this module's only calls into the kernels of
:mod:`.eom_kernel` and :mod:`.fast`, all inlined: a compiled call passing the model and the workspace costs
a reference count per array, some 0.7 us, at every right-hand side. A right-hand side at one state is
:func:`.eom_kernel.accelerations_one`, the one the benchmarks time; :func:`output_accelerations` gives the
accelerations of a chunk of outputs in one call.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from numba import njit

from . import drive, packed
from .dynamics import Loads
from .eom_kernel import accelerations_one, assemble, solve_inline
from .dynamics_kernel import dynamics_one
from .fast import load_arrays, unpack
from .kinematics_kernel import kinematics_one
from .model import Model
from .packed import FastModel
from .workspace import Workspace, for_fm, kernel_salt

if TYPE_CHECKING:
    from .coupling import CoupledDrive

F = npt.NDArray[np.float64]
I = npt.NDArray[np.int64]  # noqa: E741
B = npt.NDArray[np.bool_]

# Rows of the actuator block (13 columns): stall effort, no-load speed, loop gain, deadband, command clip
STALL, W0, GAIN, DEADBAND, LOWER, UPPER = range(6)
N_BANK = 6
# Status of coupled_steps
DONE, EVENT, FAILED = 0, 1, 2
# info[...] of coupled_steps
STEPS, NFEV, NEEDS_LATCH = 0, 1, 2
STOP_TOLERANCE = 1e-12  # direct_run's: a parameter this far beyond its end stop is at it (m or rad)
N = 13
COMMAND_BLOCK = 4096  # ticks of position commands evaluated at once by CoupledStepper

# The kernels below inline the mechanics of fast.py, eom_kernel.py and drive.py: each is a closure over
# workspace.kernel_salt() (part of numba's cache key).


# Inlined into the kernels below, as everything they call with the model or the workspace: a call that is
# not inlined costs a reference count per array of each (some 50), about 0.7 us, at every right-hand side.
@njit(inline="always")
def _eom(fm: FastModel, ws: Workspace, g: F, tf: F, tm: F, q: F, qd: F) -> int:
    """A, D of (7.12) at (q, qd) into ws.A, ws.D (:func:`.eom_kernel.assemble`); 0, or non-zero when a loop
    cannot close."""
    return assemble(fm, ws, q, qd, g, tf, tm)


@njit(inline="always")
def _inverse_dynamics(fm: FastModel, ws: Workspace, g: F, tf: F, tm: F, xm: F, out: F) -> int:
    """The efforts (6.1) of the motion sample xm (3, 13) = q, qd, qdd into out; 0, or non-zero when a value
    is not finite or a loop cannot close."""
    for r in range(3):
        for k in range(N):
            if not math.isfinite(xm[r, k]):
                return 2
    if kinematics_one(fm, ws, xm[0], xm[1], xm[2], False, True):
        return 1
    dynamics_one(fm, ws, xm[2], g, tf, tm, out)
    return 0


@njit(inline="always")
def _drive_solve(bank: F, u: F, free: B, qd: F, A: F, D: F, Q: F, L: F, rhs: F, out: F) -> int:
    """The efforts of the latched drive u at the speeds qd into Q, qdd on the free parameters into out."""
    for k in range(N):
        Q[k] = drive.effort(bank[STALL, k], bank[W0, k], u[k], qd[k])
    return solve_inline(A, D, Q, free, L, rhs, out)


def _make_kernel(salt: str) -> Any:  # a numba dispatcher
    @njit(cache=True)
    def coupled_steps(fb: F, ib: I, cb: npt.NDArray[np.complex128], g: F, tf: F, tm: F, bank: F, commands: F,
                      n_first: int, x0: F, u0: F, tt: F, free: B, held: B, side: F, stops: F, check_stops: bool,
                      out_t: F, out_x: F, out_k: F, out_u: F, out_e: F, out_a: F, x_end: F, u_end: F,
                      info: I) -> int:
        """RK4 steps of the coupled mode from (tt[0], x0 (26,)) under the drive u0 latched at the last tick.

        tt (4,): t, t0 (the first tick), the controllers' period, t1 (the run's end), h (the step) follows
        in tt[4]. commands (M, 13): the position commands at the ticks t0 + n period, n = n_first ...
        n_first + M - 1. bank (6, 13): the rows STALL ... UPPER. free, held (13,) bools, side (13,) -1 or
        +1 at a held lower or upper stop; stops (13, 2), checked when check_stops.

        Step i: out_t[i] (2,) its start and end, out_x[i] (2, 26) the states there, out_k[i] (4, 26) its
        stages, out_u[i] the drive in it, out_e[i], out_a[i] the efforts and accelerations at its end.
        x_end, u_end: the state and latched drive reached; info: [steps, right-hand sides, 1 when stopped at
        a tick to latch without its command]. Returns DONE, EVENT or FAILED (see the module docstring)."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        fm = unpack(fb, ib, cb)
        ws = for_fm(fm)
        tf, tm = tf[0], tm[0]  # one tip load for all states
        t, t0, period, t1, h = tt[0], tt[1], tt[2], tt[3], tt[4]
        A, D = ws.A, ws.D  # what _eom assembles
        Q = np.empty(N)
        L = np.empty((N, N))
        rhs = np.empty(N)
        x = np.empty(2 * N)
        xs = np.empty(2 * N)
        xn = np.empty(2 * N)
        k = np.empty((4, 2 * N))
        a_end = np.empty(N)
        u = np.empty(N)
        for i in range(2 * N):
            x[i] = x0[i]
        for i in range(N):
            u[i] = u0[i]
        info[STEPS] = 0
        info[NFEV] = 0
        info[NEEDS_LATCH] = 0
        status = DONE
        capacity = out_t.shape[0]
        n_steps = 0
        nfev = 0
        ready = False  # A, D are those at x
        while t < t1 and n_steps < capacity:
            # the segment [t, b] up to the next tick, as DirectRun._boundary
            n_tick = math.floor((t - t0) / period + 1e-9) + 1.0
            b = min(t1, t0 + n_tick * period)
            hh = min(h, b - t)
            landing = t + hh >= b - 1e-12 * h
            if landing:
                hh = b - t
            # One evaluation site for the step's start (s = 0: A, D there are the last step's end's when
            # ready; the drive may have changed at a tick), its three stages and its end (s = 4: A, D there
            # serve its outputs, the event checks and the next step): the right-hand side is inlined once.
            failed = False
            c6 = hh / 6.0
            for s in range(5):
                if s == 0:
                    for i in range(2 * N):
                        xs[i] = x[i]
                elif s < 4:
                    c = hh / 2 if s < 3 else hh
                    for i in range(2 * N):
                        xs[i] = x[i] + c * k[s - 1, i]
                else:
                    for i in range(2 * N):
                        xn[i] = x[i] + c6 * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
                        xs[i] = xn[i]
                if s > 0 or not ready:
                    if _eom(fm, ws, g, tf, tm, xs[:N], xs[N:]):
                        failed = True
                        break
                    if s == 0:
                        nfev += 1
                if _drive_solve(bank, u, free, xs[N:], A, D, Q, L, rhs, a_end):
                    failed = True
                    break
                if s > 0:
                    nfev += 1
                if s < 4:
                    for i in range(N):
                        k[s, i] = xs[N + i]
                        k[s, N + i] = a_end[i]
            if failed:
                status = FAILED
                ready = False
                break
            t_new = b if landing else t + hh
            event = False
            if check_stops:
                for i in range(N):
                    if free[i] and (xn[i] < stops[i, 0] - STOP_TOLERANCE or xn[i] > stops[i, 1] + STOP_TOLERANCE):
                        event = True
            for i in range(N):
                if held[i]:
                    lam = D[i] - Q[i]  # the stop's force (A qdd + D - Q)_i, (7.12) with the stop
                    for j in range(N):
                        lam += A[i, j] * a_end[j]
                    if -side[i] * lam < 0.0:
                        event = True
            if event:
                status = EVENT
                ready = False
                break
            out_t[n_steps, 0] = t
            out_t[n_steps, 1] = t_new
            for i in range(2 * N):
                out_x[n_steps, 0, i] = x[i]
                out_x[n_steps, 1, i] = xn[i]
                for s in range(4):
                    out_k[n_steps, s, i] = k[s, i]
                x[i] = xn[i]
            for i in range(N):
                out_u[n_steps, i] = u[i]
                out_e[n_steps, i] = Q[i]
                out_a[n_steps, i] = a_end[i]
            n_steps += 1
            ready = True
            t = t_new
            if landing and t < t1:  # a tick: the controllers latch
                j = int(n_tick) - n_first
                if j < 0 or j >= commands.shape[0]:
                    info[NEEDS_LATCH] = 1
                    break
                for i in range(N):
                    u[i] = drive.duty(bank[GAIN, i], bank[W0, i], bank[DEADBAND, i], bank[LOWER, i],
                                      bank[UPPER, i], commands[j, i], x[i])
        for i in range(2 * N):
            x_end[i] = x[i]
        for i in range(N):
            u_end[i] = u[i]
        info[STEPS] = n_steps
        info[NFEV] = nfev
        return status

    return coupled_steps


coupled_steps = _make_kernel(kernel_salt())


def _make_rhs_imposed(salt: str) -> Any:  # a numba dispatcher
    @njit(cache=True)
    def rhs_imposed(fb: F, ib: I, cb: npt.NDArray[np.complex128], lb: F, xm: F, x: F, free: B, out: F) -> int:
        """The right-hand side of :func:`.eom_kernel.accelerations_one` under the efforts of the inverse
        dynamics of the motion sample xm (3, 13) (q, qd, qdd) with the same loads (lb (33,): gravity, the tip
        forces and moments, as accelerations_one's): the round trip's right-hand side in one call of few
        arguments (the dispatcher's cost is per argument, paid at every right-hand side)."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        fm = unpack(fb, ib, cb)
        ws = for_fm(fm)
        g, tf, tm = lb[0:3], lb[3:18].reshape((5, 3)), lb[18:33].reshape((5, 3))
        Q = ws.Q
        if _inverse_dynamics(fm, ws, g, tf, tm, xm, Q):
            return 3
        qdd = ws.qdd
        if _eom(fm, ws, g, tf, tm, x[:N], x[N:]):
            return 1
        if solve_inline(ws.A, ws.D, Q, free, ws.L, ws.rhs, qdd):
            return 2
        for i in range(N):
            out[i] = x[N + i]
            out[N + i] = qdd[i]
        return 0

    return rhs_imposed


rhs_imposed = _make_rhs_imposed(kernel_salt())


def _make_outputs(salt: str) -> Any:  # a numba dispatcher
    @njit(cache=True)
    def output_accelerations(fb: F, ib: I, cb: npt.NDArray[np.complex128], lb: F, x: F, eff: F, free: B,
                             qdd: F) -> int:
        """qdd (K, 13) = A^-1 (eff - D) of (7.17) at the K output states x (K, 26) on their free parameters
        free (K, 13) (0 on the others), A and D by :func:`.eom_kernel.mass_and_bias` and the solve by
        :func:`.eom_kernel.solve`, the ones of every right-hand side, in one call for a chunk of outputs.
        Returns the rows done: it stops at the first that is not finite, whose loops cannot close or whose
        solve fails (the caller's batched path then names the cause)."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        fm = unpack(fb, ib, cb)
        ws = for_fm(fm)
        g, tf, tm = lb[0:3], lb[3:18].reshape((5, 3)), lb[18:33].reshape((5, 3))
        for r in range(x.shape[0]):
            for i in range(2 * N):
                if not math.isfinite(x[r, i]):
                    return r
            if _eom(fm, ws, g, tf, tm, x[r, :N], x[r, N:]):
                return r
            if solve_inline(ws.A, ws.D, eff[r], free[r], ws.L, ws.rhs, qdd[r]):
                return r
        return x.shape[0]

    return output_accelerations


output_accelerations = _make_outputs(kernel_salt())


class StateRhs:
    """The right-hand side of (7.26) at one state in one compiled call (:func:`.eom_kernel.accelerations_one`,
    or :func:`rhs_imposed`), for an integrator:
    the loads checked once. Returns None where the compiled call refuses the state (the caller's Python
    path then names the cause)."""

    def __init__(self, model: Model, loads: Loads | None):
        self.blobs = packed.of(model).blobs
        self.lb = load_block(model, loads)

    def __call__(self, x: F, Q: F, free: B) -> F | None:
        xq = np.empty((3, N))
        xq[0], xq[1], xq[2] = x[:N], x[N:], Q
        out = np.empty(2 * N)
        out[:N] = x[N:]
        if accelerations_one(*self.blobs, xq, self.lb, np.ascontiguousarray(free, dtype=np.bool_), out[N:]):
            return None
        return out

    def imposed(self, xm: F, x: F, free: B) -> F | None:
        """The same under the inverse dynamics, at these loads, of the motion sample xm (3, 13)."""
        out = np.empty(2 * N)
        if rhs_imposed(*self.blobs, self.lb, _writeable(xm), _writeable(x), free, out):
            return None
        return out


def load_block(model: Model, loads: Loads | None) -> F:
    """The loads as the kernels of few arguments take them (lb (33,): gravity, the tip forces (5, 3) and
    moments (5, 3)), checked once (data.check_loads's ValueError)."""
    g, tf, tm = load_arrays(model, loads, 1)
    return np.concatenate([np.ravel(g), np.ravel(tf[0]), np.ravel(tm[0])])


def _writeable(x: F) -> F:
    """x as a writeable C-contiguous float64 array, the kernels' one specialisation (a read-only view would
    load another from the cache, inside the integration); a copy only when it is not one already."""
    a = np.ascontiguousarray(x, dtype=np.float64)
    return a if a.flags.writeable else a.copy()


@dataclass
class Steps:
    """What one :meth:`CoupledStepper.steps` call did: its status, the steps taken (arrays of the
    stepper's, valid until the next call), the right-hand sides evaluated, and whether it stopped at a tick
    to latch without the command there."""

    status: int
    n: int
    nfev: int
    needs_latch: bool
    t: F  # (n, 2): each step's start and end
    x: F  # (n, 2, 26): the states there
    k: F  # (n, 4, 26): its stages
    u: F  # (n, 13): the drive in it
    efforts: F  # (n, 13) at its end
    qdd: F  # (n, 13) at its end
    x_end: F  # (26,) the state reached


class CoupledStepper:
    """The coupled mode's RK4 at a fixed step h over [t0, t1], in compiled chunks of at most ``capacity``
    steps (:func:`coupled_steps`), for :class:`.direct_run.DirectRun`."""

    def __init__(self, model: Model, loads: Loads | None, drive_: CoupledDrive, t0: float, t1: float, h: float,
                 stops: F | None, capacity: int):
        self.blobs = packed.of(model).blobs
        self.g, self.tf, self.tm = load_arrays(model, loads, 1)
        bank = drive_.bank
        self.drive = drive_
        self.bank = np.ascontiguousarray(np.array([bank.stall, bank.w0, bank.gain, bank.deadband, bank.lower,
                                                   bank.upper], dtype=np.float64))
        self.t0, self.t1, self.h, self.period = float(t0), float(t1), float(h), float(drive_.period)
        self.check_stops = stops is not None
        self.stops = np.ascontiguousarray(np.zeros((N, 2)) if stops is None else stops, dtype=np.float64)
        self.capacity = max(1, int(capacity))
        s = self.capacity
        self.out_t = np.empty((s, 2))
        self.out_x = np.empty((s, 2, 2 * N))
        self.out_k = np.empty((s, 4, 2 * N))
        self.out_u = np.empty((s, N))
        self.out_e = np.empty((s, N))
        self.out_a = np.empty((s, N))
        self.info = np.zeros(3, np.int64)
        self._block = np.zeros((0, N))  # commands at the ticks _block_first, _block_first + 1, ...
        self._block_first = 0
        self._last_tick = math.ceil((self.t1 - self.t0) / self.period) + 1

    def _commands(self, n_first: int, count: int) -> F:
        """The position commands at the ticks n_first ... n_first + count - 1 (at t0 + n period), from a block
        evaluated ahead: a call of the commands' evaluate costs more than a tick of it (the block is at most
        COMMAND_BLOCK ticks, or up to the run's end)."""
        if not (self._block_first <= n_first and n_first + count <= self._block_first + self._block.shape[0]):
            m = max(count, min(COMMAND_BLOCK, self._last_tick - n_first + 2))
            n = n_first + np.arange(m, dtype=float)
            self._block = np.ascontiguousarray(self.drive.command(self.t0 + n * self.period), dtype=np.float64)
            self._block_first = n_first
        i = n_first - self._block_first
        return self._block[i:i + count]

    def steps(self, t: float, x: F, free: B, held: B, side: F, limit: int | None = None) -> Steps:
        """At most ``limit`` (default: capacity) steps from (t, x) under the drive latched last
        (self.drive.u), which it updates at each tick."""
        s = self.capacity if limit is None else max(1, min(int(limit), self.capacity))
        n_first = math.floor((t - self.t0) / self.period + 1e-9) + 1
        commands = self._commands(n_first, int(math.ceil(s * self.h / self.period)) + 2)  # the ticks it may reach
        tt = np.array([t, self.t0, self.period, self.t1, self.h])
        x_end = np.empty(2 * N)
        u_end = np.empty(N)
        status = coupled_steps(*self.blobs, self.g, self.tf, self.tm, self.bank, commands, int(n_first),
                               np.ascontiguousarray(x, dtype=np.float64), np.array(self.drive.u, dtype=np.float64),
                               tt, np.ascontiguousarray(free, dtype=np.bool_),
                               np.ascontiguousarray(held, dtype=np.bool_),
                               np.ascontiguousarray(side, dtype=np.float64), self.stops, self.check_stops,
                               self.out_t[:s], self.out_x[:s], self.out_k[:s], self.out_u[:s], self.out_e[:s],
                               self.out_a[:s], x_end, u_end, self.info)
        self.drive.u = u_end
        m = int(self.info[STEPS])
        return Steps(int(status), m, int(self.info[NFEV]), bool(self.info[NEEDS_LATCH]), self.out_t[:m],
                     self.out_x[:m], self.out_k[:m], self.out_u[:m], self.out_e[:m], self.out_a[:m], x_end)


class _Hold:
    """Position commands that hold q: what :func:`warm` drives."""

    def __init__(self, q: F):
        self.q = q

    def evaluate(self, t: npt.ArrayLike) -> tuple[F]:
        return (np.tile(self.q, (np.asarray(t).size, 1)),)


def warm(model: Model, loads: Loads | None = None) -> None:
    """Compile (or load from numba's cache) the right-hand sides (:class:`StateRhs`), :func:`output_accelerations`
    and :func:`coupled_steps`: at rest mid-range."""
    from .coupling import ActuatorBank, CoupledDrive

    q = np.mean(model.admissible_ranges, axis=1)
    x = np.concatenate([q, np.zeros_like(q)])
    StateRhs(model, loads)(x, np.zeros(N), np.ones(N, bool))
    StateRhs(model, loads).imposed(np.stack([q, q * 0.0, q * 0.0]), x, np.ones(N, bool))
    output_accelerations(*packed.of(model).blobs, load_block(model, loads), x[None].copy(), np.zeros((1, N)),
                         np.ones((1, N), bool), np.empty((1, N)))
    hold = CoupledDrive(ActuatorBank.of(model), _Hold(q), 1e-3)
    stepper = CoupledStepper(model, loads, hold, 0.0, 1e-3, 1e-3, model.admissible_ranges, 1)
    stepper.steps(0.0, np.concatenate([q, np.zeros_like(q)]), np.ones(N, bool), np.zeros(N, bool), np.zeros(N))
