"""Compiled position commands of the plant (numba): what :meth:`.plant.Plant.command_position` runs for each
set-point, at 1 kHz in hardware_sim.

The rule (module docstring of :mod:`.plant`, "Commands"): the actuators of the mask take the position
command as given (for the status), a target clamped to their admissible range (the controller drives to
it, the clamp is reported), the command's acceleration (the kinematic mode's load) and the position mode;
a command with a non-finite value among the actuators it names changes nothing. One compiled pass over the
13, where the same in numpy took a dozen temporaries a command (its boolean indexing, a mask copy, the
reductions): a few microseconds each, next to a compiled step of about 40.
"""
from __future__ import annotations

import math

from numba import njit

from .workspace import BOOL, F64, I64

# The kernels take the admissible ranges (Plant.range, (13, 2): lower, upper) rather than rows of another
# module's parameter block: numba's cache key is this file alone, a constant imported from elsewhere would be
# compiled in stale after a change there.

# rows of Plant._cmd: the position command as given, the controller's (clamped) target, the command's
# acceleration
COMMAND, TARGET, QDD = range(3)
N_CMD = 3
POSITION, VELOCITY = 0, 1  # the command modes of plant.POSITION, plant.VELOCITY (checked there)


@njit(cache=True)
def out_of_range(ranges: F64, q: F64, mask: BOOL) -> tuple[int, int]:
    """(how many, the first) of the actuators of ``mask`` commanded beyond their admissible range; the
    first is -1 if none is."""
    n, first = 0, -1
    for k in range(q.shape[0]):
        if mask[k] and (q[k] < ranges[k, 0] or q[k] > ranges[k, 1]):
            if first < 0:
                first = k
            n += 1
    return n, first


@njit(cache=True)
def command_position(ranges: F64, cmd: F64, mode: I64, clamped: BOOL, q: F64, mask: BOOL, qdd: F64, has_qdd: bool,
                     out: BOOL) -> tuple[int, bool]:
    """The position commands ``q`` (and accelerations ``qdd`` if ``has_qdd``, else 0) of the actuators of
    ``mask`` into the plant's command rows ``cmd``, ``mode`` and ``clamped``; ``out``: the mask of those
    clamped. Returns (the first non-finite value among the masked: k for q[k], 13 + k for qdd[k], -1 if none:
    then nothing is changed; whether some actuator is left in velocity mode)."""
    n = q.shape[0]
    for k in range(n):
        if mask[k] and not math.isfinite(q[k]):
            return k, False
    if has_qdd:
        for k in range(n):
            if mask[k] and not math.isfinite(qdd[k]):
                return n + k, False
    any_velocity = False
    for k in range(n):
        if mask[k]:
            lo, hi = ranges[k, 0], ranges[k, 1]
            x = q[k]
            mode[k] = POSITION
            cmd[COMMAND, k] = x
            # numpy's clip (maximum, then minimum): a bound equal to x is taken, so a signed zero at a
            # range end of the other sign becomes the bound, bit for bit as in the numpy it replaced
            t = x if x > lo else lo
            cmd[TARGET, k] = t if t < hi else hi
            clamped[k] = out[k] = x < lo or x > hi
            cmd[QDD, k] = qdd[k] if has_qdd else 0.0
        else:
            out[k] = False
            any_velocity = any_velocity or mode[k] == VELOCITY
    return -1, any_velocity
