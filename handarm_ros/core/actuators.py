"""Actuator models: the LFD-06 position servo and the 12 V linear actuator.

Shared by the simulator (coupled direct dynamics) and the simulated hardware
node. Both motors are DC motors behind a gearbox, so at supply voltage V the
effort they can deliver at speed w lies in the envelope of a DC motor,

    -T_s(V) (1 + w / w_0(V))  <=  T  <=  T_s(V) (1 - w / w_0(V)),

with the stall effort T_s and the no-load speed w_0 both proportional to V
(armature current ~ V / R, back-emf ~ w). Friction and electrical time
constants are neglected (milliseconds against the 0.8 s moves here).

Two ways to use a model:

* ``effort(...)``: the effort the actuator delivers given its command and
  its motion (for the coupled direct dynamics: a too-weak servo lags);
* ``step(...)``: the motion it can deliver over one time step given its
  command and the load it must carry (for the hardware emulation), with a
  status: ok, speed-limited, torque-limited, at stroke end, stalled.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np
import numpy.typing as npt

from . import drive
from .model import ActuatorSpec, Model


class Status(str, Enum):
    OK = "ok"
    SPEED_LIMITED = "speed-limited"
    TORQUE_LIMITED = "torque-limited"  # force-limited, for the linear actuator
    AT_STROKE_END = "at stroke end"  # range limit, for the servo
    STALLED = "stalled"


# by the status codes of core.drive (the one status rule)
STATUSES = tuple(Status(v) for v in drive.STATUS_NAMES)


@dataclass(frozen=True)
class Step:
    """What an actuator delivered over one step."""

    position: float  # rad or m
    velocity: float  # rad/s or m/s, mean over the step
    effort: float  # N m or N it exerts on the load
    status: Status


def _voltage(v: float, lo: float, hi: float, name: str) -> float:
    v = float(v)
    if not np.isfinite(v):
        raise ValueError(f"{name}: supply voltage must be a number, got {v!r}")
    if not lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9):
        raise ValueError(f"{name}: supply voltage {v} V is outside its rated range {lo}...{hi} V")
    return v


@dataclass(frozen=True)
class ServoModel:
    """LFD-06-type position servo: a DC motor with an internal proportional
    position loop, a deadband, an angle range and the DC-motor envelope."""

    name: str
    lower: float
    upper: float
    stall_torque: float  # N m at nominal voltage
    no_load_speed: float  # rad/s at nominal voltage
    nominal_voltage: float
    voltage_range: tuple[float, float]
    deadband: float  # rad
    gain: float = 30.0  # 1/s: speed asked per rad of error (loop_gain in the model file)

    @classmethod
    def from_spec(cls, spec: ActuatorSpec, **kw: Any) -> ServoModel:
        if spec.kind != "servo":
            raise ValueError(f"{spec.name} is a {spec.kind} actuator, not a servo")
        p = spec.params
        kw.setdefault("gain", p["loop_gain"])
        return cls(spec.name, float(spec.range[0]), float(spec.range[1]), p["stall_torque"], p["no_load_speed"],
                   p["nominal_voltage"], tuple(p["voltage_range"]), p["deadband"], **kw)

    def limits(self, voltage: float | None = None) -> tuple[float, float]:
        """Stall torque and no-load speed at the supply voltage (both ~ V)."""
        v = self.nominal_voltage if voltage is None else _voltage(voltage, *self.voltage_range, self.name)
        r = v / self.nominal_voltage
        return self.stall_torque * r, self.no_load_speed * r

    def envelope(self, speed: npt.ArrayLike,
                 voltage: float | None = None) -> tuple[np.ndarray | float, np.ndarray | float]:
        """Lowest and highest torque the motor can exert at ``speed``: the drive law at u = -1 and +1
        (core.drive)."""
        ts, w0 = self.limits(voltage)
        return drive.effort_v(ts, w0, -1.0, speed), drive.effort_v(ts, w0, 1.0, speed)

    def target(self, command: float) -> float:
        if not np.isfinite(command):
            raise ValueError(f"{self.name}: command must be finite, got {command!r}")
        return float(np.clip(command, self.lower, self.upper))

    def effort(self, command: npt.ArrayLike, position: npt.ArrayLike, speed: npt.ArrayLike,
               voltage: float | None = None) -> np.ndarray | float:
        """Torque delivered when driven towards ``command``: the position loop
        asks for a voltage in proportion to the error (saturating at the
        supply), and the motor gives the DC-motor torque at that voltage and
        speed. Inside the deadband the drive is off and the shorted motor only
        brakes (-T_s w / w_0); a spur gear train does not hold a load, so
        gravity can back-drive the servo until its loop pushes back."""
        ts, w0 = self.limits(voltage)
        u = drive.duty_v(self.gain, w0, self.deadband, self.lower, self.upper, command, position)
        return drive.effort_v(ts, w0, u, speed)

    def status_at(self, command: float, position: float, speed: float, voltage: float | None = None) -> Status:
        """Status of the drive of ``effort`` at this command and motion (core.drive.status): saturated, or
        braking harder than stall while the load back-drives it, is limited."""
        ts, w0 = self.limits(voltage)
        return STATUSES[drive.status(False, ts, w0, self.gain, self.deadband, self.lower, self.upper,
                                     float(command), float(position), float(speed))]

    def step(self, position: float, command: float, load: float, dt: float,
             voltage: float | None = None) -> Step:
        """Move over dt towards ``command`` while exerting ``load`` (the torque
        the joint needs, e.g. from inverse dynamics: positive when it must push
        in the positive direction). The speed is the loop's request, limited by
        the no-load speed and by the envelope at that load."""
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"{self.name}: dt must be positive, got {dt!r}")
        if not (np.isfinite(position) and np.isfinite(load)):
            raise ValueError(f"{self.name}: position and load must be finite")
        ts, w0 = self.limits(voltage)
        goal = self.target(command)
        status = Status.AT_STROKE_END if goal != command else Status.OK
        err = goal - position
        if abs(err) <= self.deadband:
            return Step(position, 0.0, load, status)
        direction = 1.0 if err > 0 else -1.0
        # the torque it must produce in the direction of motion
        needed = load * direction
        if needed >= ts:
            return Step(position, 0.0, direction * ts, Status.STALLED)
        w_env = w0 * (1.0 - needed / ts) if needed > 0 else w0
        w_req = min(self.gain * abs(err), abs(err) / dt)
        w = min(w_req, w_env)
        if w < w_req and status is Status.OK:
            status = Status.TORQUE_LIMITED if needed > 0 and w_env < w0 * (1 - 1e-12) else Status.SPEED_LIMITED
        new = position + direction * w * dt
        return Step(new, direction * w, load, status)


@dataclass(frozen=True)
class LinearActuatorModel:
    """12 V linear actuator: DC motor and lead screw, direction by polarity,
    power cut at either end of the stroke; self-locking when unpowered."""

    name: str
    stroke: float  # m
    nominal_speed: float  # m/s, no load, at nominal voltage
    nominal_force: float  # N, rating
    stall_force: float  # N at nominal voltage
    nominal_voltage: float
    voltage_range: tuple[float, float]
    deadband: float = 1e-4  # m: position hold band of the position controller (deadband in the model file)
    gain: float = 50.0  # 1/s: speed asked per m of error (loop_gain in the model file)

    @classmethod
    def from_spec(cls, spec: ActuatorSpec, **kw: Any) -> LinearActuatorModel:
        if spec.kind != "linear":
            raise ValueError(f"{spec.name} is a {spec.kind} actuator, not a linear actuator")
        p = spec.params
        kw.setdefault("gain", p["loop_gain"])
        kw.setdefault("deadband", p["deadband"])
        return cls(spec.name, p["stroke"], p["nominal_speed"], p["nominal_force"], p["stall_force"],
                   p["nominal_voltage"], tuple(p["voltage_range"]), **kw)

    def limits(self, voltage: float | None = None) -> tuple[float, float]:
        """Stall force and no-load speed at the supply voltage (both ~ V)."""
        v = self.nominal_voltage if voltage is None else _voltage(voltage, *self.voltage_range, self.name)
        r = v / self.nominal_voltage
        return self.stall_force * r, self.nominal_speed * r

    def effort(self, command: npt.ArrayLike, position: npt.ArrayLike, speed: npt.ArrayLike,
               voltage: float | None = None) -> np.ndarray | float:
        """Force delivered when driven towards ``command`` (clipped to the
        stroke): the controller sets the polarity and duty in proportion to the
        error (saturating), and the motor gives the DC-motor force at that
        voltage and speed. Unpowered, the shorted
        motor brakes (force -F_s v / v_0): with the armature, that is the
        lead screw's resistance to back-driving."""
        fs, v0 = self.limits(voltage)
        # The command is clipped to the stroke, so the controller never drives
        # into an end; the limit switches act in ``drive`` (polarity control).
        u = drive.duty_v(self.gain, v0, self.deadband, 0.0, self.stroke, command, position)
        return drive.effort_v(fs, v0, u, speed)

    def status_at(self, command: float, position: float, speed: float, voltage: float | None = None) -> Status:
        """Status of the drive of ``effort`` at this command and motion (core.drive.status)."""
        fs, v0 = self.limits(voltage)
        return STATUSES[drive.status(True, fs, v0, self.gain, self.deadband, 0.0, self.stroke, float(command),
                                     float(position), float(speed))]

    def speed_at_load(self, load: float, polarity: int, voltage: float | None = None) -> float:
        """Rod speed with the motor powered in ``polarity`` (+1 extends, -1
        retracts) against ``load`` (the force the rod must exert, positive
        along +s): no-load speed falling linearly to zero at stall."""
        fs, v0 = self.limits(voltage)
        needed = load * polarity
        if needed >= fs:
            return 0.0
        if needed <= 0:
            return polarity * v0
        return polarity * v0 * (1.0 - needed / fs)

    def drive(self, position: float, polarity: int, load: float, dt: float,
              voltage: float | None = None) -> Step:
        """Power the motor with ``polarity`` for dt against ``load``. At a
        stroke end the power is cut (the rod stops and stays until the
        polarity reverses); unpowered, the lead screw holds."""
        if polarity not in (-1, 0, 1):
            raise ValueError(f"{self.name}: polarity must be -1, 0 or +1, got {polarity!r}")
        if not (np.isfinite(dt) and dt > 0.0):
            raise ValueError(f"{self.name}: dt must be positive, got {dt!r}")
        if not (np.isfinite(position) and np.isfinite(load)):
            raise ValueError(f"{self.name}: position and load must be finite")
        position = float(np.clip(position, 0.0, self.stroke))
        at_end = (polarity > 0 and position >= self.stroke) or (polarity < 0 and position <= 0.0)
        if polarity == 0 or at_end:
            return Step(position, 0.0, load, Status.AT_STROKE_END if at_end else Status.OK)
        fs, v0 = self.limits(voltage)
        v = self.speed_at_load(load, polarity, voltage)
        if v == 0.0:
            return Step(position, 0.0, polarity * fs, Status.STALLED)
        new = position + v * dt
        status = Status.TORQUE_LIMITED if abs(v) < v0 * (1 - 1e-12) else Status.OK
        if new >= self.stroke or new <= 0.0:
            new = float(np.clip(new, 0.0, self.stroke))
            status = Status.AT_STROKE_END
        return Step(new, (new - position) / dt, load, status)

    def step(self, position: float, command: float, load: float, dt: float,
             voltage: float | None = None) -> Step:
        """Position control by polarity: extend below the command, retract
        above it, off within the deadband; never beyond the commanded point."""
        if not np.isfinite(command):
            raise ValueError(f"{self.name}: command must be finite, got {command!r}")
        goal = float(np.clip(command, 0.0, self.stroke))
        err = goal - position
        if abs(err) <= self.deadband:
            status = Status.AT_STROKE_END if goal != command else Status.OK
            return Step(float(np.clip(position, 0.0, self.stroke)), 0.0, load, status)
        polarity = 1 if err > 0 else -1
        s = self.drive(position, polarity, load, dt, voltage)
        # do not overshoot the commanded point within one step
        if (s.position - goal) * polarity > 0:
            status = Status.AT_STROKE_END if goal in (0.0, self.stroke) else s.status
            return Step(goal, (goal - position) / dt, load, status)
        return s


def actuator_models(model: Model) -> tuple[ServoModel | LinearActuatorModel, ...]:
    """One model per control parameter, in CONTROL_NAMES order."""
    return tuple(ServoModel.from_spec(a) if a.kind == "servo" else LinearActuatorModel.from_spec(a)
                 for a in model.actuators)
