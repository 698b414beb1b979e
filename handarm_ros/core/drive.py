"""The actuators' drive law, DC-motor envelope and status rule, compiled (numba): their one
implementation, which the actuator models (:mod:`.actuators`), the direct dynamics' coupled mode
(:class:`.coupling.ActuatorBank`), the plant and its compiled step (:mod:`.plant`, :mod:`.plant_kernel`),
the node's load ratios (:class:`.stream.ActuatorLoad`) and sizing call.

Both actuators are DC motors behind a gearbox (docs/actuators.md). At stall effort T_s and no-load speed
w_0 (both ~ the supply voltage):

* drive law: the position loop applies the fraction u = clip(gain err / w_0, -1, 1) of the supply, 0
  within the deadband (err = clip(command, lo, hi) - position), and the motor gives
  T = T_s (u - w / w_0);
* envelope: what the motor can give at speed w, the drive law at u = -1 and u = +1,
  -T_s (1 + w / w_0) <= T <= T_s (1 - w / w_0);
* status rule: ok, speed-limited, torque-limited, at stroke end, stalled (:data:`STATUS_NAMES`, the
  values of :class:`.actuators.Status`), for a drive under position control (:func:`status`) and for an
  effort command clipped to the envelope (:func:`effort_status`).

The scalar kernels are for compiled callers; the ``*_v`` ufuncs (numba.vectorize of the same kernels)
broadcast over numpy arrays for Python callers, so both run the very same code.
"""
from __future__ import annotations

import math

from numba import njit, vectorize

# Status codes, indices into STATUS_NAMES (the values of actuators.Status)
OK, SPEED_LIMITED, TORQUE_LIMITED, AT_STROKE_END, STALLED = range(5)
STATUS_NAMES = ("ok", "speed-limited", "torque-limited", "at stroke end", "stalled")
SATURATED = 1.0 - 1e-9  # a speed or effort this close to its limit is at it


@njit(cache=True)
def duty(gain: float, w0: float, deadband: float, lo: float, hi: float, command: float, position: float) -> float:
    """u of the position loop towards ``command`` clipped to [lo, hi] (servo range, rod stroke): proportional,
    saturated at the supply, off within the deadband (and without a motor, w0 <= 0)."""
    c = lo if command < lo else (hi if command > hi else command)  # (a NaN stays NaN)
    err = c - position
    if w0 <= 0.0 or abs(err) <= deadband:
        return 0.0
    u = gain * err / w0
    return -1.0 if u < -1.0 else (1.0 if u > 1.0 else u)


@njit(cache=True)
def effort(ts: float, w0: float, u: float, speed: float) -> float:
    """T_s (u - w / w_0): the DC motor's effort at duty u and speed w (u = 0: the shorted motor brakes)."""
    if w0 <= 0.0:
        return 0.0
    return ts * (u - speed / w0)  # (w0 > 0 here)


@njit(cache=True)
def status(linear: bool, ts: float, w0: float, gain: float, deadband: float, lo: float, hi: float, command: float,
           position: float, speed: float) -> int:
    """The status code of the drive of :func:`duty` at this command and motion. A command beyond [lo, hi] that
    the drive has reached is "at stroke end"; a saturated loop is speed-limited at the no-load speed, stalled
    at rest (a servo: at its stall torque), torque-limited otherwise."""
    goal = lo if command < lo else (hi if command > hi else command)
    err = goal - position
    clipped = goal != command
    u = duty(gain, w0, deadband, lo, hi, command, position)
    if linear:
        if abs(u) < 1.0:
            return AT_STROKE_END if clipped and abs(err) <= deadband else OK
    else:
        if abs(err) <= deadband:
            return AT_STROKE_END if clipped else OK
        tau = effort(ts, w0, u, speed)
        if abs(gain * err / w0) < 1.0 and abs(tau) < ts:
            return AT_STROKE_END if clipped else OK
    sign = 1.0 if err > 0.0 else (-1.0 if err < 0.0 else 0.0)
    if speed * sign >= w0 * SATURATED:
        return SPEED_LIMITED
    if abs(speed) < 1e-9 * w0 and (linear or abs(effort(ts, w0, u, speed)) >= ts * SATURATED):
        return STALLED
    return TORQUE_LIMITED


@njit(cache=True)
def clip_to_envelope(ts: float, w0: float, speed: float, e: float) -> float:
    """An effort command e as the motor applies it: clipped to the envelope at this speed."""
    lo = effort(ts, w0, -1.0, speed)
    hi = effort(ts, w0, 1.0, speed)
    e = e if e >= lo else lo
    return e if e <= hi else hi


@njit(cache=True)
def effort_status(linear: bool, ts: float, w0: float, lo: float, hi: float, e: float, position: float,
                  speed: float) -> int:
    """Status of an effort command e: at stroke end for a rod pushed into its limit switch, limited where e is
    outside the envelope (speed-limited at the no-load speed), ok within it."""
    if linear and ((position >= hi and e > 0.0) or (position <= lo and e < 0.0)):
        return AT_STROKE_END
    if not (effort(ts, w0, -1.0, speed) <= e <= effort(ts, w0, 1.0, speed)):
        sign = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)
        return SPEED_LIMITED if speed * sign >= w0 * SATURATED else TORQUE_LIMITED
    return OK


@njit(cache=True)
def envelope_ratio(ts: float, w0: float, e: float, speed: float) -> float:
    """|e| over the effort the motor has left at |speed| on the envelope's upper line, T_s (1 - |w| / w_0):
    sizing's torque-speed ratio. At or beyond the no-load speed nothing is left (inf), except exactly at it
    with no load, the envelope's corner (1)."""
    left = effort(ts, w0, 1.0, abs(speed))
    need = abs(e)
    # never a zero divisor, not even in a division the compiler computes ahead of the branch (numpy would
    # warn of the floating-point flag it leaves)
    ratio = need / max(left, 1e-300)
    if left > 0.0:
        return ratio
    return math.inf if (need > 0.0 or abs(speed) > w0) else 1.0


@vectorize(["float64(float64, float64, float64, float64, float64, float64, float64)"], cache=True)
def duty_v(gain: float, w0: float, deadband: float, lo: float, hi: float, command: float, position: float) -> float:
    return duty(gain, w0, deadband, lo, hi, command, position)


@vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def effort_v(ts: float, w0: float, u: float, speed: float) -> float:
    return effort(ts, w0, u, speed)


@vectorize(["int64(boolean, float64, float64, float64, float64, float64, float64, float64, float64, float64)"],
           cache=True)
def status_v(linear: bool, ts: float, w0: float, gain: float, deadband: float, lo: float, hi: float, command: float,
             position: float, speed: float) -> int:
    return status(linear, ts, w0, gain, deadband, lo, hi, command, position, speed)


@vectorize(["int64(boolean, float64, float64, float64, float64, float64, float64, float64)"], cache=True)
def effort_status_v(linear: bool, ts: float, w0: float, lo: float, hi: float, e: float, position: float,
                    speed: float) -> int:
    return effort_status(linear, ts, w0, lo, hi, e, position, speed)


@vectorize(["float64(float64, float64, float64, float64)"], cache=True)
def envelope_ratio_v(ts: float, w0: float, e: float, speed: float) -> float:
    return envelope_ratio(ts, w0, e, speed)
