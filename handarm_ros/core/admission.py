"""Admission of a stream's header stamps, one rule for every node that takes stamped input (no rclpy).

:class:`StampGate` decides, per message, whether its stamp may be taken; the caller reports back with
:meth:`StampGate.accept` only when the message was really used, so that a message refused for any
reason (its stamp, its values, a computation that fails) never becomes the "previous stamp".

The rule:

1. **Too far ahead**: a stamp more than ``max_lead`` seconds ahead of the receiver's clock is refused
   (a publisher on another clock, a typo of 1e6 s). It does not count towards anything, so one such
   message cannot lock the stream out. A receiver whose clock reads 0 (``use_sim_time`` before the
   first /clock) has no time to compare with and skips this check.
2. **In order**: a stamp later than the previous accepted one is taken; an equal one is taken unless
   the stream is ``strict`` (measured states, whose stamps must advance for the velocities to be
   differenced); with ``zero_is_now`` a zero stamp means "now" and is outside the order altogether.
3. **Backward jump**: a stamp earlier than the previous accepted one is refused, unless it is the
   ``reanchor_after``-th of consecutive earlier stamps that are in order among themselves (each one
   later than, or for a non-strict stream equal to, the one before it, and none too far ahead). That
   message is taken and the stream re-anchors on it: the publisher restarted or its clock was reset
   and it is consistent again. :meth:`StampGate.accept` then returns True, for the caller's log line
   and diagnostics note.

Why this rule and not another: tf2's buffer refuses a transform older than its cache ("TF_OLD_DATA
ignoring data from the past") and clears itself only when the *receiver's* clock jumps back;
robot_state_publisher (ROS 1) likewise re-publishes only when the receiver's ``now()`` goes back. The
nodes keep that receiver-side reset (a backward jump of the ROS clock restarts their time line), but
a publisher that restarts while the receiver's clock runs on is invisible to it, and a receiver that
only ever compared with its last stamp was locked out for as long as the old stamps were ahead. So:
refuse the single stray stamp as tf2 does, and take up a stream that stays consistently behind
after a few messages (3 by default: two in order after the first show a stream, not a stray one).
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from .model import CONTROL_NAMES

REANCHOR_AFTER = 3


def _s(ns: int) -> str:
    return f"{ns * 1e-9:.9f} s"


@dataclass
class StampGate:
    """The stamp rule of one input stream (see the module docstring)."""

    what: str  # the name of one message in refusals: "set-point", "state", "command", "wrench"
    max_lead: float = 1.0  # s
    strict: bool = False
    zero_is_now: bool = False
    reanchor_after: int = REANCHOR_AFTER
    last_ns: int | None = None  # stamp of the last accepted message
    reanchors: int = 0  # times the stream was taken up again after a backward jump
    last_reanchor: str = ""  # what the last re-anchoring was, for diagnostics
    _run_last: int | None = field(default=None, repr=False)  # the current run of backward stamps
    _run_len: int = field(default=0, repr=False)
    _pending: bool = field(default=False, repr=False)

    def __post_init__(self) -> None:
        if not self.max_lead >= 0.0:
            raise ValueError(f"max_lead must be >= 0 s, got {self.max_lead}")
        if int(self.reanchor_after) < 1:
            raise ValueError(f"reanchor_after must be >= 1, got {self.reanchor_after}")

    def reset(self) -> None:
        """A new time line (a change of source, the receiver's clock jumped back): no order to keep."""
        self.last_ns = None
        self._run_last = None
        self._run_len = 0
        self._pending = False

    def _follows(self, ns: int, prev: int) -> bool:
        return ns > prev or (ns == prev and not self.strict)

    def check(self, ns: int, now_ns: int) -> str | None:
        """Why a message stamped ``ns`` (receiver's clock at ``now_ns``) cannot be taken, or None."""
        self._pending = False
        if ns == 0 and self.zero_is_now:
            return None
        lead = ns - now_ns
        if now_ns > 0 and lead > self.max_lead * 1e9:
            return (f"stamp {_s(ns)} is {lead * 1e-9:.3g} s ahead of this node's clock (max_lead "
                    f"{self.max_lead:g} s): is the publisher on another clock?")
        last = self.last_ns
        if last is None or ns > last or (ns == last and not self.strict):  # _follows, inline: every message
            self._run_last, self._run_len = None, 0
            return None
        if self._run_last is not None and self._follows(ns, self._run_last):
            self._run_len += 1
        else:
            self._run_len = 1
        self._run_last = ns
        if self._run_len >= self.reanchor_after:
            self._pending = True
            return None
        order = "does not follow" if ns == last else "is earlier than"
        return (f"stamp {_s(ns)} {order} the previous {self.what}'s {_s(last)} ({self._run_len} of "
                f"{self.reanchor_after} consecutive in-order stamps re-anchor the stream)")

    def accept(self, ns: int) -> bool:
        """The message last checked was taken; True if it re-anchored the stream."""
        if ns == 0 and self.zero_is_now:
            return False
        reanchored = self._pending
        if reanchored:
            self.reanchors += 1
            self.last_reanchor = (f"{self.what} stream re-anchored at {_s(ns)} after "
                                  f"{self.reanchor_after} stamps behind {_s(self.last_ns or 0)}")
            self._pending = False
        self._run_last, self._run_len = None, 0
        self.last_ns = ns
        return reanchored


# --------------------------------------------------------------------------- values against the model

RANGE_TOLERANCE = 0.01  # of each range's span: the default of the nodes' parameter range_tolerance


def out_of_range(q: npt.ArrayLike, ranges: npt.ArrayLike, tolerance: float = RANGE_TOLERANCE,
                 names: Sequence[str] | None = None) -> str | None:
    """Why positions ``q`` (n,) are not admissible, or None: each must lie in its ``ranges`` row
    [lo, hi] widened by ``tolerance`` x (hi - lo) on both sides (a measurement's noise, a servo's
    overshoot at its end stop). The first offender is named, with how many more there are."""
    q = np.asarray(q, dtype=float)
    r = np.asarray(ranges, dtype=float)
    pad = tolerance * (r[:, 1] - r[:, 0])
    bad = ~((q >= r[:, 0] - pad) & (q <= r[:, 1] + pad))  # NaN is out of range too
    if not bad.any():
        return None
    k = int(np.flatnonzero(bad)[0])
    name = (names or CONTROL_NAMES)[k]
    more = int(bad.sum()) - 1
    return (f"{name} at {q[k]:.6g} is outside its admissible range [{r[k, 0]:.6g}, {r[k, 1]:.6g}] "
            f"(tolerance {tolerance:g} of the span)" + (f"; and {more} more" if more else ""))


SPEED_FACTOR = 10.0  # x each actuator's no-load speed: the default of the nodes' parameter max_speed_factor
MAX_ACCELERATION = 1.0e4  # rad/s^2 or m/s^2: the default of the nodes' parameter max_acceleration


def rates_too_large(qd: npt.ArrayLike, qdd: npt.ArrayLike, no_load: npt.ArrayLike, speed_factor: float = SPEED_FACTOR,
                    max_acceleration: float = MAX_ACCELERATION, names: Sequence[str] | None = None) -> str | None:
    """Why velocities ``qd`` (n,) or accelerations ``qdd`` (n,) are not plausible, or None. No
    actuator of the model moves faster than its no-load speed ``no_load`` (n,) (actuators.py), so a
    velocity over ``speed_factor`` times it is a broken peer's, not a motion; likewise an acceleration
    over ``max_acceleration`` (the thesis scenario's peak is under 100). Finite but absurd rates
    would otherwise give efforts of 1e300 that pass every finiteness check."""
    qd = np.asarray(qd, dtype=float)
    qdd = np.asarray(qdd, dtype=float)
    names = names or CONTROL_NAMES
    no_load = np.asarray(no_load, dtype=float)
    limit = speed_factor * no_load
    bad = ~(np.abs(qd) <= limit)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        return (f"{names[k]} velocity {qd[k]:.6g} is over max_speed_factor {speed_factor:g} x its no-load "
                f"speed {no_load[k]:.6g}")
    bad = ~(np.abs(qdd) <= max_acceleration)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        return f"{names[k]} acceleration {qdd[k]:.6g} is over max_acceleration {max_acceleration:g}"
    return None


def wrench_too_large(force: npt.ArrayLike, moment: npt.ArrayLike, max_force: float,
                     max_moment: float) -> str | None:
    """Why a tip wrench is not plausible, or None: |force| over ``max_force`` N or |moment| over
    ``max_moment`` N m (the nodes' parameters max_tip_force, max_tip_moment)."""
    f = math.hypot(*(float(x) for x in np.ravel(force)))  # hypot: no overflow for 1e200
    m = math.hypot(*(float(x) for x in np.ravel(moment)))
    if not f <= max_force:
        return f"|force| {f:.6g} N is over max_tip_force {max_force:g} N"
    if not m <= max_moment:
        return f"|moment| {m:.6g} N m is over max_tip_moment {max_moment:g} N m"
    return None


class SampleLimits:
    """The checks of :func:`out_of_range` and :func:`rates_too_large` for one stream of samples, their
    bounds worked out once: a sample within them costs a few float comparisons (no array temporaries),
    and one outside is given the same reason as those functions give.

    The bounds are the same float64 values those functions compute (lo - pad, hi + pad, speed_factor x
    no_load), compared the same way, so the two refuse exactly the same samples, NaN included."""

    def __init__(self, ranges: npt.ArrayLike, no_load: npt.ArrayLike, tolerance: float = RANGE_TOLERANCE,
                 speed_factor: float = SPEED_FACTOR, max_acceleration: float = MAX_ACCELERATION,
                 names: Sequence[str] | None = None):
        self.ranges = np.asarray(ranges, dtype=float)
        self.no_load = np.asarray(no_load, dtype=float)
        self.names = names
        self.tolerance = float(tolerance)
        self.speed_factor = float(speed_factor)
        self.max_acceleration = float(max_acceleration)
        r = self.ranges
        pad = self.tolerance * (r[:, 1] - r[:, 0])
        self._lo_a = r[:, 0] - pad
        self._hi_a = r[:, 1] + pad
        self._speed_a = self.speed_factor * self.no_load
        self._bounds = np.stack([self._lo_a, self._hi_a, self._speed_a])  # gather's: lo, hi, speed (3, n)
        self._lo: list[float] = self._lo_a.tolist()
        self._hi: list[float] = self._hi_a.tolist()
        self._speed: list[float] = self._speed_a.tolist()

    def positions(self, q: npt.NDArray[np.float64]) -> str | None:
        """:func:`out_of_range` of ``q`` against these ranges and tolerance."""
        for x, lo, hi in zip(q.tolist(), self._lo, self._hi, strict=True):
            if not lo <= x <= hi:
                return out_of_range(q, self.ranges, self.tolerance, self.names)
        return None

    def rates(self, qd: npt.NDArray[np.float64], qdd: npt.NDArray[np.float64]) -> str | None:
        """:func:`rates_too_large` of ``qd``, ``qdd`` against these speeds and the acceleration limit."""
        amax = self.max_acceleration
        for v, a, lim in zip(qd.tolist(), qdd.tolist(), self._speed, strict=True):
            if not (abs(v) <= lim and abs(a) <= amax):
                return rates_too_large(qd, qdd, self.no_load, self.speed_factor, amax, self.names)
        return None

    def accelerations(self, qd: npt.NDArray[np.float64], qdd: npt.NDArray[np.float64]) -> str | None:
        """:meth:`rates` of a sample whose velocities ``qd`` have passed already (:meth:`gather`
        compared them): only the accelerations ``qdd`` are compared; a refusal has rates' reason."""
        amax = self.max_acceleration
        for a in qdd.tolist():
            if not abs(a) <= amax:
                return rates_too_large(qd, qdd, self.no_load, self.speed_factor, amax, self.names)
        return None

    def gather(self, p: object, v: object, a: object, order: npt.NDArray[np.intp],
               out: npt.NDArray[np.float64]) -> int:
        """One compiled pass over a sample's three float64 buffers ``p``, ``v``, ``a`` (each as long as
        ``order``; a message's array.array('d') fields, passed as they are) into the rows q, qd, qdd of
        ``out`` (3, len(order)): ``q[i] = p[order[i]]`` (and qd, qdd), then the checks of :meth:`positions`
        and :meth:`rates`, the same comparisons.
        Returns :data:`ADMITTED`, :data:`NOT_FINITE` (some value is not finite: q, qd, qdd unspecified),
        :data:`POSITIONS` or :data:`RATES` (the first check that fails; its reason from :meth:`positions`
        or :meth:`rates` of the gathered arrays)."""
        # Few arguments (the bounds as one array, the three outputs as one): numba's dispatcher types each
        # one on every call, about 0.1 us apiece.
        return int(_gather(p, v, a, order, self._bounds, self.max_acceleration, out))


ADMITTED, NOT_FINITE, POSITIONS, RATES = 0, 1, 2, 3  # the codes of SampleLimits.gather


@njit(cache=True)
def _gather(p: Any, v: Any, a: Any, order: Any, bounds: Any, amax: float, out: Any) -> int:
    n = order.shape[0]
    q, qd, qdd = out[0], out[1], out[2]
    lo, hi, speed = bounds[0], bounds[1], bounds[2]
    for i in range(n):
        k = order[i]
        q[i] = p[k]
        qd[i] = v[k]
        qdd[i] = a[k]
        if not (math.isfinite(q[i]) and math.isfinite(qd[i]) and math.isfinite(qdd[i])):
            return NOT_FINITE
    for i in range(n):
        if not lo[i] <= q[i] <= hi[i]:
            return POSITIONS
    for i in range(n):
        if not (abs(qd[i]) <= speed[i] and abs(qdd[i]) <= amax):
            return RATES
    return ADMITTED
