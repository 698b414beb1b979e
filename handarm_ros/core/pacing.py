"""Real-time pacing of a fixed-step plant against a wall clock (no rclpy).

A hardware loop wakes up on a timer, asks :class:`Pacer` how many fixed steps of ``dt`` the plant must
take to catch up with the wall clock (x ``rate_factor``), takes them, and publishes a measurement at
every ``rate_factor / rate`` simulated seconds that those steps crossed (:meth:`Pacer.publish_due`),
each stamped at its own simulated time: a late or lost timer tick delays measurements, it does not
lose them.

A tick steps at most :data:`BURST` ticks' worth of simulated time, or the steps of
:data:`CATCH_UP_STATES` publications if that is more (a hiccup of the executor is caught up, a machine
too slow for the rate is not): the time beyond it passes unsimulated, as *slip*. The bound is short
because a burst publishes the state of each period it passes: a long burst floods the subscribers
(beyond the depth of their queues, ``STREAM``'s 10) and keeps the executor from the other callbacks,
which makes the next tick later and its burst longer; a loaded machine then spirals into far fewer
states and set-points than it sustains with short bursts (bench/bench_pipeline.py shows it in one
process). Stamps follow the wall clock through slip (the state is frozen
over it), so that with ``rate_factor`` 1 they follow the ROS clock:

    stamp(t) = epoch + skipped + t

with ``epoch`` the ROS time at configure, ``t`` the plant's time and ``skipped`` the time that passed
unsimulated (configure to the first tick, and every slip).
"""
from __future__ import annotations

import math

BURST = 3
CATCH_UP_STATES = 5
CATCH_UP_TICKS = 5  # the most missed ticks a periodic publisher fills in at its next tick (missed_ticks)


def missed_ticks(last_ns: int | None, due_ns: int, period_ns: int, limit: int = CATCH_UP_TICKS,
                 after_ns: int | None = None) -> tuple[list[int], int]:
    """The due times of the ticks a periodic timer skipped between its tick due at ``last_ns`` and the one
    due at ``due_ns``, the latest ``limit`` of them later than ``after_ns`` (the last set-point or command:
    nothing is filled in before it), and how many more it skipped.

    A timer called late skips the periods it missed (rcl's timers keep their phase: the next call is the
    first period after now), which leaves holes in a stream at a nominal rate; a busy executor at 1 kHz
    drops a few per cent. The due times are the timer's own schedule (the next call, less a period), not the
    times the callbacks ran: a callback merely late skipped nothing. A long stall is not replayed (a burst
    would flood the subscribers, as :class:`Pacer` explains). None if there is no last tick or the clock
    went back."""
    if last_ns is None or period_ns <= 0 or due_ns <= last_ns:
        return [], 0
    n = round((due_ns - last_ns) / period_ns) - 1  # whole periods between the two due times
    if n <= 0:
        return [], 0
    first = n + 1 - limit
    if after_ns is not None:
        first = max(first, (after_ns - last_ns) // period_ns + 1)
    first = max(1, min(first, n + 1))
    return [last_ns + k * period_ns for k in range(first, n + 1)], first - 1


class Pacer:
    """Wall clock (ns) to plant steps, the slip, the stamps and the publication schedule of one plant.

    ``epoch_ns``: the ROS time of plant time 0; ``start_wall_ns``: the wall time of the same instant
    (the plant starts stepping at the first :meth:`steps` call: the time until then passes at rest)."""

    def __init__(self, dt: float, epoch_ns: int, start_wall_ns: int, rate: float, rate_factor: float = 1.0):
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        self.dt = float(dt)
        self.epoch_ns = int(epoch_ns)
        self.rate = float(rate)
        self.rate_factor = float(rate_factor)
        self.skipped_ns = 0  # time passed unsimulated: before the first step, and every slip
        self.slip = 0.0  # simulated seconds dropped because the loop could not keep up (s)
        self._start_wall_ns: int | None = int(start_wall_ns)
        self._wall0: int | None = None
        self._sim0 = 0.0
        self._next_pub: float | None = None  # plant time of the next publication

    def set_rate(self, rate: float, rate_factor: float) -> None:
        """A new rate applies from the next publication; a new rate factor from the next tick, without a jump."""
        if float(rate_factor) != self.rate_factor:
            self._wall0 = None
        self.rate = float(rate)
        self.rate_factor = float(rate_factor)

    def burst_limit(self) -> int:
        """The most steps one tick may take."""
        per_state = max(1.0, self.rate_factor / self.rate / self.dt)  # steps between two publications
        return max(1, math.ceil(max(BURST * self.rate_factor / self.rate / self.dt, CATCH_UP_STATES * per_state)
                                - 1e-9))

    def steps(self, wall_ns: int, t: float) -> int:
        """How many steps a plant at time ``t`` (s) takes now, at wall time ``wall_ns``; the time beyond the
        burst limit is skipped (slip)."""
        factor = self.rate_factor
        if self._wall0 is None:
            if self._start_wall_ns is not None:  # the time from the start to here passes at rest
                self.skipped_ns += int((wall_ns - self._start_wall_ns) * factor)
                self._start_wall_ns = None
            self._wall0, self._sim0 = wall_ns, t
        goal = self._sim0 + (wall_ns - self._wall0) * 1e-9 * factor
        n = math.floor((goal - t) / self.dt + 1e-9)
        limit = self.burst_limit()
        if n > limit:
            self.skip(n - limit)
            n = limit
        return max(n, 0)

    def skip(self, steps: int) -> None:
        """Let ``steps`` steps of time pass without simulating them: the stamps keep following the wall
        clock, the plant's state is that of before the gap."""
        self.slip += steps * self.dt
        self._sim0 -= steps * self.dt
        self.skipped_ns += round(steps * self.dt * 1e9)

    def stamp_ns(self, t: float) -> int:
        """The stamp (ns) of plant time ``t`` (s)."""
        return self.epoch_ns + self.skipped_ns + round(t * 1e9)

    def since_epoch(self, t: float) -> float:
        """The stamp of plant time ``t``, in seconds after the epoch."""
        return (self.skipped_ns + round(t * 1e9)) * 1e-9

    def publish_due(self, t: float) -> bool:
        """Whether the state at plant time ``t`` is to be published: the first state asked about, then one
        every ``rate_factor / rate`` simulated seconds (at most one a step)."""
        half = 0.5 * self.dt
        nxt = self._next_pub
        if nxt is not None and t < nxt - half:
            return False
        period = self.rate_factor / self.rate
        nxt = t + period if nxt is None else nxt + period
        if nxt < t + half:  # a period under a step: the next step publishes
            nxt = t + period
        self._next_pub = nxt
        return True
