"""The pacing of the hardware loop against a wall clock, without rclpy: steps per tick, the burst limit
and slip, stamps through slip, one publication per period whatever the ticks."""
from __future__ import annotations

import pytest

from handarm_ros.core.pacing import BURST, CATCH_UP_STATES, CATCH_UP_TICKS, Pacer, missed_ticks

DT = 1e-3
MS = 1_000_000
EPOCH = 5_000 * MS


def _run(pacer: Pacer, ticks_ns: list[int]) -> tuple[float, list[int]]:
    """Step a plant of fixed step DT at the given wall times; returns its time and the stamps published."""
    t = 0.0
    steps = 0
    stamps = []
    for wall in ticks_ns:
        for _ in range(pacer.steps(wall, t)):
            steps += 1
            t = steps * DT
            if pacer.publish_due(t):
                stamps.append(pacer.stamp_ns(t))
    return t, stamps


def test_real_time_and_the_time_before_the_first_tick_passes_at_rest():
    p = Pacer(DT, EPOCH, start_wall_ns=0, rate=1000.0)
    assert p.steps(7 * MS, 0.0) == 0  # the first tick starts the plant
    assert p.skipped_ns == 7 * MS and p.stamp_ns(0.0) == EPOCH + 7 * MS
    t, stamps = _run(p, [7 * MS + k * MS for k in range(1, 101)])
    assert t == pytest.approx(0.1, abs=1e-12) and p.slip == 0.0
    assert stamps == [EPOCH + 7 * MS + k * MS for k in range(1, 101)]


def test_late_ticks_catch_up_by_steps_and_publish_every_state():
    """Ticks lost, late or bunched (1 kHz): every 1 ms state is published once, at its own stamp."""
    p = Pacer(DT, EPOCH, start_wall_ns=0, rate=1000.0)
    p.steps(0, 0.0)
    assert p.burst_limit() >= 4
    ticks = [1, 2, 3, 7, 8, 12, 12, 13, 17]  # ms: gaps of 4 ms, one repeated tick
    t, stamps = _run(p, [k * MS for k in ticks])
    assert t == pytest.approx(0.017, abs=1e-12) and p.slip == 0.0
    assert stamps == [EPOCH + k * MS for k in range(1, 18)]


def test_publication_period_at_lower_rates_and_rate_factors():
    p = Pacer(DT, EPOCH, start_wall_ns=0, rate=100.0)
    p.steps(0, 0.0)
    assert p.publish_due(0.0)  # the state at rest, published at the first tick
    t, stamps = _run(p, [k * 10 * MS for k in range(1, 11)] + [125 * MS])  # two ticks lost
    assert t == pytest.approx(0.125, abs=1e-12) and p.slip == 0.0
    assert stamps == [EPOCH + k * 10 * MS for k in range(1, 13)]
    # 10 x real time at 1 kHz: one state every 10 simulated ms, 10 steps a tick
    p = Pacer(DT, EPOCH, start_wall_ns=0, rate=1000.0, rate_factor=10.0)
    p.steps(0, 0.0)
    assert p.publish_due(0.0)
    t, stamps = _run(p, [k * MS for k in range(1, 6)])
    assert t == pytest.approx(0.05, abs=1e-12)
    assert stamps == [EPOCH + k * 10 * MS for k in range(1, 6)]
    # a tenth of real time: a step every 10 ticks, each state published once
    p = Pacer(DT, EPOCH, start_wall_ns=0, rate=1000.0, rate_factor=0.1)
    p.steps(0, 0.0)
    t, stamps = _run(p, [k * MS for k in range(1, 51)])
    assert t == pytest.approx(0.005, abs=1e-12)
    assert stamps == [EPOCH + k * MS for k in range(1, 6)]


def test_a_gap_beyond_the_burst_limit_is_slip_and_the_stamps_follow_the_wall_clock():
    p = Pacer(DT, EPOCH, start_wall_ns=0, rate=1000.0)
    limit = p.burst_limit()
    assert limit == CATCH_UP_STATES >= BURST  # at 1 kHz, a state a step
    p.steps(0, 0.0)
    t, _ = _run(p, [1 * MS])
    assert p.steps(101 * MS, t) == limit  # 100 ms behind: a burst taken, the rest lost
    assert p.slip == pytest.approx((100 - limit) * DT, abs=1e-12)
    t = (1 + limit) * DT
    assert p.stamp_ns(t) == EPOCH + 101 * MS  # the state after the gap is stamped at the wall time
    assert p.steps(102 * MS, t) == 1  # and the loop is back in real time


def test_skip_after_a_refused_step_keeps_the_stamps_on_the_wall_clock():
    p = Pacer(DT, EPOCH, start_wall_ns=0, rate=1000.0)
    p.steps(0, 0.0)
    assert p.steps(5 * MS, 0.0) == 5
    p.skip(5)  # none of them taken: the state is kept, the time goes on
    assert p.stamp_ns(0.0) == EPOCH + 5 * MS and p.slip == pytest.approx(0.005)
    assert p.steps(6 * MS, 0.0) == 1


def test_a_new_rate_factor_applies_without_a_jump():
    p = Pacer(DT, EPOCH, start_wall_ns=0, rate=1000.0)
    p.steps(0, 0.0)
    t, _ = _run(p, [k * MS for k in range(1, 11)])
    p.set_rate(1000.0, 2.0)
    assert p.steps(10 * MS, t) == 0  # re-based at this tick, not 10 ms x 2 behind
    assert p.steps(11 * MS, t) == 2
    with pytest.raises(ValueError, match="dt"):
        Pacer(0.0, EPOCH, 0, 1000.0)


def test_the_burst_limit_counts_publications():
    """A burst takes BURST ticks' worth of steps or CATCH_UP_STATES publications' worth, the more."""
    assert Pacer(DT, 0, 0, rate=1000.0).burst_limit() == max(BURST, CATCH_UP_STATES)
    assert Pacer(DT, 0, 0, rate=100.0).burst_limit() == max(BURST * 10, CATCH_UP_STATES * 10)
    assert Pacer(DT, 0, 0, rate=200.0, rate_factor=0.1).burst_limit() == CATCH_UP_STATES  # a state a step
    assert Pacer(DT, 0, 0, rate=1000.0, rate_factor=10.0).burst_limit() == max(BURST, CATCH_UP_STATES) * 10


def test_missed_ticks_are_the_periods_a_late_tick_skipped():
    P = MS
    assert missed_ticks(None, 10 * P, P) == ([], 0)  # the first tick
    assert missed_ticks(10 * P, 11 * P, P) == ([], 0)  # the next period: nothing skipped
    assert missed_ticks(10 * P, 12 * P, P) == ([11 * P], 0)  # one period skipped
    assert missed_ticks(10 * P, 13 * P, P) == ([11 * P, 12 * P], 0)
    assert missed_ticks(10 * P, 9 * P, P) == ([], 0)  # the clock went back: nothing to fill
    # due times, not callback times: a schedule of whole periods, to the ns of rounding
    assert missed_ticks(10 * P, 12 * P + 3, P) == ([11 * P], 0)
    # a stall of 100 periods: the latest CATCH_UP_TICKS skipped ticks, the rest skipped for good
    stamps, skipped = missed_ticks(0, 100 * P, P)
    assert stamps == [k * P for k in range(100 - CATCH_UP_TICKS, 100)]
    assert skipped == 99 - CATCH_UP_TICKS
    # every skipped tick is either published or counted
    for due in range(2, 40):
        stamps, skipped = missed_ticks(0, due * P, P, limit=7)
        assert len(stamps) + skipped == due - 1 and len(stamps) <= 7
        assert all(b - a == P for a, b in zip(stamps, stamps[1:], strict=False))


def test_missed_ticks_fill_nothing_at_or_before_the_last_command():
    P = MS
    # a command at 13.5 periods: of the skipped ticks 11 ... 19, only those after it are filled in
    assert missed_ticks(10 * P, 20 * P, P, limit=20, after_ns=13 * P + P // 2) == ([k * P for k in range(14, 20)], 3)
    assert missed_ticks(10 * P, 20 * P, P, limit=20, after_ns=14 * P) == ([k * P for k in range(15, 20)], 4)
    # the limit and the command together: the stricter wins; every skipped tick is published or counted
    assert missed_ticks(10 * P, 20 * P, P, limit=3, after_ns=13 * P) == ([17 * P, 18 * P, 19 * P], 6)
    assert missed_ticks(10 * P, 20 * P, P, after_ns=25 * P) == ([], 9)  # a command after them all
    assert missed_ticks(10 * P, 20 * P, P, limit=20, after_ns=2 * P) == ([k * P for k in range(11, 20)], 0)
