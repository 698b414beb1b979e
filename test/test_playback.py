"""core.playback: sampling, time reversal, goals and the playback clock.

Expected values come from Motion.evaluate (the proven laws of core.motion)
or from (4.1), (4.2) written out again here, never from the code under test.
"""
import math

import numpy as np
import pytest

from handarm_ros.core import CONTROL_NAMES, ConfigError, Motion, MotionError, ParameterLaw, load_motion
from handarm_ros.core.playback import (FORTH_BACK, GOAL, HOLDING, NONE, PLAYING, REPEAT, MotionSampler,
                                       Playback, check_in_range, goal_motion, reversed_motion)

PI = math.pi
N = len(CONTROL_NAMES)
IDX = {n: i for i, n in enumerate(CONTROL_NAMES)}
T0 = 1_000_000_000_000  # a clock origin (ns) far from 0, as a wall clock's


def law_4_1(t, t1, t2, f1, f2):
    """(4.1) written out again, with its derivatives."""
    x = (t - t1) / (t2 - t1)
    T = t2 - t1
    return (f1 + (f2 - f1) * (x - np.sin(2 * PI * x) / (2 * PI)),
            (f2 - f1) / T * (1 - np.cos(2 * PI * x)),
            (f2 - f1) / T ** 2 * 2 * PI * np.sin(2 * PI * x))


def mixed_motion() -> Motion:
    """Parameters with different waypoint sets: several segments, late starts,
    early ends, single waypoints, both laws (not the thesis scenario)."""
    spec = {
        "arm_joint_1": ("smooth", [0.1, 0.5, 0.9], [0.0, 0.7, -0.2]),
        "arm_joint_2": ("smooth", [0.0, 1.2], [PI / 2, 2.0]),
        "arm_joint_3": ("smooth", [0.3], [0.4]),
        "arm_joint_4": ("smooth", [0.25, 0.6], [0.0, -0.5]),
        "finger_1_actuator": ("linear", [0.0, 0.4, 1.0], [0.018, 0.010, 0.012]),
        "finger_2_actuator": ("linear", [0.2, 0.7], [0.002, 0.014]),
        "finger_3_actuator": ("linear", [0.5], [0.005]),
    }
    laws = []
    for n in CONTROL_NAMES:
        law, t, v = spec.get(n, ("smooth", [0.0, 1.2], [0.0, 0.1]))
        laws.append(ParameterLaw(n, law, np.array(t), np.array(v)))
    return Motion(tuple(laws), name="mixed")


def check_times(m: Motion) -> np.ndarray:
    b = np.unique(np.concatenate([law.times for law in m.laws]))
    return np.concatenate([np.linspace(m.t_start - 0.2, m.t_end + 0.2, 1501), b, b - 1e-9, b + 1e-9])


def close(a, b, tol=1e-12):
    """|a - b| <= tol (1 + |b|): 1e-12, far above rounding (~1e-15 measured), far below any law's change."""
    np.testing.assert_array_less(np.abs(np.asarray(a) - np.asarray(b)), tol * (1.0 + np.abs(b)) + 1e-300)


# --------------------------------------------------------------------------- sampler


@pytest.mark.parametrize("which", ["thesis", "mixed"])
def test_sampler_equals_motion_evaluate(which):
    m = load_motion() if which == "thesis" else mixed_motion()
    s = MotionSampler(m)
    worst = 0.0
    for t in check_times(m):
        got = s.sample(float(t))
        want = m.evaluate(t)
        for g, w in zip(got, want, strict=True):
            assert g.shape == (N,)
            worst = max(worst, float(np.max(np.abs(g - w))))
    # Same law functions on the same numbers: measured bitwise equal; 1e-12 allows ulp-level
    # differences between numpy's vector and scalar sin/cos.
    assert worst <= 1e-12
    assert (s.t_start, s.t_end) == (m.t_start, m.t_end)


def test_sampler_returns_fresh_arrays():
    s = MotionSampler(mixed_motion())
    for t in (-1.0, 0.5, 0.4, 5.0):
        a = s.sample(t)
        a[0][:] = 99.0
        assert not np.any(s.sample(t)[0] == 99.0)


def test_sampler_of_a_constant_motion():
    m = Motion(tuple(ParameterLaw(n, "linear", np.array([0.3]), np.array([0.01 * i]))
                     for i, n in enumerate(CONTROL_NAMES)))
    s = MotionSampler(m)
    for t in (0.0, 0.3, 1.0):
        q, qd, qdd = s.sample(t)
        np.testing.assert_array_equal(q, 0.01 * np.arange(N))
        assert not qd.any() and not qdd.any()


# --------------------------------------------------------------------------- reversal


@pytest.mark.parametrize("which", ["thesis", "mixed"])
def test_reversed_motion_is_the_motion_backwards(which):
    m = load_motion() if which == "thesis" else mixed_motion()
    r = reversed_motion(m)
    assert (r.t_start, r.t_end) == (m.t_start, m.t_end)
    t = check_times(m)
    q, qd, qdd = r.evaluate(t)
    Q, Qd, Qdd = m.evaluate(m.t_start + m.t_end - t)
    # (4.1) run backwards is (4.1) from f2 to f1, (4.2) is (4.2) at -v: equal up to rounding.
    # Away from the waypoints (where evaluate's closed ends differ in which side they take):
    b = np.unique(np.concatenate([law.times for law in m.laws]))
    away = np.min(np.abs(t[:, None] - b[None, :]), axis=1) > 1e-6
    close(q, Q)
    close(qd[away], -Qd[away])
    close(qdd[away], Qdd[away], 1e-11)  # qdd ~ df 2 pi / T^2: its rounding is larger
    twice = reversed_motion(r)
    for a, b_ in zip(twice.laws, m.laws, strict=True):
        close(a.times, b_.times)
        np.testing.assert_array_equal(a.values, b_.values)
        assert a.law == b_.law


# --------------------------------------------------------------------------- goals


def start_pose():
    return load_motion().evaluate(0.0)[0]


def test_goal_motion_smooth_through_its_waypoints():
    q0 = start_pose()
    j = [IDX["arm_joint_2"], IDX["finger_3_actuator"]]
    times = np.array([0.4, 1.0])
    values = np.array([[2.0, 0.010], [1.8, 0.004]])
    g = goal_motion(q0, j, times, values, "smooth")
    assert (g.t_start, g.t_end) == (0.0, 1.0)
    t = np.linspace(-0.5, 1.5, 801)
    q, qd, qdd = g.evaluate(t)
    held = [i for i in range(N) if i not in j]
    np.testing.assert_array_equal(q[:, held], np.broadcast_to(q0[held], (t.size, len(held))))
    assert not qd[:, held].any() and not qdd[:, held].any()
    for col, i in enumerate(j):
        wt = np.array([0.0, 0.4, 1.0])
        wv = np.array([q0[i], values[0, col], values[1, col]])
        seg = np.clip(np.searchsorted(wt, t, side="right") - 1, 0, 1)
        inside = (t >= 0.0) & (t <= 1.0)
        tc = np.clip(t, 0.0, 1.0)
        f, fd, fdd = law_4_1(tc, wt[seg], wt[seg + 1], wv[seg], wv[seg + 1])
        close(q[:, i], f)
        close(qd[:, i], np.where(inside, fd, 0.0), 1e-10)
        close(qdd[:, i], np.where(inside, fdd, 0.0), 1e-10)
    # It reaches each waypoint at its time, at rest.
    qw, qdw, _ = g.evaluate(np.array([0.0, 0.4, 1.0]))
    close(qw[:, j], np.vstack([q0[j], values]))
    np.testing.assert_allclose(qdw[:, j], 0.0, atol=1e-12)


def test_goal_motion_linear_is_constant_speed_between_waypoints():
    q0 = start_pose()
    i = IDX["finger_2_actuator"]
    g = goal_motion(q0, [i], [0.5, 0.8], [[0.012], [0.006]], "linear")
    q, qd, qdd = g.evaluate(np.array([0.1, 0.3, 0.5, 0.6, 0.79, 0.8, 0.9]))
    v1 = (0.012 - q0[i]) / 0.5
    v2 = (0.006 - 0.012) / 0.3
    close(qd[:, i], [v1, v1, v2, v2, v2, v2, 0.0])  # (4.2); evaluate takes the later segment at 0.5
    close(q[:, i], [q0[i] + v1 * 0.1, q0[i] + v1 * 0.3, 0.012, 0.012 + v2 * 0.1, 0.012 + v2 * 0.29, 0.006, 0.006])
    assert not qdd.any()


@pytest.mark.parametrize("args, reason", [
    (dict(joints=[]), "names no joint"),
    (dict(times=[], values=np.zeros((0, 1))), "no waypoint"),
    (dict(values=[[1.0, 2.0]]), "waypoint values"),
    (dict(joints=[0, 0], values=[[1.0, 1.0]]), "distinct"),
    (dict(joints=[13]), "distinct"),
    (dict(values=[[float("nan")]]), "not a finite number"),
    (dict(values=[[float("inf")]]), "not a finite number"),
    (dict(times=[0.0]), "> 0"),
    (dict(times=[-1.0]), "> 0"),
    (dict(times=[0.5, 0.5], values=[[0.1], [0.2]]), "increase strictly"),
    (dict(times=[0.5, 0.4], values=[[0.1], [0.2]]), "increase strictly"),
    (dict(law="cubic"), "law"),
    (dict(q0=np.zeros(12)), "start of a goal"),
])
def test_goal_motion_refusals(args, reason):
    kw = dict(q0=start_pose(), joints=[0], times=[0.5], values=[[0.1]], law="smooth")
    kw.update(args)
    with pytest.raises(MotionError, match=reason):
        goal_motion(kw["q0"], kw["joints"], kw["times"], kw["values"], kw["law"])


def test_check_in_range(model):
    q0 = start_pose()
    lo, hi = model.admissible_ranges[IDX["arm_joint_2"]]
    check_in_range(goal_motion(q0, [IDX["arm_joint_2"]], [1.0], [[hi]], "smooth"), model)  # the edge is in
    with pytest.raises(MotionError, match=r"arm_joint_2 would reach 3\.2 at t = 1 s, outside its range"):
        check_in_range(goal_motion(q0, [IDX["arm_joint_2"]], [0.5, 1.0], [[2.0], [3.2]], "smooth"), model)
    lo, hi = model.admissible_ranges[IDX["finger_1_actuator"]]  # its usable stroke, inside the rod's
    assert lo > 0.0
    with pytest.raises(MotionError, match="finger_1_actuator would reach 0.001"):
        check_in_range(goal_motion(q0, [IDX["finger_1_actuator"]], [1.0], [[0.001]], "linear"), model)
    check_in_range(load_motion(), model)
    # A long goal is checked too, in bounded memory.
    check_in_range(goal_motion(q0, [0], [3600.0], [[0.5]], "smooth"), model)


def test_check_in_range_of_a_long_goal_is_bounded(model, monkeypatch):
    """A goal of 11 days is checked exactly at its waypoints, not on 1e9 samples at 1 ms: no motion is
    sampled at all (bounded memory and time), and a goal beyond the range is still refused."""
    import handarm_ros.core.playback as pb
    from handarm_ros.core.motion import Motion

    sizes = []
    real = Motion.evaluate

    def counting(self, t):
        sizes.append(np.size(t))
        return real(self, t)

    monkeypatch.setattr(Motion, "evaluate", counting)
    pb.check_in_range(goal_motion(start_pose(), [0], [1e6], [[0.5]], "smooth"), model)
    assert sum(sizes) <= 2  # the start pose at most, never the span
    with pytest.raises(MotionError, match="arm_joint_1 would reach 10"):
        pb.check_in_range(goal_motion(start_pose(), [0], [1e6], [[10.0]], "smooth"), model)


# --------------------------------------------------------------------------- playback


def ns(s: float) -> int:
    return T0 + int(round(s * 1e9))


def test_loop_none_plays_once_then_holds_at_rest():
    m = load_motion()
    pb = Playback(m, NONE)
    assert pb.state(T0) == HOLDING and not pb.running
    ok, msg = pb.start(T0)
    assert ok and "playing" in msg and pb.origin_ns == T0
    rng = np.random.default_rng(1)
    for e in np.sort(rng.uniform(0.0, 0.8, 200)):  # irregular, as late ticks are
        now = ns(e)
        got = pb.sample(now)
        want = m.evaluate(m.t_start + (now - T0) * 1e-9)
        for g, w in zip(got, want, strict=True):
            close(g, w)
        assert pb.state(now) == PLAYING
    end_q = m.evaluate(0.8)[0]
    for e in (0.81, 2.0, 100.0):
        q, qd, qdd = pb.sample(ns(e))
        close(q, end_q)
        assert not qd.any() and not qdd.any()
        assert pb.state(ns(e)) == HOLDING and pb.ended(ns(e))
    ok, msg = pb.start(ns(101))
    assert not ok and "ended" in msg
    pb.stop(ns(101))
    ok, msg = pb.start(ns(102))
    assert not ok and "ended" in msg


def forth_back_expected(m, e):
    d = m.t_end - m.t_start
    k = math.floor(e / d)
    p = e - k * d
    if k % 2 == 0:
        return m.evaluate(m.t_start + p)
    q, qd, qdd = m.evaluate(m.t_end - p)
    return q, -qd, qdd


def test_forth_back_plays_forth_then_the_reversed_motion():
    m = load_motion()
    pb = Playback(m, FORTH_BACK)
    pb.start(T0)
    for e in np.linspace(0.0, 4.0, 977)[1:-1]:  # five passes, times not on the turnarounds
        got = pb.sample(ns(e))
        want = forth_back_expected(m, (ns(e) - T0) * 1e-9)
        close(got[0], want[0])
        close(got[1], want[1])
        close(got[2], want[2], 1e-11)
        assert pb.state(ns(e)) == PLAYING
        assert pb.backwards(ns(e)) == (math.floor((ns(e) - T0) * 1e-9 / 0.8) % 2 == 1)
        close(pb.motion_time(ns(e)), forth_back_expected_time((ns(e) - T0) * 1e-9))


def forth_back_expected_time(e):
    k = math.floor(e / 0.8)
    p = e - k * 0.8
    return p if k % 2 == 0 else 0.8 - p


def test_forth_back_turnaround():
    """Position continuous; (4.1) joints at rest on both sides; (4.2) fingers reverse their speed."""
    m = load_motion()
    pb = Playback(m, FORTH_BACK)
    pb.start(T0)
    for turn in (0.8, 1.6, 2.4):
        qa, qda, _ = pb.sample(ns(turn) - 1000)
        qb, qdb, _ = pb.sample(ns(turn) + 1000)
        np.testing.assert_allclose(qa, qb, atol=1e-7)  # 1 us either side at <= 2 rad/s
        np.testing.assert_allclose(qda[:8], 0.0, atol=1e-9)
        np.testing.assert_allclose(qdb[:8], 0.0, atol=1e-9)
        v = np.array([-12.75e-3, 15e-3, 15e-3, 15e-3, 15e-3])  # section 4.5
        sign = 1.0 if turn in (0.8, 2.4) else -1.0  # forth before 0.8 and 2.4, back before 1.6
        close(qda[8:], sign * v, 1e-9)
        close(qdb[8:], -sign * v, 1e-9)


def test_repeat_restarts_from_the_first_point():
    m = load_motion()
    pb = Playback(m, REPEAT)
    pb.start(T0)
    for e in (0.1, 0.9, 1.7, 2.35):
        got = pb.sample(ns(e))
        want = m.evaluate(math.fmod((ns(e) - T0) * 1e-9, 0.8))
        for g, w in zip(got, want, strict=True):
            close(g, w, 1e-11)


def test_stop_start_resume_and_reset():
    m = load_motion()
    pb = Playback(m, NONE)
    first = m.evaluate(0.0)[0]
    q, qd, _ = pb.sample(ns(5.0))  # not started: holds the first point at rest
    close(q, first)
    assert not qd.any()
    ok, msg = pb.stop(ns(5.0))
    assert ok and "already holding" in msg
    pb.start(ns(5.0))
    pb.sample(ns(5.3))
    ok, msg = pb.stop(ns(5.3))
    assert ok and "t = 0.3 s" in msg
    assert pb.state(ns(5.5)) == HOLDING and not pb.ended(ns(5.5))
    for e in (5.31, 6.0, 9.0):  # time runs, the position does not
        q, qd, qdd = pb.sample(ns(e))
        close(q, m.evaluate(0.3)[0])
        assert not qd.any() and not qdd.any()
    ok, msg = pb.start(ns(9.0))
    assert ok and "from t = 0.3 s" in msg and pb.origin_ns == ns(9.0) - 300_000_000
    got = pb.sample(ns(9.2))
    for g, w in zip(got, m.evaluate(0.5), strict=True):
        close(g, w)
    ok, msg = pb.reset(ns(9.2))
    assert ok and "jump" in msg and "playing" in msg
    for g, w in zip(pb.sample(ns(9.3)), m.evaluate(0.1), strict=True):
        close(g, w)
    pb.stop(ns(9.3))
    ok, msg = pb.reset(ns(9.4))
    assert ok and "until ~/start" in msg
    close(pb.sample(ns(12.0))[0], first)
    assert pb.state(ns(12.0)) == HOLDING


def test_goal_while_moving_starts_where_the_motion_is(model):
    m = load_motion()
    pb = Playback(m, FORTH_BACK)
    pb.start(T0)
    now = ns(0.37)
    here = m.evaluate(0.37)[0]
    j = [IDX["arm_joint_1"], IDX["finger_2_actuator"]]
    g = pb.goal(now, j, [0.5], [[0.2, 0.010]], "smooth", model)
    assert pb.source == "goal" and pb.state(now) == GOAL and pb.origin_ns == now
    close(g.evaluate(0.0)[0], here)  # no jump
    q, qd, _ = pb.sample(now)
    close(q, here)
    assert not qd.any()  # (4.1) starts at rest: the velocity steps to 0
    for e in (0.1, 0.25, 0.5, 3.0):
        got = pb.sample(now + int(e * 1e9))
        for a, b in zip(got, g.evaluate(e), strict=True):
            close(a, b, 1e-11)
        held = [i for i in range(N) if i not in j]
        np.testing.assert_array_equal(got[0][held], here[held])
    assert pb.state(now + int(0.6e9)) == HOLDING and pb.ended(now + int(0.6e9))
    assert not pb.start(now + int(0.7e9))[0]  # nothing left to play
    pb.stop(now + int(0.7e9))
    assert not pb.start(now + int(0.8e9))[0]
    close(pb.sample(now + int(1e9))[0][j], [0.2, 0.010])


def test_refused_goal_leaves_the_playback_unchanged(model):
    m = load_motion()
    pb = Playback(m, NONE)
    pb.start(T0)
    with pytest.raises((MotionError, ConfigError)):
        pb.goal(ns(0.2), [IDX["arm_joint_2"]], [0.5], [[9.0]], "smooth", model)
    assert pb.source == "scenario" and pb.origin_ns == T0
    for g, w in zip(pb.sample(ns(0.3)), m.evaluate(0.3), strict=True):
        close(g, w)


def test_goal_while_stopped_plays_at_once(model):
    pb = Playback(load_motion(), NONE)
    pb.goal(ns(1.0), [0], [0.5], [[0.3]], "linear", model)
    assert pb.running and pb.state(ns(1.1)) == GOAL
    close(pb.sample(ns(1.25))[0][0], 0.15)
    close(pb.sample(ns(1.25))[1][0], 0.6)


def test_clock_going_back_does_not_rewind_the_motion():
    m = load_motion()
    pb = Playback(m, NONE)
    pb.start(T0)
    pb.sample(ns(0.4))
    got = pb.sample(ns(0.1))  # a simulated clock reset
    close(got[0], m.evaluate(0.4)[0])
    close(pb.sample(ns(0.2))[0], m.evaluate(0.5)[0])


def test_bad_loop_refused():
    with pytest.raises(MotionError, match="loop"):
        Playback(load_motion(), "bounce")
