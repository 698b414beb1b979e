"""What a robot network may send the suite, case by case (each numbered case of the robustness review
is a test here, with its exact message): no lockout, no death, no absurd output.

Real rclpy on a private context for the nodes; the console scripts as subprocesses for arguments
and signals. Every wait has a deadline on a condition."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from _ros import params, stop_process
from handarm_ros.core import load_model, load_motion
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.nodes import messages
from handarm_ros.nodes.qos import (ACTUATOR_EFFORTS, ACTUATOR_STATES, DIAGNOSTICS, DIAGNOSTICS_TOPIC, JOINT_STATES,
                                   SETPOINT, STREAM, TIP_WRENCH)
from handarm_ros.nodes.hardware_sim import HardwareSimNode
from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode
from handarm_ros.nodes.kinematics import KinematicsNode
from handarm_ros.nodes.trajectory_generator import TrajectoryGeneratorNode

BIN = Path(sys.executable).parent
MODEL = load_model()
Q, QD, QDD = (x[3] for x in load_motion().evaluate(np.linspace(0.0, 0.8, 7)))
S = 1_000_000_000


def now_ns(node) -> int:
    return node.get_clock().now().nanoseconds


def sp(ns: int, q=Q, qd=QD, qdd=QDD):
    return messages.setpoint_msg(messages.ns_to_stamp(ns), q, qd, qdd)


def state(ns: int, q=Q, qd=QD):
    return messages.joint_state_msg(messages.ns_to_stamp(ns), CONTROL_NAMES, q, qd, np.zeros(13))


def wrench(ns: int, force, torque=(0.0, 0.0, 0.0)) -> WrenchStamped:
    m = WrenchStamped(header=Header(frame_id="world", stamp=messages.ns_to_stamp(ns)))
    m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = (float(x) for x in force)
    m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = (float(x) for x in torque)
    return m


class Feed:
    """A node that follows the motion, its input publisher and its output collector."""

    def __init__(self, ros, cls, output, source="setpoint", **kw):
        self.ros = ros
        self.node = ros.add(cls(context=ros.context, parameter_overrides=params(source=source, **kw)))
        self.out = ros.collect(JointState, output)
        typ, topic = (JointTrajectory, SETPOINT) if source == "setpoint" else (JointState, ACTUATOR_STATES)
        self.pub = ros.helper.create_publisher(typ, topic, STREAM)
        self.wrench = {d: ros.helper.create_publisher(WrenchStamped, TIP_WRENCH.format(d), STREAM)
                       for d in range(1, 6)} if cls is InverseDynamicsNode else {}
        ros.spin_until(lambda: self.pub.get_subscription_count() > 0
                       and all(p.get_subscription_count() > 0 for p in self.wrench.values()), 10, "discovery")
        ros.spin_until(self._outputs_matched, 10, "output discovery")

    def _outputs_matched(self):
        pubs = [p for p in (getattr(self.node, "joint_states_pub", None), getattr(self.node, "efforts_pub", None))
                if p is not None]
        return all(p.get_subscription_count() > 0 for p in pubs)

    def taken(self) -> int:
        return self.node.samples + self.node.refusals.total()

    def send(self, msg, accepted: bool):
        before, refused, n = self.taken(), self.node.refusals.total(), len(self.out)
        self.pub.publish(msg)
        self.ros.spin_until(lambda: self.taken() > before, 10, "the node to take the input")
        if accepted:
            assert self.node.refusals.total() == refused, self.node.input.last_reason
            self.ros.spin_until(lambda: len(self.out) > n, 10, "the output")
            assert self.out[-1].header.stamp == msg.header.stamp
        else:
            assert self.node.refusals.total() == refused + 1, "not refused"
        return self.node.input.last_reason

    def send_wrench(self, finger: int, msg, accepted: bool) -> str:
        node = self.node
        before, refused = node.wrenches + node.refusals.total(), node.refusals.total()
        self.wrench[finger].publish(msg)
        self.ros.spin_until(lambda: node.wrenches + node.refusals.total() > before, 10, "the wrench")
        assert node.refusals.total() == refused + (0 if accepted else 1), node.input.last_reason
        return node.input.last_reason


NODES = [(KinematicsNode, JOINT_STATES), (InverseDynamicsNode, ACTUATOR_EFFORTS)]


# --------------------------------------------------------------------------- 1. stamps cannot lock out


@pytest.mark.parametrize("cls, output", NODES)
@pytest.mark.parametrize("source", ["setpoint", "measured"])
def test_1_one_future_stamp_does_not_silence_the_node(ros, cls, output, source):
    f = Feed(ros, cls, output, source, marker_rate=0.0) if cls is KinematicsNode else Feed(ros, cls, output, source)
    msg = sp if source == "setpoint" else state
    t = now_ns(f.node)
    f.send(msg(t), accepted=True)
    why = f.send(msg(t + 10**6 * S), accepted=False)  # now + 1e6 s
    assert "ahead of this node's clock (max_lead 1 s)" in why, why
    for i in range(1, 6):  # every later sample is taken again
        f.send(msg(t + i * 1_000_000), accepted=True)
    # a publisher whose clock runs 2 s ahead: refused, with the reason, and no outage after it
    why = f.send(msg(now_ns(f.node) + 2 * S), accepted=False)
    assert "ahead of this node's clock" in why, why
    f.send(msg(t + 6_000_000), accepted=True)


@pytest.mark.parametrize("cls, output", NODES)
def test_1_a_stream_that_jumps_back_and_stays_is_taken_up_after_three(ros, cls, output):
    f = Feed(ros, cls, output)
    t = now_ns(f.node)
    f.send(sp(t), accepted=True)
    back = t - 3600 * S  # a restarted publisher an hour behind
    assert "1 of 3 consecutive" in f.send(sp(back), accepted=False)
    assert "2 of 3 consecutive" in f.send(sp(back + 1_000_000), accepted=False)
    f.send(sp(back + 2_000_000), accepted=True)
    assert f.node.input.gate.reanchors == 1 and "re-anchored" in f.node.input.gate.last_reanchor
    st = f.node.input.status("x")
    assert any(kv.key == "last stamp re-anchor" for kv in st.values)
    f.send(sp(back + 3_000_000), accepted=True)


def test_1_hardware_sim_uses_the_same_rule(ros):
    node = ros.add(HardwareSimNode(context=ros.context, parameter_overrides=params(rate=200.0)))
    pub = ros.helper.create_publisher(JointTrajectory, SETPOINT, STREAM)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, "discovery")
    sim = node._sim_ns()
    q0 = np.array(node.get_parameter("initial_positions").value)
    pub.publish(messages.setpoint_msg(messages.ns_to_stamp(sim + 10**6 * S), q0, np.zeros(13), np.zeros(13)))
    ros.spin_until(lambda: node.refusals.total() == 1, 10, "the refusal")
    assert "ahead of this node's clock (max_lead 1 s)" in node.refusals.last["setpoint"]
    assert "the simulated time" in node.refusals.last["setpoint"]
    pub.publish(messages.setpoint_msg(messages.ns_to_stamp(node._sim_ns()), q0, np.zeros(13), np.zeros(13)))
    ros.spin_until(lambda: node.applied >= 1, 10, "the next set-point applied")


# --------------------------------------------------------------------------- 2. lifecycle


def test_2_invalid_change_state_requests_get_success_false_and_the_node_goes_on(ros):
    node = ros.add(HardwareSimNode(context=ros.context, parameter_overrides=params(rate=100.0)))
    states = ros.collect(JointState, ACTUATOR_STATES)
    cli = ros.helper.create_client(ChangeState, "/hardware_sim/change_state")
    for t in (Transition(id=Transition.TRANSITION_ACTIVATE), Transition(id=99), Transition(label="bogus"),
              Transition(id=Transition.TRANSITION_CLEANUP)):  # activate while active, unknown id and label
        assert ros.call(cli, ChangeState.Request(transition=t)).success is False, t
        assert node.lifecycle_state == "active"
    n = len(states)
    ros.spin_until(lambda: len(states) > n + 3, 10, "states after the refused requests")
    assert ros.call(cli, ChangeState.Request(transition=Transition(id=Transition.TRANSITION_DEACTIVATE))).success


def test_2_after_shutdown_the_process_exits_0(ros):
    p = subprocess.Popen([str(BIN / "hardware_sim")], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        cli = ros.helper.create_client(ChangeState, "/hardware_sim/change_state")
        # a request sent the moment the service is discovered can lose its reply (the reply's writer not yet
        # matched: DDS); the invalid request changes nothing, so it is simply asked again
        for attempt in range(6):
            try:
                r = ros.call(cli, ChangeState.Request(transition=Transition(id=3)), timeout=10)
                break
            except AssertionError:
                assert attempt < 5 and p.poll() is None, "no reply to change_state in 60 s"
        assert r.success is False
        assert p.poll() is None  # still running after the invalid request
        r = ros.call(cli, ChangeState.Request(transition=Transition(label="shutdown")))
        assert r.success
        p.wait(timeout=20)
    finally:
        out, err = stop_process(p)
    assert p.returncode == 0, err[-2000:]
    assert "finalized: exiting" in err and "Traceback" not in err


# --------------------------------------------------------------------------- 3. tip wrenches


def test_3_absurd_tip_wrenches_are_refused_and_set_points_go_on(ros):
    f = Feed(ros, InverseDynamicsNode, ACTUATOR_EFFORTS)
    t = now_ns(f.node)
    f.send(sp(t), accepted=True)
    ref = np.array(f.out[-1].effort)
    assert "over max_tip_force 1000 N" in f.send_wrench(1, wrench(t, (1e200, 0, 0)), accepted=False)
    assert "|force| 10000 N" in f.send_wrench(1, wrench(t, (0, 0, 1e4)), accepted=False)
    assert "over max_tip_force" in f.send_wrench(1, wrench(t, (1e308, 0, 0)), accepted=False)
    assert "over max_tip_moment 1000 N m" in f.send_wrench(2, wrench(t, (0, 0, 0), (0, 0, 5e3)), accepted=False)
    # none of them was held: the set-points are answered with the efforts of no wrench
    f.send(sp(t + 1_000_000), accepted=True)
    np.testing.assert_array_equal(f.out[-1].effort, ref)
    assert np.all(np.abs(f.out[-1].effort) < 1e3)
    # a plausible one is taken; one stamped earlier than it is refused
    f.send_wrench(1, wrench(t + 5_000_000, (0, 0, -2.0)), accepted=True)
    assert "earlier than the previous wrench's" in f.send_wrench(1, wrench(t, (0, 0, -50.0)), accepted=False)
    f.send(sp(t + 2_000_000), accepted=True)
    assert not np.array_equal(f.out[-1].effort, ref)


def test_3_a_wrench_that_makes_the_dynamics_fail_is_named_and_dropped(ros):
    # a huge (but admitted) wrench with a huge max: the dynamics overflow, the wrench is blamed and dropped
    f = Feed(ros, InverseDynamicsNode, ACTUATOR_EFFORTS, max_tip_force=1e9)
    t = now_ns(f.node)
    f.send(sp(t), accepted=True)
    ref = np.array(f.out[-1].effort)
    f.node._values["max_tip_force"] = float("inf")  # beyond the parameter's range: only to reach the path
    f.send_wrench(3, wrench(t, (1.7e308, -1.7e308, 1.7e308)), accepted=True)
    f.pub.publish(sp(t + 1_000_000))
    ros.spin_until(lambda: "setpoint" in f.node.refusals.last, 10, "the refusal")
    assert "caused by the tip wrench of finger_3, dropped" in f.node.refusals.last["setpoint"]
    assert "the tip wrench of finger_3 makes the dynamics fail" in f.node.refusals.last["tip_wrench"]
    assert not f.node._wrench_active.any()
    f.send(sp(t + 2_000_000), accepted=True)
    np.testing.assert_allclose(f.out[-1].effort, ref, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- 4. ranges


@pytest.mark.parametrize("cls, output", NODES)
@pytest.mark.parametrize("source", ["setpoint", "measured"])
def test_4_positions_outside_the_ranges_are_refused(ros, cls, output, source):
    f = Feed(ros, cls, output, source)
    msg = sp if source == "setpoint" else state
    t = now_ns(f.node)
    f.send(msg(t), accepted=True)
    thumb = Q.copy()
    thumb[7] = 40.0
    why = f.send(msg(t + 1_000_000, q=thumb), accepted=False)
    assert "thumb_rotation_joint at 40 is outside its admissible range [-0.785398, 0.436332]" in why, why
    arm = Q.copy()
    arm[2] = 1e308
    assert "arm_joint_3 at 1e+308" in f.send(msg(t + 2_000_000, q=arm), accepted=False)
    f.send(msg(t + 3_000_000), accepted=True)



@pytest.mark.parametrize("cls, output", NODES)
@pytest.mark.parametrize("source", ["setpoint", "measured"])
def test_4_absurd_finite_rates_are_refused_not_turned_into_absurd_efforts(ros, cls, output, source):
    """Velocities of 1e300 are finite, and so were the efforts of 1e306 they gave: refused by
    max_speed_factor (x the no-load speed) and max_acceleration, and the stream goes on."""
    f = Feed(ros, cls, output, source)
    msg = sp if source == "setpoint" else state
    t = now_ns(f.node)
    f.send(msg(t), accepted=True)
    fast = QD.copy()
    fast[1] = 1e300
    why = f.send(msg(t + 1_000_000, qd=fast), accepted=False)
    assert "arm_joint_2 velocity 1e+300 is over max_speed_factor 10 x its no-load speed" in why, why
    if source == "setpoint":
        jerk = QDD.copy()
        jerk[9] = -1e12
        why = f.send(msg(t + 2_000_000, qdd=jerk), accepted=False)
        assert "finger_2_actuator acceleration -1e+12 is over max_acceleration 10000" in why, why
    f.send(msg(t + 3_000_000), accepted=True)

def test_4_a_set_point_without_velocities_is_taken_as_zeros(ros):
    f = Feed(ros, InverseDynamicsNode, ACTUATOR_EFFORTS)
    t = now_ns(f.node)
    f.send(sp(t, qd=np.zeros(13), qdd=np.zeros(13)), accepted=True)
    ref = np.array(f.out[-1].effort)
    bare = JointTrajectory(header=Header(stamp=messages.ns_to_stamp(t + 1)), joint_names=list(CONTROL_NAMES),
                           points=[JointTrajectoryPoint(positions=[float(x) for x in Q])])
    f.send(bare, accepted=True)
    np.testing.assert_array_equal(f.out[-1].effort, ref)


# --------------------------------------------------------------------------- 5. goals


def test_5_a_goal_faster_than_the_servo_is_refused_with_the_reason(ros):
    node = ros.add(TrajectoryGeneratorNode(context=ros.context, parameter_overrides=params(autostart=False)))
    pub = ros.helper.create_publisher(JointTrajectory, "/trajectory_generator/goal", STREAM)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, "discovery")
    q1 = float(node.playback.position(now_ns(node))[0])
    goal = JointTrajectory(joint_names=["arm_joint_1"],
                           points=[JointTrajectoryPoint(positions=[q1 + 0.71], time_from_start=_dur(0.001))])
    pub.publish(goal)
    ros.spin_until(lambda: node.refusals.total() == 1, 10, "the refusal")
    assert "over its no-load speed 6.54 rad/s" in node.refusals.last["goal"], node.refusals.last
    assert node.goals_accepted == 0
    goal.points[0].time_from_start = _dur(1.0)  # 0.71 rad in 1 s: 1.42 rad/s peak, taken
    pub.publish(goal)
    ros.spin_until(lambda: node.goals_accepted == 1, 10, "the slower goal")


def _dur(s: float):
    from builtin_interfaces.msg import Duration

    return Duration(sec=int(s), nanosec=int(round((s - int(s)) * 1e9)))


# --------------------------------------------------------------------------- 6. start-up arguments


def _run(*args, env=None, timeout=90):
    return subprocess.run([str(BIN / args[0]), *args[1:]], capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL, env=env, check=False)


@pytest.mark.parametrize("name", ["kinematics", "hardware_sim", "trajectory_generator"])
@pytest.mark.parametrize("args, message", [
    (["--params-file", "/nonexistent.yaml"], "Couldn't parse params file"),
    (["--bogus-flag"], "unknown ROS argument(s) after --ros-args: --bogus-flag"),
    (["-p", "rate"], "Couldn't parse parameter override rule"),
])
def test_6_malformed_ros_arguments_are_one_line_and_exit_2(name, args, message):
    proc = _run(name, "--ros-args", *args)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and lines[0].startswith(f"{name}: error:"), proc.stderr


def test_6_a_bad_value_is_one_line_for_hardware_sim_too():
    proc = _run("hardware_sim", "--ros-args", "-p", "rate:=5000.0")
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "parameter rate" in lines[0], proc.stderr


def test_6_an_unknown_parameter_is_named_in_a_warning(ros):
    p = subprocess.Popen([str(BIN / "trajectory_generator"), "--ros-args", "-p", "no_such:=1.0"],
                         stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sub = ros.collect(JointTrajectory, SETPOINT, STREAM)
    ros.spin_until(lambda: len(sub) > 0, 60, "set-points")
    out, err = stop_process(p)
    assert p.returncode == 0 and "parameter 'no_such' is not a parameter of this node" in err, err


# --------------------------------------------------------------------------- 7. parameters typed by hand


def _set(ros, node, name, value_msg):
    cli = ros.helper.create_client(SetParameters, f"/{node.get_name()}/set_parameters")
    return ros.call(cli, SetParameters.Request(parameters=[ParameterMsg(name=name, value=value_msg)])).results[0]


def test_7_an_integer_for_a_double_at_run_time_and_an_unknown_name_named(ros):
    node = ros.add(TrajectoryGeneratorNode(context=ros.context))
    r = _set(ros, node, "rate", ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=500))
    assert r.successful, r.reason
    assert node.get_parameter("rate").value == 500.0 and node._rate == 500.0
    r = _set(ros, node, "no_such", ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=1.0))
    assert not r.successful and "no_such" in r.reason, r.reason
    r = _set(ros, node, "rate", ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=5000))
    assert not r.successful and "rate" in r.reason, r.reason


def test_7_integers_at_start_for_doubles_and_double_arrays(ros):
    node = ros.add(InverseDynamicsNode(context=ros.context, parameter_overrides=params(gravity=[0, 0, -9]) + params(
        max_lead=2)))
    assert node.get_parameter("gravity").value == [0.0, 0.0, -9.0]
    assert node.get_parameter("max_lead").value == 2.0 and node.input.gate.max_lead == 2.0


# --------------------------------------------------------------------------- 8. signals at start-up


def _maps(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return ""


def _handlers_in(pid: int) -> bool:
    """The script's own handlers are in: SIGTERM is caught (Python alone never catches it)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigCgt:"):
                return bool(int(line.split()[1], 16) & (1 << (signal.SIGTERM - 1)))
    except OSError:
        pass
    return False


# the moments to signal at, each a condition on the process: its first instruction's handlers in, numpy
# being loaded, rclpy being loaded (the heavy imports), the node running (its log line)
MOMENTS = {
    "handlers in": lambda p: _handlers_in(p.pid),
    "numpy loading": lambda p: "numpy" in _maps(p.pid),
    "rclpy loading": lambda p: "_rclpy_pybind11" in _maps(p.pid),
    "kernels loaded": lambda p: "_rclpy_pybind11" in _maps(p.pid) and "numba" in _maps(p.pid),
}


def _signal_at(cmd, moment, sig, shell_background=False, timeout=120.0):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    if shell_background:
        # as a script does it: `node & ...; kill -INT $!` - the job starts with SIGINT ignored
        script = f"{' '.join(cmd)} & echo $! >&2; wait $!; echo rc=$? >&2"
        p = subprocess.Popen(["bash", "-c", script], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=env)
        child = int(p.stderr.readline())
        target = type("P", (), {"pid": child})()
    else:
        p = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, env=env)
        target = p
    deadline = time.monotonic() + timeout
    while not MOMENTS[moment](target) and p.poll() is None:
        assert time.monotonic() < deadline, f"never reached {moment}"
        time.sleep(0.001)
    os.kill(target.pid, sig)
    try:
        out, err = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.kill(target.pid, signal.SIGKILL)
        p.kill()
        out, err = p.communicate()
        raise AssertionError(f"{cmd[0]} did not stop on {sig!r} at {moment}") from None
    return p.returncode, out, err


@pytest.mark.parametrize("moment", list(MOMENTS))
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_8_a_signal_at_any_early_moment_stops_cleanly(ros, moment, sig):
    rc, out, err = _signal_at([str(BIN / "kinematics")], moment, sig)
    assert rc == 0 and "Traceback" not in err and "KeyboardInterrupt" not in err, (rc, err[-2000:])


@pytest.mark.parametrize("name", ["kinematics", "recorder", "bringup"])
def test_8_a_sigint_to_a_node_started_in_the_background_by_a_script_is_not_lost(ros, tmp_path, name):
    args = {"recorder": f"--ros-args -p output:={tmp_path / 'run'}", "bringup": "--quiet"}.get(name, "")
    rc, out, err = _signal_at([str(BIN / name), args], "rclpy loading", signal.SIGINT, shell_background=True)
    assert rc == 0 and "rc=0" in err and "Traceback" not in err, err[-2000:]


# --------------------------------------------------------------------------- 9. first start


def test_9_a_cold_cache_is_announced(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    from handarm_ros.core import warmup

    assert warmup.cache_is_cold() is False  # tools/test warmed it
    os.environ["NUMBA_CACHE_DIR"] = str(tmp_path)
    try:
        assert warmup.cache_is_cold() is True
    finally:
        del os.environ["NUMBA_CACHE_DIR"]
    # a start that stops before compiling (bad frame_id) still says it first
    proc = _run("kinematics", "--ros-args", "-p", "frame_id:=' '", env=env)
    assert proc.returncode == 2
    first = proc.stderr.splitlines()[0]
    assert f"first start: compiling the numba kernels ({warmup.COLD_START}" in first, proc.stderr


# --------------------------------------------------------------------------- 10. readable status


def test_10_status_names_carry_the_fully_qualified_name(ros):
    node = ros.add(HardwareSimNode(context=ros.context, namespace="left"))
    names = {s.name for s in node._collect()}
    assert "/left/hardware_sim: plant" in names and "/left/hardware_sim: arm_joint_2" in names


def test_10_the_monitor_line_fits_labels_peaks_and_does_not_flicker(ros):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.node import Node

    from handarm_ros.nodes.bringup import make_monitor

    mon = ros.add(make_monitor(Node, context=ros.context, model=MODEL, hardware="/hardware_sim"))
    pub = ros.helper.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10, "discovery")

    def diag(word):
        return DiagnosticArray(status=[DiagnosticStatus(name=f"/hardware_sim: {a}", hardware_id="/hardware_sim",
                                                        level=DiagnosticStatus.WARN, message=word)
                                       for a in CONTROL_NAMES])

    lines = []
    for _ in range(4):  # every actuator flips between the two words within each second
        for word in ("torque-limited", "speed-limited"):
            pub.publish(diag(word))
            ros.spin_until(lambda word=word: set(mon.not_ok.values()) == {word}, 10, word)
        lines.append(mon.lines())
    assert len({ln[0].split("| not ok")[1] for ln in lines}) == 1  # the same every second
    assert all(len(ln[0]) <= 160 for ln in lines), lines[0][0]
    assert "not ok 13: thumb arm_joint_1-7 finger_1-5 speed/torque-limited" in lines[0][0], lines[0][0]
    assert "finger_5_actuator speed/torque-limited" in lines[0][1]  # the whole list on the detail line
    assert "set-point to efforts" in lines[0][0] and "peak load" in lines[0][0]


def test_9_the_warmup_splits_its_work_in_two_parts_that_make_the_whole():
    """python -m handarm_ros.core.warmup compiles, on a cold cache, the direct dynamics in a second process
    and the rest in its own: the two parts are each step once (here on the warm cache: loads only)."""
    import io

    from handarm_ros.core import warmup

    def steps(part):
        buf = io.StringIO()
        warmup.warm(buf, part=part)
        return [line.split(": ")[1] for line in buf.getvalue().splitlines()]

    whole, direct, rest = steps(None), steps("direct"), steps("rest")
    assert direct == [warmup.DIRECT] and sorted(direct + rest) == sorted(whole) and len(whole) == len(set(whole))


@pytest.mark.parametrize("jobs", ["0", "-1", "two", "1.5"])
def test_9_a_bad_warmup_jobs_is_one_line_and_exit_2(jobs):
    proc = subprocess.run([sys.executable, "-m", "handarm_ros.core.warmup", "--jobs", jobs], capture_output=True,
                          text=True, timeout=120, check=False)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "--jobs: must be a whole number of processes, 1 or more" in proc.stderr.splitlines()[-1], proc.stderr
