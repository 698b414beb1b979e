"""Compiled step of the plant's coupled mode (numba): what :class:`.plant.Plant` runs at 1 kHz, its only step.

One call advances one fixed step (all its substeps) of the coupled mode: at each stage of the method
A and D of (7.12) at the stage's state (:func:`.eom_kernel.mass_and_bias`: A from the body Jacobians, D by
one inverse dynamics at qdd = 0 with the loads; the assembly :func:`.direct.simulate` runs too), the
actuators' drive (:func:`drive`, on the drive law of :mod:`.drive`), and the solve of (7.17)-(7.20) on the
free parameters (:func:`.eom_kernel.solve`); around them the limit-switch latches, stalls, parameters
pressed against their stops and the inelastic stops. The same step in Python, written independently, is
the tests' oracle (test/_plant_oracle.py).

A step the kernel cannot take (non-finite input or result, a loop that cannot close, A not symmetric or
not positive definite) returns a non-zero status and nothing else: the plant raises the error naming the
cause.
"""
from __future__ import annotations

import math
from collections.abc import Callable

from numba import njit

from . import drive as dl
from .eom_kernel import mass_and_bias, solve
from .fast import unpack
from .packed import FastModel
from .workspace import BOOL, C128, F64, I64, Workspace, for_fm, kernel_salt

# Rows of the per-actuator parameter block (Plant._par): stall effort and no-load speed at the bus
# voltage, the controllers' clip (servo range, rod stroke), loop gain, deadband, the admissible range
# (the stops), 1.0 for a linear actuator.
TS, W0, CLO, CHI, GAIN, DEADBAND, LO, HI, LINEAR = range(9)
N_PAR = 9
EFFORT = 2  # the command mode of plant.EFFORT (plant imports this module: the value is checked there)
METHOD_CODES = {"euler": 0, "rk2": 1, "rk4": 2}
# coupled_step's status besides 0, 1 (a loop cannot close) and 3 (A not positive definite): a non-finite
# state (given, or reached), non-finite efforts at the step's end
NOT_FINITE, NOT_FINITE_EFFORT = 2, 4
N = 13  # control parameters


@njit(cache=True)
def switch_latch(par: F64, q: F64, out: I64) -> None:
    """+1 for a rod on its outer limit switch, -1 on its inner one, 0 otherwise (Plant._switch_latch)."""
    for k in range(q.shape[0]):
        out[k] = 0
        if par[LINEAR, k] != 0.0:
            if q[k] >= par[CHI, k]:
                out[k] = 1
            elif q[k] <= par[CLO, k]:
                out[k] = -1


# The kernels below inline the mechanics of fast.py, eom_kernel.py and drive.py: each is a closure over
# workspace.kernel_salt() (part of numba's cache key), and they call each other as module globals.


def _make_drive(salt: str) -> Callable[..., None]:
    @njit(cache=True)
    def drive(par: F64, powered: bool, target: F64, mode: I64, effort_command: F64, latch: I64, q: F64, qd: F64,
              switches: bool, out: F64) -> None:
        """The 13 efforts into out (Plant._drive, its docstring): ServoModel.effort / LinearActuatorModel.effort
        at (q, qd) towards target, effort commands clipped to the envelope, the rods' limit switches (with
        ``switches``) cutting the power, for the latched rods (latch != 0) until the drive reverses: the drive
        law, envelope and switch rule of core.drive for the 13."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return
        n = q.shape[0]
        if not powered:
            for k in range(n):
                out[k] = dl.effort(par[TS, k], par[W0, k], 0.0, qd[k])  # the shorted motor, drive off
            return
        cut_any = False
        for k in range(n):
            ts, w0, clo, chi = par[TS, k], par[W0, k], par[CLO, k], par[CHI, k]
            tg = target[k]
            u = dl.duty(par[GAIN, k], w0, par[DEADBAND, k], clo, chi, tg, q[k])
            if par[LINEAR, k] != 0.0 and mode[k] != EFFORT and (tg >= chi or tg <= clo):
                u = 1.0 if tg >= chi else -1.0  # full polarity onto the limit switch
                cut_any = True
            tau = dl.effort(ts, w0, u, qd[k])
            if mode[k] == EFFORT:
                tau = dl.clip_to_envelope(ts, w0, qd[k], effort_command[k])
                cut_any = True
            if latch[k] != 0:
                cut_any = True
            out[k] = tau
        if switches and cut_any:
            for k in range(n):
                brake = dl.effort(par[TS, k], par[W0, k], 0.0, qd[k])
                chi, clo = par[CHI, k], par[CLO, k]
                cut = par[LINEAR, k] != 0.0 and ((q[k] >= chi and out[k] > brake) or (q[k] <= clo and out[k] < brake))
                if cut or latch[k] != 0:
                    out[k] = brake

    return drive


drive = _make_drive(kernel_salt())


def _make_acceleration(salt: str) -> Callable[..., int]:
    @njit(cache=True)
    def acceleration(fm: FastModel, ws: Workspace, q: F64, qd: F64, g: F64, tf: F64, tm: F64, par: F64, powered: bool,
                     target: F64, mode: I64, effort_command: F64, out: F64) -> int:
        """qdd of (7.17) at one RK stage (q, qd) into out: A and D there, the drives there (the actuators'
        efforts at that state, the latches ws.latch), the free parameters (ws.free) solved. Returns 0, 1 (a
        loop cannot close) or 3 (A not positive definite on the free parameters)."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        if mass_and_bias(fm, ws, q, qd, g, tf, tm):
            return 1
        drive(par, powered, target, mode, effort_command, ws.latch, q, qd, True, ws.Q)
        if solve(ws.A, ws.D, ws.Q, ws.free, ws.L, ws.rhs, out):
            return 3
        return 0

    return acceleration


acceleration = _make_acceleration(kernel_salt())


def _make_kernel(salt: str) -> Callable[..., int]:
    @njit(cache=True)
    def coupled_step(fb: F64, ib: I64, cb: C128, g: F64, tf: F64, tm: F64, par: F64, powered: bool, target: F64,
                     mode: I64, effort_command: F64, stalled: BOOL, latch0: I64, q0: F64, qd0: F64, h: float,
                     substeps: int, method: int, out: F64, latch_out: I64) -> int:
        """One step of Plant._coupled_step x substeps and the efforts at its end, into out (3, 13): q, qd,
        effort; latch_out (13,): the limit switches at the new state (Plant._switch_latch). Returns 0, or
        the status of a step refused (out is then undefined): NOT_FINITE, NOT_FINITE_EFFORT, 1, 3."""
        if len(salt) == 0:  # never true: it only makes the salt part of the compiled closure
            return -1
        n = q0.shape[0]
        for x in (q0, qd0):
            for k in range(n):
                if not math.isfinite(x[k]):
                    return NOT_FINITE
        fm = unpack(fb, ib, cb)
        ws = for_fm(fm)
        A, D, Q, L, rhs, latch, free = ws.A, ws.D, ws.Q, ws.L, ws.rhs, ws.latch, ws.free
        vec = ws.stage  # stage states and accelerations
        q, qd = vec[0], vec[1]
        a1, a2, a3, a4 = vec[2], vec[3], vec[4], vec[5]
        qs, qds = vec[6], vec[7]  # a stage's state
        q2, qd2, q3, qd3 = vec[8], vec[9], vec[10], vec[11]
        q1, qd1 = vec[12], vec[13]
        for k in range(n):
            q[k] = q0[k]
            qd[k] = qd0[k]
        for _sub in range(substeps):
            any_latch = False
            for k in range(n):
                latch[k] = latch0[k]
                any_latch = any_latch or latch0[k] != 0
            if any_latch:
                # a rod on its limit switch stays cut (and held by its lead screw) until its drive reverses
                for k in range(n):
                    qds[k] = 0.0 if latch[k] != 0 else qd[k]
                drive(par, powered, target, mode, effort_command, latch, q, qds, False, Q)
                for k in range(n):
                    if (latch[k] > 0 and Q[k] < 0) or (latch[k] < 0 and Q[k] > 0):
                        latch[k] = 0
            for k in range(n):
                free[k] = not stalled[k] and latch[k] == 0
                if not free[k]:
                    qd[k] = 0.0
            if mass_and_bias(fm, ws, q, qd, g, tf, tm):
                return 1
            drive(par, powered, target, mode, effort_command, latch, q, qd, True, Q)
            if solve(A, D, Q, free, L, rhs, a1):
                return 3
            pressing = False
            for k in range(n):
                # a parameter resting on its stop and pushed into it is locked for this step
                if free[k] and ((q[k] <= par[LO, k] and a1[k] < 0 and qd[k] <= 0)
                                or (q[k] >= par[HI, k] and a1[k] > 0 and qd[k] >= 0)):
                    pressing = True
                    free[k] = False
            if pressing:
                for k in range(n):
                    if not free[k]:
                        qd[k] = 0.0
                drive(par, powered, target, mode, effort_command, latch, q, qd, True, Q)
                if solve(A, D, Q, free, L, rhs, a1):
                    return 3
            if method == 0:  # semi-implicit (symplectic) Euler
                for k in range(n):
                    qd1[k] = qd[k] + h * a1[k]
                    q1[k] = q[k] + h * qd1[k]
            elif method == 1:  # explicit midpoint
                for k in range(n):
                    qs[k] = q[k] + 0.5 * h * qd[k]
                    qds[k] = qd[k] + 0.5 * h * a1[k]
                status = acceleration(fm, ws, qs, qds, g, tf, tm, par, powered, target, mode,
                                      effort_command, a2)
                if status:
                    return status
                for k in range(n):
                    q1[k] = q[k] + h * qds[k]
                    qd1[k] = qd[k] + h * a2[k]
            else:  # classical RK4
                for k in range(n):
                    q2[k] = q[k] + 0.5 * h * qd[k]
                    qd2[k] = qd[k] + 0.5 * h * a1[k]
                status = acceleration(fm, ws, q2, qd2, g, tf, tm, par, powered, target, mode,
                                      effort_command, a2)
                if status:
                    return status
                for k in range(n):
                    q3[k] = q[k] + 0.5 * h * qd2[k]
                    qd3[k] = qd[k] + 0.5 * h * a2[k]
                status = acceleration(fm, ws, q3, qd3, g, tf, tm, par, powered, target, mode,
                                      effort_command, a3)
                if status:
                    return status
                for k in range(n):
                    qs[k] = q[k] + h * qd3[k]
                    qds[k] = qd[k] + h * a3[k]
                status = acceleration(fm, ws, qs, qds, g, tf, tm, par, powered, target, mode,
                                      effort_command, a4)
                if status:
                    return status
                for k in range(n):
                    q1[k] = q[k] + (h / 6.0) * (qd[k] + 2.0 * qd2[k] + 2.0 * qd3[k] + qds[k])
                    qd1[k] = qd[k] + (h / 6.0) * (a1[k] + 2.0 * a2[k] + 2.0 * a3[k] + a4[k])
            for k in range(n):
                if not free[k]:
                    q1[k] = q[k]
                    qd1[k] = 0.0
                # inelastic stops at the admissible range
                if q1[k] < par[LO, k]:
                    q1[k] = par[LO, k]
                    qd1[k] = 0.0
                elif q1[k] > par[HI, k]:
                    q1[k] = par[HI, k]
                    qd1[k] = 0.0
                q[k] = q1[k]
                qd[k] = qd1[k]
        drive(par, powered, target, mode, effort_command, latch, q, qd, True, Q)
        for k in range(n):
            if not (math.isfinite(q[k]) and math.isfinite(qd[k])):
                return NOT_FINITE
        for k in range(n):
            if not math.isfinite(Q[k]):
                return NOT_FINITE_EFFORT
        for k in range(n):
            out[0, k] = q[k]
            out[1, k] = qd[k]
            out[2, k] = Q[k]
        switch_latch(par, q, latch_out)
        return 0

    return coupled_step


coupled_step = _make_kernel(kernel_salt())
