"""core.admission: the stamp rule of every stamped input, the range and wrench checks (no rclpy)."""
import numpy as np
import pytest

from handarm_ros.core.admission import StampGate, out_of_range, rates_too_large, wrench_too_large
from handarm_ros.core.playback import check_speed, goal_motion, no_load_speeds

S = 1_000_000_000


def feed(gate, stamps, now):
    """Check and, when admitted, accept each stamp; the list of reasons (None = taken)."""
    out = []
    for ns in stamps:
        why = gate.check(ns, now)
        if why is None:
            gate.accept(ns)
        out.append(why)
    return out


def test_one_future_stamp_is_refused_and_never_becomes_the_previous_one():
    # case 1: one set-point stamped now + 1e6 s, then normal ones: the normal ones are all taken
    g = StampGate("set-point", max_lead=1.0)
    now = 1000 * S
    why = feed(g, [now, now + 10**6 * S, now + S // 100, now + S // 50], now)
    assert why[0] is None and "ahead of this node's clock" in why[1] and "max_lead 1 s" in why[1]
    assert why[2] is None and why[3] is None and g.last_ns == now + S // 50


def test_a_clock_2_s_ahead_is_refused_within_max_lead_taken():
    g = StampGate("set-point", max_lead=1.0)
    now = 50 * S
    assert g.check(now + 2 * S, now) is not None
    assert g.check(now + S - 1, now) is None


def test_backward_jump_reanchors_after_three_in_order_stamps():
    g = StampGate("state", strict=True)
    now = 100 * S
    feed(g, [90 * S, 91 * S], now)
    why = feed(g, [10 * S, 11 * S], now)
    assert all(w and "earlier than the previous state's" in w for w in why)
    assert g.last_ns == 91 * S and g.reanchors == 0
    assert g.check(12 * S, now) is None  # the third in order: taken
    assert g.accept(12 * S) is True and g.reanchors == 1 and "re-anchored at 12" in g.last_reanchor
    assert feed(g, [13 * S], now) == [None]


def test_an_out_of_order_stray_restarts_the_count():
    g = StampGate("set-point")
    now = 100 * S
    feed(g, [50 * S], now)
    assert feed(g, [10 * S, 9 * S, 10 * S], now)[2] is not None  # 9 breaks the run; 9, 10 is 2 of 3
    assert feed(g, [11 * S], now) == [None]
    assert g.reanchors == 1


def test_a_refused_stamp_checked_but_not_accepted_leaves_the_previous_one():
    g = StampGate("set-point")
    feed(g, [5 * S], 10 * S)
    assert g.check(6 * S, 10 * S) is None  # the caller's computation then fails: no accept
    assert g.last_ns == 5 * S


def test_equal_stamps_strict_and_not_and_zero_as_now():
    assert feed(StampGate("set-point"), [S, S], 2 * S) == [None, None]
    why = feed(StampGate("state", strict=True), [S, S], 2 * S)
    assert why[0] is None and "does not follow" in why[1]
    g = StampGate("command", zero_is_now=True)
    assert feed(g, [5 * S, 0, 0, 6 * S], 10 * S) == [None] * 4 and g.last_ns == 6 * S


def test_no_clock_yet_skips_the_lead_check_and_reset_forgets_the_order():
    g = StampGate("set-point")
    assert feed(g, [10**9 * S], 0) == [None]  # use_sim_time before the first /clock
    g.reset()
    assert feed(g, [S], 0) == [None]
    with pytest.raises(ValueError):
        StampGate("x", max_lead=float("nan"))


def test_out_of_range_with_tolerance(model):
    r = model.admissible_ranges
    mid = r.mean(axis=1)
    assert out_of_range(mid, r) is None
    q = mid.copy()
    q[7] = 40.0  # case 4: the thumb at 40 rad, range [-0.785, 0.436]
    why = out_of_range(q, r)
    assert "thumb_rotation_joint at 40" in why and "[-0.785398, 0.436332]" in why
    q[2] = 1e308
    assert "arm_joint_3 at 1e+308" in out_of_range(q, r) and "1 more" in out_of_range(q, r)
    edge = mid.copy()
    edge[7] = r[7, 1] + 0.009 * (r[7, 1] - r[7, 0])  # inside the 1 % tolerance
    assert out_of_range(edge, r) is None
    edge[7] = r[7, 1] + 0.011 * (r[7, 1] - r[7, 0])
    assert out_of_range(edge, r) is not None
    nan = mid.copy()
    nan[0] = np.nan
    assert out_of_range(nan, r) is not None


@pytest.mark.parametrize("f, m, ok", [((0, 0, 999.0), (0, 0, 0), True), ((0, 0, 1e4), (0, 0, 0), False),
                                      ((1e200, 0, 0), (0, 0, 0), False), ((1e308, 1e308, 0), (0, 0, 0), False),
                                      ((0, 0, 0), (0, 600.0, 900.0), False)])
def test_wrench_limits(f, m, ok):
    why = wrench_too_large(f, m, 1000.0, 1000.0)
    assert (why is None) == ok, why


def test_goal_faster_than_no_load_speed_is_refused(model):
    # case 5: 0.71 rad in 1 ms on arm_joint_1, about 1400 rad/s by the smooth law
    speeds = no_load_speeds(model, 6.0, 12.0)
    q0 = model.admissible_ranges.mean(axis=1)
    fast = goal_motion(q0, [0], [0.001], [[q0[0] + 0.71]], "smooth")
    with pytest.raises(Exception, match="over its no-load speed 6.54 rad/s"):
        check_speed(fast, speeds)
    # closed form: the smooth law peaks at 2 dq / T; at exactly the no-load speed it is taken
    T = 2 * 0.71 / speeds[0]
    check_speed(goal_motion(q0, [0], [T], [[q0[0] + 0.71]], "smooth"), speeds)
    with pytest.raises(Exception, match="no-load speed"):
        check_speed(goal_motion(q0, [0], [T * 0.99], [[q0[0] + 0.71]], "smooth"), speeds)
    # a rod by the linear law at its 15 mm/s no-load speed (as the thesis drives them)
    check_speed(goal_motion(q0, [8], [0.002 / 0.015], [[q0[8] + 0.002]], "linear"), speeds)
    # the speed is ~ the bus voltage
    assert no_load_speeds(model, 4.8, 6.0)[0] == pytest.approx(speeds[0] * 4.8 / 6.0, rel=1e-12)


def test_rates_against_the_no_load_speeds(model):
    v0 = no_load_speeds(model)
    assert rates_too_large(9.99 * v0, np.full(13, 9999.0), v0) is None
    over = 9.99 * v0
    over[12] = -10.01 * v0[12]
    assert rates_too_large(over, np.zeros(13), v0).startswith("finger_5_actuator velocity -")
    assert "over max_acceleration 10000" in rates_too_large(np.zeros(13), np.full(13, 1e4 + 1), v0)
    nan = np.zeros(13)
    nan[0] = np.nan
    assert rates_too_large(nan, np.zeros(13), v0).startswith("arm_joint_1 velocity nan")
    assert rates_too_large(np.zeros(13), nan, v0).startswith("arm_joint_1 acceleration nan")


def test_sample_limits_refuse_exactly_what_the_array_checks_refuse():
    """SampleLimits (float comparisons on bounds worked out once) against out_of_range and
    rates_too_large (array expressions): the same verdict and reason over random samples, samples
    on and next to each bound, NaN and infinities."""
    from handarm_ros.core.admission import SampleLimits, out_of_range, rates_too_large

    rng = np.random.default_rng(7)
    ranges = np.sort(rng.uniform(-3.0, 3.0, (13, 2)), axis=1)
    no_load = rng.uniform(0.5, 8.0, 13)
    for tol, factor, amax in ((0.01, 10.0, 1e4), (0.0, 1.0, 1.0), (0.3, 2.5, 50.0)):
        lim = SampleLimits(ranges, no_load, tol, factor, amax)
        pad = tol * (ranges[:, 1] - ranges[:, 0])
        edges = [ranges[:, 0] - pad, ranges[:, 1] + pad]
        samples = [rng.uniform(ranges[:, 0] - 2 * pad - 0.1, ranges[:, 1] + 2 * pad + 0.1) for _ in range(300)]
        for e in edges:
            samples += [e.copy(), np.nextafter(e, np.inf), np.nextafter(e, -np.inf)]
        for bad in (np.nan, np.inf, -np.inf):
            s = rng.uniform(ranges[:, 0], ranges[:, 1])
            s[rng.integers(13)] = bad
            samples.append(s)
        verdicts = set()
        for q in samples:
            expected = out_of_range(q, ranges, tol)
            assert lim.positions(q) == expected
            verdicts.add(expected is None)
        assert verdicts == {True, False}  # both verdicts were exercised
        speed = factor * no_load
        rates = []
        for _ in range(300):
            rates.append((rng.uniform(-1.5, 1.5, 13) * speed, rng.uniform(-1.5, 1.5, 13) * amax))
        for e in (speed, -speed):
            rates += [(e.copy(), np.zeros(13)), (np.nextafter(e, 2 * e), np.zeros(13))]
        rates += [(np.zeros(13), np.full(13, amax)), (np.zeros(13), np.nextafter(np.full(13, amax), np.inf))]
        for bad in (np.nan, np.inf):
            v = np.zeros(13)
            v[3] = bad
            rates += [(v, np.zeros(13)), (np.zeros(13), v)]
        verdicts = set()
        for qd, qdd in rates:
            expected = rates_too_large(qd, qdd, no_load, factor, amax)
            assert lim.rates(qd, qdd) == expected
            if lim.rates(qd, np.zeros(13)) is None:  # velocities that pass: accelerations() alone says the same
                assert lim.accelerations(qd, qdd) == expected
            verdicts.add(expected is None)
        assert verdicts == {True, False}


def test_sample_limits_gather_gives_the_verdict_of_the_checks_in_one_compiled_pass():
    """SampleLimits.gather (one compiled pass over a message's array.array fields, in any name order)
    against the reader's finiteness check and out_of_range / rates_too_large: the same sample admitted
    or refused, by the first check that refuses it, and the gathered arrays are the fields in order."""
    import array

    from handarm_ros.core.admission import ADMITTED, NOT_FINITE, POSITIONS, RATES, SampleLimits

    rng = np.random.default_rng(11)
    ranges = np.sort(rng.uniform(-3.0, 3.0, (13, 2)), axis=1)
    no_load = rng.uniform(0.5, 8.0, 13)
    lim = SampleLimits(ranges, no_load, 0.01, 10.0, 1e4)
    out = np.zeros((3, 13))
    codes = set()
    for k in range(600):
        order = rng.permutation(13) if k % 2 else np.arange(13)
        q = rng.uniform(ranges[:, 0] - 0.05, ranges[:, 1] + 0.05)
        qd = rng.uniform(-12.0, 12.0, 13) * no_load * (k % 3 == 0)
        qdd = rng.uniform(-2e4, 2e4, 13) * (k % 5 == 0)
        if k % 7 == 0:
            (q, qd, qdd)[k % 3][rng.integers(13)] = (np.nan, np.inf, -np.inf)[k % 3]
        if k % 4:  # most samples inside the ranges, so the rates are reached
            q = np.clip(q, ranges[:, 0], ranges[:, 1])
        fields = [np.empty(13) for _ in range(3)]
        for f, x in zip(fields, (q, qd, qdd), strict=True):
            f[order] = x  # message order: the field's order[i]-th value is the i-th control parameter's
        msg = [array.array("d", f.tobytes()) for f in fields]
        code = lim.gather(*msg, order, out)
        codes.add(code)
        if not np.isfinite([q, qd, qdd]).all():
            assert code == NOT_FINITE
            continue
        np.testing.assert_array_equal(out, [q, qd, qdd])
        if lim.positions(q) is not None:
            assert code == POSITIONS
        elif lim.rates(qd, qdd) is not None:
            assert code == RATES
        else:
            assert code == ADMITTED
    assert codes == {ADMITTED, NOT_FINITE, POSITIONS, RATES}  # every verdict was exercised
