"""The coupled mode of the direct dynamics: the 13 actuator models' drive as the efforts of a run.

Each actuator is a DC motor whose position loop sets the fraction u of its supply (core.drive, the one
drive law): the effort it delivers depends on the command and on its own position and speed, within its
envelope, so a servo too weak for the motion visibly lags. :func:`coupled_efforts` makes that an
:class:`.effort_inputs.EffortInput`; with sampled controllers it also carries a :class:`CoupledDrive`, from
which :class:`.direct_run.DirectRun` steps RK4 in compiled chunks (:mod:`.direct_kernel`).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from . import drive
from .effort_inputs import EffortInput, motion_at
from .model import N_CONTROL, Model

if TYPE_CHECKING:
    from .direct_run import Simulation

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ActuatorBank:
    """The 13 actuator models' drive, vectorised: each is a DC motor whose
    position loop sets the fraction u of the supply (proportional to the
    error, saturating at +-1, off within the deadband), delivering the
    effort E_s (u - w / w_0) of its envelope (actuators.ServoModel.effort and
    LinearActuatorModel.effort, written once for all 13: the same formula,
    with the command clipped to the servo's range or to the rod's stroke)."""

    stall: Array  # (13,) stall torque (N m) or force (N) at the supply voltage
    w0: Array  # (13,) no-load speed (rad/s, m/s) at the supply voltage
    gain: Array
    deadband: Array
    lower: Array  # where the command is clipped
    upper: Array
    linear: npt.NDArray[np.bool_]  # (13,)

    @classmethod
    def of(cls, model: Model, voltages: npt.ArrayLike | None = None) -> ActuatorBank:
        from .actuators import ServoModel, actuator_models

        acts = actuator_models(model)
        volts: list[float | None] = [None] * N_CONTROL if voltages is None else [
            float(v) for v in np.broadcast_to(np.asarray(voltages, float), (N_CONTROL,))]
        lim = np.array([a.limits(v) for a, v in zip(acts, volts, strict=True)])
        linear = np.array([a.kind == "linear" for a in model.actuators])
        lower = np.array([a.lower if isinstance(a, ServoModel) else 0.0 for a in acts])
        upper = np.array([a.upper if isinstance(a, ServoModel) else a.stroke for a in acts])
        return cls(lim[:, 0], lim[:, 1], np.array([a.gain for a in acts]), np.array([a.deadband for a in acts]),
                   lower, upper, linear)

    def duty(self, command: npt.ArrayLike, position: npt.ArrayLike) -> Array:
        """u of each loop at (command, position), (..., 13): core.drive.duty."""
        out: Array = drive.duty_v(self.gain, self.w0, self.deadband, self.lower, self.upper, command, position)
        return out

    def effort(self, duty: npt.ArrayLike, speed: npt.ArrayLike) -> Array:
        out: Array = drive.effort_v(self.stall, self.w0, duty, speed)
        return out

    def status(self, command: npt.ArrayLike, position: npt.ArrayLike, speed: npt.ArrayLike) -> npt.NDArray[Any]:
        """actuators.Status values (..., 13) by core.drive.status, the rule of ServoModel.status_at and
        LinearActuatorModel.status_at."""
        code = drive.status_v(self.linear, self.stall, self.w0, self.gain, self.deadband, self.lower, self.upper,
                              command, position, speed)
        out: npt.NDArray[Any] = _STATUS_NAMES[code]
        return out


_STATUS_NAMES = np.array(drive.STATUS_NAMES, dtype=object)


class CoupledDrive:
    """The sampled controllers of the coupled mode, as a compiled run steps them: the bank, the commands
    at the ticks, and the drive fraction u latched at the last tick (shared with the EffortInput's
    ``fn`` and ``batch``, which read it)."""

    def __init__(self, bank: ActuatorBank, commands: Any, period: float):
        self.bank, self.commands, self.period = bank, commands, period
        self.u = np.zeros(N_CONTROL)

    def command(self, t: npt.ArrayLike) -> Array:
        """The position commands (K, 13) at the times t (K,)."""
        q: Array = self.commands.evaluate(np.asarray(t, dtype=float))[0]
        return q


def coupled_efforts(model: Model, commands: Any, voltages: npt.ArrayLike | None = None,
                    control_rate: float | None = None) -> EffortInput:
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

    def command(t: npt.ArrayLike) -> Array:
        q: Array = commands.evaluate(np.asarray(t, dtype=float))[0]
        return q

    if control_rate is None:
        def fn(t: float, q: Array, qd: Array) -> Array:
            return bank.effort(bank.duty(at(t)[0], q), qd)

        def batch(t: Array, q: Array, qd: Array) -> Array:
            return bank.effort(bank.duty(command(t), q), qd)

        return EffortInput(fn, "actuator models driven by position commands", state_dependent=True,
                           batch=batch)
    if not (np.isfinite(control_rate) and control_rate > 0.0):
        raise ValueError(f"control_rate must be a positive number of Hz, got {control_rate!r}")
    held = CoupledDrive(bank, commands, 1.0 / control_rate)

    def latch(t: float, q: Array, qd: Array) -> None:
        held.u = bank.duty(at(t)[0], q)

    def fn_zoh(t: float, q: Array, qd: Array) -> Array:
        return bank.effort(held.u, qd)

    def batch_zoh(t: Array, q: Array, qd: Array) -> Array:
        return bank.effort(held.u[None, :], qd)

    return EffortInput(fn_zoh, f"actuator models driven by position commands, controllers at {control_rate:g} Hz",
                       state_dependent=True, batch=batch_zoh, period=held.period, latch=latch, coupled=held)


def actuator_status(model: Model, t: npt.ArrayLike, q: npt.ArrayLike, qd: npt.ArrayLike, commands: Any,
                    voltages: npt.ArrayLike | None = None, held: npt.ArrayLike | None = None) -> npt.NDArray[Any]:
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


def actuator_states(model: Model, sim: Simulation, commands: Any,
                    voltages: npt.ArrayLike | None = None) -> npt.NDArray[Any]:
    """Per sample and actuator, the status (actuators.Status values) of a
    coupled run: limited when its loop asks for more than full voltage."""
    return actuator_status(model, sim.t, sim.q, sim.qd, commands, voltages, held=sim.held)

