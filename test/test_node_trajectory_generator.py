"""trajectory_generator with real rclpy, in-process on a private context, and
its console script as a subprocess.

Every set-point is checked against the core: Motion.evaluate (the proven laws
(4.1), (4.2)) at the motion time its header stamp implies, (stamp - the
playback's clock origin) * 1e-9 s. Tolerance 1e-12 (relative to 1 + |value|):
the node samples with core.playback.MotionSampler, measured bitwise equal to
Motion.evaluate; the margin only covers ulp-level differences of numpy's sin.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from builtin_interfaces.msg import Duration

from _ros import params, require_isolation, stop_process
from handarm_ros.core import CONTROL_NAMES, Motion, ParameterLaw, load_model, load_motion
from handarm_ros.core.pacing import CATCH_UP_TICKS
from handarm_ros.nodes import messages
from handarm_ros.nodes.diagnostics import OK, WARN
from handarm_ros.nodes.qos import DIAGNOSTICS, SETPOINT, STREAM
from handarm_ros.nodes.trajectory_generator import TrajectoryGeneratorNode

N = len(CONTROL_NAMES)
IDX = {n: i for i, n in enumerate(CONTROL_NAMES)}
MOTION = load_motion()
MODEL = load_model()
FIRST = MOTION.evaluate(0.0)[0]
BIN = Path(sys.executable).parent


def close(a, b, tol=1e-12):
    np.testing.assert_array_less(np.abs(np.asarray(a) - np.asarray(b)), tol * (1.0 + np.abs(b)) + 1e-300)


def make(ros, **kw) -> TrajectoryGeneratorNode:
    return ros.add(TrajectoryGeneratorNode(context=ros.context, parameter_overrides=params(**kw)))


def setpoints(ros):
    return ros.collect(JointTrajectory, SETPOINT, STREAM)


def read(msgs):
    """[(stamp_ns, q, qd, qdd)] in CONTROL_NAMES order, each message of the published layout."""
    out = []
    for m in msgs:
        assert list(m.joint_names) == list(CONTROL_NAMES) and len(m.points) == 1
        assert all(len(f) == N for f in (m.points[0].positions, m.points[0].velocities, m.points[0].accelerations))
        out.append(messages.read_setpoint(m))
    return out


def now_ns(node) -> int:
    return node.get_clock().now().nanoseconds


def after(msgs, t_ns):
    return [s for s in read(msgs) if s[0] > t_ns]


def spin_past(ros, msgs, t_ns, timeout=10.0):
    """Spin until a set-point stamped after ``t_ns`` has arrived."""
    ros.spin_until(lambda: msgs and messages.stamp_to_ns(msgs[-1].header.stamp) > t_ns, timeout,
                   f"a set-point after {t_ns}")


def check_against(samples, expect):
    """Each (stamp, q, qd, qdd) equals expect(stamp) = (q, qd, qdd)."""
    assert samples
    for stamp, q, qd, qdd in samples:
        eq, eqd, eqdd = expect(stamp)
        close(q, eq)
        close(qd, eqd)
        close(qdd, eqdd, 1e-11)  # qdd ~ 10 rad/s^2: rounding of (t - t1) / T carried further
        assert np.all(np.isfinite(q))


def trigger(ros, node, name):
    client = ros.helper.create_client(Trigger, f"/{node.get_name()}/{name}")
    res = ros.call(client, Trigger.Request())
    ros.helper.destroy_client(client)
    return res


def goal_msg(names, points, vel=None):
    msg = JointTrajectory(joint_names=list(names))
    for t, pos in points:
        sec = math.floor(t)
        pt = JointTrajectoryPoint(positions=[float(x) for x in pos],
                                  time_from_start=Duration(sec=int(sec), nanosec=int(round((t - sec) * 1e9))))
        if vel is not None:
            pt.velocities = vel
        msg.points.append(pt)
    return msg


def our_statuses(diag, node):
    return [s for a in diag for s in a.status if s.name == f"{node.get_fully_qualified_name()}: playback"]


# --------------------------------------------------------------------------- the scenario


def test_plays_the_thesis_scenario_at_its_stamps_then_holds(ros):
    node = make(ros, rate=200.0)
    got = setpoints(ros)
    diag = ros.collect(DiagnosticArray, "/diagnostics", DIAGNOSTICS)
    ros.spin_until(lambda: node.playback.running, 10, "autostart")
    origin = node.playback.origin_ns
    spin_past(ros, got, origin + 1_100_000_000)  # the 0.8 s motion, then holding
    samples = read(got)
    stamps = np.array([s[0] for s in samples])
    assert np.all(np.diff(stamps) > 0)
    check_against(samples, lambda s: MOTION.evaluate(MOTION.t_start + (s - origin) * 1e-9))
    playing = [s for s in samples if s[0] - origin < 800_000_000]
    held = [s for s in samples if s[0] - origin > 800_000_000]
    assert len(playing) > 40 and len(held) > 20
    for _, q, qd, qdd in held:  # the last point, at rest
        close(q, MOTION.evaluate(0.8)[0])
        assert not qd.any() and not qdd.any()
    # Rate roughly as set: 200 Hz -> a median interval of 5 ms (loose: a shared 2-core machine).
    assert 2.5e6 < np.median(np.diff(stamps)) < 10e6
    ros.spin_until(lambda: any(kv.key == "state" and kv.value == "holding"
                               for s in our_statuses(diag, node) for kv in s.values), 5, "holding diagnostic")
    st = our_statuses(diag, node)[-1]
    values = {kv.key: kv.value for kv in st.values}
    assert st.level == OK and "at the end" in st.message
    assert values["source"] == "scenario" and values["loop"] == "none"
    assert float(values["motion time (s)"]) > 0.8 and float(values["duration (s)"]) == 0.8


def test_forth_back_plays_the_reversed_scenario(ros):
    node = make(ros, rate=200.0, loop="forth_back")
    got = setpoints(ros)
    ros.spin_until(lambda: node.playback.running, 10, "autostart")
    origin = node.playback.origin_ns
    spin_past(ros, got, origin + 1_300_000_000)

    def expect(stamp):
        e = (stamp - origin) * 1e-9
        k = math.floor(e / 0.8)
        p = e - 0.8 * k
        if k % 2 == 0:
            return MOTION.evaluate(p)
        q, qd, qdd = MOTION.evaluate(0.8 - p)  # back in time: q(T - t), -qd, qdd
        return q, -qd, qdd

    samples = [s for s in read(got) if abs(math.remainder((s[0] - origin) * 1e-9, 0.8)) > 1e-6]
    check_against(samples, expect)
    back = [s for s in samples if (s[0] - origin) > 800_000_000]
    assert len(back) > 40
    # Going back, the fingers run at -v: finger 1 at +12.75 mm/s, fingers 2-5 at -15 mm/s.
    close(back[-1][2][8:], [12.75e-3, -15e-3, -15e-3, -15e-3, -15e-3], 1e-9)


def test_sim_time_late_ticks_do_not_slow_the_motion(ros):
    node = make(ros, rate=100.0, use_sim_time=True)
    got = setpoints(ros)
    clock = ros.helper.create_publisher(Clock, "/clock", 10)
    ros.spin_until(lambda: clock.get_subscription_count() > 0 and node.count_subscribers(SETPOINT) > 0,
                   10, "clock and set-point subscriptions")
    assert not got  # the simulated clock stands at 0 until /clock: no tick yet
    t = 50_000_000_000
    sent = []
    for i in range(40):
        clock.publish(Clock(clock=messages.ns_to_stamp(t)))
        sent.append(t)
        ros.spin_until(lambda: got and messages.stamp_to_ns(got[-1].header.stamp) == sent[-1], 10,
                       f"the set-point of clock {t}")
        t += 10_000_000 if i != 20 else 310_000_000  # one tick 0.3 s late
    origin = node.playback.origin_ns
    assert origin == sent[0]  # the first tick, at the first clock message
    samples = read(got)
    # Stamps are the simulated clock's; the late tick first publishes the last CATCH_UP_TICKS of the 30
    # ticks it missed (one period apart after the last set-point), the 25 before are skipped.
    late = [sent[20] + k * 10_000_000 for k in range(31 - CATCH_UP_TICKS, 31)]
    assert [s[0] for s in samples] == sent[:21] + late + sent[21:]
    assert (node.caught_up, node.skipped) == (CATCH_UP_TICKS, 30 - CATCH_UP_TICKS)
    check_against(samples, lambda s: MOTION.evaluate((s - origin) * 1e-9))  # each the motion at its stamp
    assert sent[21] - sent[20] == 310_000_000  # the motion jumped 0.31 s with the clock


# --------------------------------------------------------------------------- services


def test_services_start_stop_reset(ros):
    node = make(ros, rate=200.0, autostart=False)
    got = setpoints(ros)
    spin_past(ros, got, now_ns(node) + 100_000_000)
    for _, q, qd, qdd in read(got):  # holding the first point until ~/start
        close(q, FIRST)
        assert not qd.any() and not qdd.any()
    res = trigger(ros, node, "stop")
    assert res.success and "already holding" in res.message
    res = trigger(ros, node, "start")
    assert res.success and "playing" in res.message and "t = 0 s" in res.message
    t_call = now_ns(node)
    origin = node.playback.origin_ns
    spin_past(ros, got, t_call + 200_000_000)
    check_against(after(got, t_call), lambda s: MOTION.evaluate((s - origin) * 1e-9))

    res = trigger(ros, node, "stop")
    assert res.success and "holding at rest" in res.message
    t_call = now_ns(node)
    t_held = node.playback.motion_time(t_call)
    assert 0.2 < t_held < 0.8
    spin_past(ros, got, t_call + 100_000_000)
    held = after(got, t_call)
    for _, q, qd, qdd in held:
        close(q, MOTION.evaluate(t_held)[0])
        assert not qd.any() and not qdd.any()

    res = trigger(ros, node, "start")  # resumes from the held time
    assert res.success and f"from t = {t_held:.6g} s" in res.message
    t_call = now_ns(node)
    origin = node.playback.origin_ns
    assert origin < t_call - int(t_held * 1e9) + 1
    spin_past(ros, got, t_call + 100_000_000)
    resumed = after(got, t_call)
    check_against(resumed, lambda s: MOTION.evaluate((s - origin) * 1e-9))
    assert resumed[0][0] - origin > t_held * 1e9

    res = trigger(ros, node, "reset")  # while playing: jump to the first point and play on
    assert res.success and "jump to its first point" in res.message and "playing" in res.message
    t_call = now_ns(node)
    origin = node.playback.origin_ns
    spin_past(ros, got, t_call + 100_000_000)
    check_against(after(got, t_call), lambda s: MOTION.evaluate((s - origin) * 1e-9))

    trigger(ros, node, "stop")
    res = trigger(ros, node, "reset")  # while stopped: the first point, held
    assert res.success and "until ~/start" in res.message
    t_call = now_ns(node)
    spin_past(ros, got, t_call + 50_000_000)
    for _, q, qd, _ in after(got, t_call):
        close(q, FIRST)
        assert not qd.any()


def test_start_after_the_end_says_so(ros):
    node = make(ros, rate=200.0, loop="none")
    got = setpoints(ros)
    ros.spin_until(lambda: node.playback.running, 10, "autostart")
    spin_past(ros, got, node.playback.origin_ns + 850_000_000)
    assert trigger(ros, node, "stop").success
    res = trigger(ros, node, "start")
    assert not res.success and "ended" in res.message


# --------------------------------------------------------------------------- goals


@pytest.mark.parametrize("law, moving", [("smooth", False), ("linear", True)])
def test_goal_of_a_subset_reaches_its_waypoints(ros, law, moving):
    node = make(ros, rate=200.0, autostart=moving, goal_law="smooth")
    if law != "smooth":  # a run-time change of the law, applied to the next goal
        assert node.set_parameters([Parameter("goal_law", value=law)])[0].successful
    got = setpoints(ros)
    if moving:
        ros.spin_until(lambda: node.playback.running, 10, "autostart")
    scenario_origin = node.playback.origin_ns
    spin_past(ros, got, now_ns(node) + 200_000_000)
    names = ["finger_3_actuator", "arm_joint_2"]  # any order, a subset
    # slow enough for the actuators' no-load speeds (15 mm/s for the rods): faster goals are refused
    wp = [(1.5, [0.010, 2.0]), (2.5, [0.004, 1.9])]
    pub = ros.helper.create_publisher(JointTrajectory, f"/{node.get_name()}/goal", STREAM)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, "goal subscription")
    pub.publish(goal_msg(names, wp))
    ros.spin_until(lambda: node.goals_accepted == 1, 10, "goal accepted")
    assert node.refusals.total() == 0
    g0 = node.playback.origin_ns
    # Where the goal starts: the set-point position at its arrival (no jump).
    q0 = MOTION.evaluate((g0 - scenario_origin) * 1e-9)[0] if moving else FIRST
    spin_past(ros, got, g0 + 2_700_000_000)
    laws = []
    for i, n in enumerate(CONTROL_NAMES):
        if n in names:
            k = names.index(n)
            laws.append(ParameterLaw(n, law, np.array([0.0, 1.5, 2.5]),
                                     np.array([q0[i], wp[0][1][k], wp[1][1][k]])))
        else:
            laws.append(ParameterLaw(n, "smooth", np.array([0.0]), np.array([q0[i]])))
    expected = Motion(tuple(laws))
    samples = after(got, g0)
    check_against(samples, lambda s: expected.evaluate((s - g0) * 1e-9))
    moved = [IDX[n] for n in names]
    held = [i for i in range(N) if i not in moved]
    for _, q, qd, qdd in samples:  # the others do not move
        close(q[held], q0[held])
        np.testing.assert_array_equal(q[held], samples[0][1][held])
        assert not qd[held].any() and not qdd[held].any()
    # Each waypoint reached at its time: the set-points nearest 1.5 s and at the end.
    near = min(samples, key=lambda s: abs((s[0] - g0) * 1e-9 - 1.5))
    v_max = max(float(np.max(np.abs(sp[2][moved]))) for sp in samples)  # this goal's top speed
    assert abs((near[0] - g0) * 1e-9 - 1.5) < 0.02
    np.testing.assert_allclose(near[1][moved], wp[0][1], atol=v_max * abs((near[0] - g0) * 1e-9 - 1.5) + 1e-12)
    final = [s for s in samples if s[0] - g0 > 2_500_000_000]
    assert final
    for _, q, qd, qdd in final:
        close(q[moved], wp[1][1])
        assert not qd.any() and not qdd.any()
    if law == "linear":  # (4.2): constant speed between waypoints
        mid = [s for s in samples if 1.51 < (s[0] - g0) * 1e-9 < 2.49]
        close(mid[0][2][IDX["arm_joint_2"]], (1.9 - 2.0) / 1.0)


BAD_GOALS = [
    ("no point", JointTrajectory(joint_names=["arm_joint_1"]), "no point"),
    ("no joint", goal_msg([], [(0.5, [])]), "names no joint"),
    ("unknown name", goal_msg(["elbow"], [(0.5, [0.1])]), "unknown joint name 'elbow'"),
    ("duplicated name", goal_msg(["arm_joint_1", "arm_joint_1"], [(0.5, [0.1, 0.1])]), "appears twice"),
    ("NaN", goal_msg(["arm_joint_1"], [(0.5, [float("nan")])]), "not a finite number"),
    ("inf", goal_msg(["arm_joint_1", "arm_joint_3"], [(0.5, [0.1, float("inf")])]), "not a finite number"),
    ("positions length", goal_msg(["arm_joint_1", "arm_joint_3"], [(0.5, [0.1])]), "positions has 1 values"),
    ("velocities length", goal_msg(["arm_joint_1"], [(0.5, [0.1])], vel=[0.0, 0.0]), "velocities has 2"),
    ("NaN velocity", goal_msg(["arm_joint_1"], [(0.5, [0.1])], vel=[float("nan")]), "not a finite number"),
    ("time zero", goal_msg(["arm_joint_1"], [(0.0, [0.1])]), "> 0"),
    ("times not increasing", goal_msg(["arm_joint_1"], [(0.5, [0.1]), (0.5, [0.2])]), "increase strictly"),
    ("times going back", goal_msg(["arm_joint_1"], [(0.5, [0.1]), (0.3, [0.2])]), "increase strictly"),
    ("servo range", goal_msg(["arm_joint_2"], [(0.5, [2.0]), (1.0, [3.5])]), "arm_joint_2 would reach 3.5"),
    ("finger stroke", goal_msg(["finger_1_actuator"], [(0.5, [0.001])]), "finger_1_actuator would reach 0.001"),
    ("finger past its rod", goal_msg(["finger_2_actuator"], [(0.5, [0.03])]), "outside its range"),
]


def test_bad_goals_are_refused_and_the_node_keeps_publishing(ros):
    node = make(ros, rate=200.0, autostart=False)
    got = setpoints(ros)
    diag = ros.collect(DiagnosticArray, "/diagnostics", DIAGNOSTICS)
    pub = ros.helper.create_publisher(JointTrajectory, f"/{node.get_name()}/goal", STREAM)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, "goal subscription")
    for k, (what, msg, reason) in enumerate(BAD_GOALS, start=1):
        pub.publish(msg)
        ros.spin_until(lambda k=k: node.refusals.count.get("goal", 0) == k, 10, f"refusal of {what}")
        assert reason in node.refusals.last["goal"], (what, node.refusals.last["goal"])
    assert node.goals_accepted == 0 and node.playback.source == "scenario"
    t = now_ns(node)
    spin_past(ros, got, t + 50_000_000)  # still publishing, still at its last good state
    for _, q, qd, _ in read(got):
        close(q, FIRST)
        assert not qd.any()

    def warned():  # on change (at most 10 Hz) or at the next 1 Hz publication
        sts = [s for s in our_statuses(diag, node) if s.level == WARN and "last goal refused" in s.message]
        return sts and {kv.key: kv.value for kv in sts[-1].values}.get("refused goal") == str(len(BAD_GOALS))

    ros.spin_until(warned, 5, "refusal diagnostic")
    st = [s for s in our_statuses(diag, node) if s.level == WARN][-1]
    values = {kv.key: kv.value for kv in st.values}
    assert values["goals refused"] == str(len(BAD_GOALS)) and "outside its range" in values["last refused goal"]
    # A good goal clears the warning.
    pub.publish(goal_msg(["arm_joint_1"], [(0.2, [0.1])]))
    ros.spin_until(lambda: node.goals_accepted == 1, 10, "good goal")
    ros.spin_until(lambda: our_statuses(diag, node)[-1].level == OK, 5, "warning cleared")


# --------------------------------------------------------------------------- parameters


def test_parameters_refused_with_reason_and_rate_change_applies(ros):
    node = make(ros, rate=200.0, loop="forth_back")
    for name, value, why in [("rate", 5000.0, "out of range"), ("rate", 0.5, "out of range"),
                             ("rate", float("nan"), "value: nan"),
                             ("goal_law", "cubic", "must be one of smooth, linear"),
                             ("loop", "repeat", "read-only"), ("model", "x.yaml", "read-only"),
                             ("scenario", "x.yaml", "read-only"), ("autostart", False, "read-only")]:
        res = node.set_parameters([Parameter(name, value=value)])[0]
        assert not res.successful and why in res.reason, (name, value, res.reason)
    assert node.get_parameter("rate").value == 200.0 and node.get_parameter("goal_law").value == "smooth"
    d = {p.name: p for p in node.describe_parameters(["rate", "loop", "goal_law"])}
    assert (d["rate"].floating_point_range[0].from_value, d["rate"].floating_point_range[0].to_value) == (1.0, 2000.0)
    assert d["loop"].read_only and "forth_back" in d["loop"].description
    got = setpoints(ros)
    assert node.set_parameters([Parameter("rate", value=50.0)])[0].successful
    t = now_ns(node)
    ros.spin_until(lambda: len(after(got, t)) >= 12, 10, "set-points at 50 Hz")
    stamps = np.array([s[0] for s in after(got, t)])
    assert 10e6 < np.median(np.diff(stamps)) < 40e6  # 20 ms, loosely
    periods = [tm.timer_period_ns for tm in node.timers]
    assert periods.count(20_000_000) == 1 and 5_000_000 not in periods  # the timer was recreated


# --------------------------------------------------------------------------- console script


def test_console_script_publishes_and_stops_on_sigint(ros):
    got = ros.collect(JointTrajectory, "/tg_proc/handarm/setpoint", STREAM)
    p = subprocess.Popen([str(BIN / "trajectory_generator"), "--ros-args", "-r", "__ns:=/tg_proc",
                          "-p", "rate:=200.0", "-p", "loop:=forth_back"],
                         stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        ros.spin_until(lambda: len(got) >= 20 or p.poll() is not None, 60, "set-points from the subprocess")
        assert p.poll() is None, f"trajectory_generator exited with {p.returncode}"
    finally:
        out, err = stop_process(p, timeout=20)
    samples = read(got)
    lo, hi = MODEL.admissible_ranges.T
    for _, q, qd, qdd in samples:
        assert np.all((q >= lo - 1e-12) & (q <= hi + 1e-12))
        assert np.all(np.isfinite(qd)) and np.all(np.isfinite(qdd))
    assert np.all(np.diff([s[0] for s in samples]) > 0)
    assert p.returncode == 0, err
    assert "Traceback" not in err + out


def test_console_script_missing_scenario_is_one_line_and_exit_2():
    require_isolation()
    p = subprocess.run([str(BIN / "trajectory_generator"), "--ros-args", "-p", "scenario:=/nonexistent/s.yaml"],
                       stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=60, check=False)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "cannot read scenario file /nonexistent/s.yaml" in lines[0], p.stderr
    assert "Traceback" not in p.stderr
