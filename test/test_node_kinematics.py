"""The kinematics node, with real rclpy on a private context: what it publishes equals the core's
kinematics for the same input, every bad input is refused and the node answers afterwards."""
from __future__ import annotations

import os
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from _ros import params, stop_process
from handarm_ros.core import kinematics, load_model, load_motion
from handarm_ros.core.errors import AssemblyError
from handarm_ros.core.estimation import AccelerationEstimator
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.nodes import messages
from handarm_ros.nodes.diagnostics import WARN
from handarm_ros.nodes.qos import (ACTUATOR_STATES, DIAGNOSTICS_TOPIC, JOINT_STATES, LATCHED, MARKERS, POINT_STATES,
                                   ROBOT_DESCRIPTION, SETPOINT, STREAM)
from handarm_ros.nodes.inputs import ACCEL_MAX_GAP
from handarm_ros.nodes.kinematics import KinematicsNode

ROOT = Path(__file__).resolve().parents[1]
MODEL = load_model()
TREE = [MODEL.joint_index(j.name) for j in MODEL.tree_joints]
TIPS = [MODEL.point_index(f"finger_{d}_E") for d in range(1, 6)]


def motion_samples(n: int):
    q, qd, qdd = load_motion().evaluate(np.linspace(0.0, 0.8, n))
    return q, qd, qdd


def stamp(i: int, base: int = 1000) -> Time:
    return Time(sec=base + i // 1000, nanosec=(i % 1000) * 1_000_000)


def cloud_of(k) -> np.ndarray:
    return np.concatenate([k.p[0], k.v[0], k.a[0]], axis=1)


def state_msg(st, q, qd, names=CONTROL_NAMES):
    return messages.joint_state_msg(st, names, q, qd, np.zeros(len(names)))


class Rig:
    """The node under test, a publisher of its input and collectors of its outputs, all matched."""

    def __init__(self, ros, source="setpoint", **kw):
        self.ros = ros
        self.node = ros.add(KinematicsNode(context=ros.context, parameter_overrides=params(source=source, **kw)))
        self.joints = ros.collect(JointState, JOINT_STATES)
        self.points = ros.collect(PointCloud2, POINT_STATES)
        self.markers = ros.collect(MarkerArray, MARKERS)
        self.diags = ros.collect(DiagnosticArray, DIAGNOSTICS_TOPIC)
        self.sp = ros.helper.create_publisher(JointTrajectory, SETPOINT, STREAM)
        self.st = ros.helper.create_publisher(JointState, ACTUATOR_STATES, STREAM)
        n = self.node
        ros.spin_until(lambda: n.joint_states_pub.get_subscription_count() > 0
                       and n.point_states_pub.get_subscription_count() > 0
                       and n.markers_pub.get_subscription_count() > 0
                       and (self.sp if n.get_parameter("source").value == "setpoint" else self.st)
                       .get_subscription_count() > 0, 10, "discovery")

    def handled(self) -> int:
        return self.node.samples + self.node.refusals.total()

    def send(self, msg, accepted: bool = True):
        """Publish one input and wait until the node took it (and, if accepted, its outputs arrived)."""
        before = self.handled()
        nj, npt, refused = len(self.joints), len(self.points), self.node.refusals.total()
        (self.sp if isinstance(msg, JointTrajectory) else self.st).publish(msg)
        self.ros.spin_until(lambda: self.handled() > before, 10, "the node to take the input")
        if accepted:
            assert self.node.refusals.total() == refused, self.node.refusals.last
            self.ros.spin_until(lambda: len(self.joints) > nj and len(self.points) > npt, 10, "outputs")
            return self.joints[-1], self.points[-1]
        assert self.node.refusals.total() == refused + 1, "the input was not refused"
        return None


def test_setpoint_outputs_equal_the_core(ros):
    rig = Rig(ros, marker_rate=0.0)
    q, qd, qdd = motion_samples(6)
    perm = np.random.default_rng(1).permutation(13)
    for i in range(6):
        if i == 3:  # names in another order
            msg = messages.setpoint_msg(stamp(i), q[i][perm], qd[i][perm], qdd[i][perm],
                                        names=[CONTROL_NAMES[j] for j in perm])
        else:
            msg = messages.setpoint_msg(stamp(i), q[i], qd[i], qdd[i])
        js, pc = rig.send(msg)
        assert js.header.stamp == stamp(i) and pc.header.stamp == stamp(i)  # exactly the input's
        fast = kinematics(MODEL, q[i], qd[i], qdd[i])
        assert list(js.name) == [j.name for j in MODEL.tree_joints] and len(js.name) == 45
        np.testing.assert_array_equal(js.position, fast.jq[0, TREE])
        np.testing.assert_array_equal(js.velocity, fast.jqd[0, TREE])
        assert len(js.effort) == 0
        names, data = messages.read_cloud(pc)
        assert tuple(names) == messages.POINT_FIELDS and data.shape == (115, 9)
        assert pc.header.frame_id == "world" and pc.height == 1 and pc.point_step == 72 and pc.is_dense
        np.testing.assert_array_equal(data, cloud_of(fast))

    # Velocities and accelerations may be left empty: a set-point at rest.
    msg = messages.setpoint_msg(stamp(9), q[2], qd[2], qdd[2])
    msg.points[0].velocities = []
    msg.points[0].accelerations = []
    js, pc = rig.send(msg)
    np.testing.assert_array_equal(messages.read_cloud(pc)[1], cloud_of(kinematics(MODEL, q[2])))
    assert not np.any(js.velocity)


def test_urdf_and_point_names_reach_a_late_joiner(ros):
    rig = Rig(ros, marker_rate=0.0)
    q, qd, qdd = motion_samples(2)
    js, _ = rig.send(messages.setpoint_msg(stamp(0), q[1], qd[1], qdd[1]))
    # Subscribed only now, long after the one publication at start: transient local delivers it.
    urdf = ros.collect(String, ROBOT_DESCRIPTION, qos=LATCHED)
    names = ros.collect(String, POINT_STATES + "/names", qos=LATCHED)
    ros.spin_until(lambda: urdf and names, 10, "latched robot_description and point names")
    root = ET.fromstring(urdf[0].data)
    joints = [j.get("name") for j in root.iter("joint")]
    assert len(joints) == 45 and list(js.name) == joints
    assert len(root.findall("link")) == 46 and root.find("link").get("name") == "world"
    assert names[0].data.split("\n") == list(MODEL.point_names) and len(MODEL.point_names) == 115
    pubs = ros.helper.get_publishers_info_by_topic("/" + ROBOT_DESCRIPTION)
    assert [p.qos_profile.durability for p in pubs] == [LATCHED.durability]
    assert [p.qos_profile.reliability for p in pubs] == [LATCHED.reliability]


def test_measured_states_with_estimated_accelerations(ros):
    cutoff = 40.0
    rig = Rig(ros, source="measured", accel_cutoff_hz=cutoff, marker_rate=0.0)
    q, qd, _ = motion_samples(12)
    # Irregular sampling, and a gap longer than ACCEL_MAX_GAP that restarts the estimate.
    ns = 5_000_000_000 + np.cumsum([0, 1_000_000, 2_500_000, 700_000, 1_000_000, 4_000_000, 1_000_000,
                                    int(ACCEL_MAX_GAP * 1e9) + 1_000_000, 1_000_000, 3_000_000, 1_000_000,
                                    1_000_000])
    est = AccelerationEstimator(13, cutoff, ACCEL_MAX_GAP)
    nonzero = 0
    for i in range(12):
        st = messages.ns_to_stamp(int(ns[i]))
        # The node's names in another order than CONTROL_NAMES: it reorders.
        order = np.arange(13)[::-1]
        js, pc = rig.send(state_msg(st, q[i][order], qd[i][order], names=[CONTROL_NAMES[j] for j in order]))
        assert js.header.stamp == st and pc.header.stamp == st
        a = est.update((int(ns[i]) - int(ns[0])) * 1e-9, qd[i])
        nonzero += bool(np.any(a))
        k = kinematics(MODEL, q[i], qd[i], a)
        np.testing.assert_allclose(messages.read_cloud(pc)[1], cloud_of(k), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(js.position, k.jq[0, TREE], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(js.velocity, k.jqd[0, TREE], rtol=1e-12, atol=1e-12)
    assert nonzero >= 8  # the estimate is in use, not zero throughout


def test_markers_are_the_last_samples_and_bounded(ros):
    rig = Rig(ros, marker_rate=50.0, trail_length=4)
    q, qd, qdd = motion_samples(7)
    clouds = []
    for i in range(7):
        _, pc = rig.send(messages.setpoint_msg(stamp(i), q[i], qd[i], qdd[i]))
        clouds.append(messages.read_cloud(pc)[1])
    ros.spin_until(lambda: rig.markers and rig.markers[-1].markers[0].header.stamp == stamp(6), 10, "markers")
    ms = rig.markers[-1].markers
    trails = [m for m in ms if m.ns == "fingertip_paths"]
    spheres = [m for m in ms if m.ns == "points"]
    assert len(trails) == 5 and len(spheres) == 1 and len(ms) == 6
    for d, m in enumerate(trails):
        assert m.type == Marker.LINE_STRIP and m.header.frame_id == "world"
        pts = np.array([[p.x, p.y, p.z] for p in m.points])
        # The last trail_length samples, oldest first.
        np.testing.assert_array_equal(pts, np.array([c[TIPS[d], :3] for c in clouds[-4:]]))
    assert spheres[0].type == Marker.SPHERE_LIST
    np.testing.assert_array_equal([[p.x, p.y, p.z] for p in spheres[0].points], clouds[-1][:, :3])
    assert all(m.header.stamp == stamp(6) for m in ms)
    # A held stream does not republish; switching markers off clears them in RViz.
    n = len(rig.markers)
    assert rig.node.set_parameters([Parameter("marker_rate", value=0.0)])[0].successful
    ros.spin_until(lambda: len(rig.markers) > n, 10, "DELETEALL")
    assert [m.action for m in rig.markers[-1].markers] == [Marker.DELETEALL]
    assert rig.node.set_parameters([Parameter("trail_length", value=2)])[0].successful
    assert rig.node.set_parameters([Parameter("marker_rate", value=100.0)])[0].successful
    rig.send(messages.setpoint_msg(stamp(7), q[0], qd[0], qdd[0]))
    ros.spin_until(lambda: rig.markers[-1].markers[0].header.stamp == stamp(7), 10, "markers again")
    assert [m.ns for m in rig.markers[-1].markers] == ["points"]  # one sample: no strip yet
    rig.send(messages.setpoint_msg(stamp(8), q[1], qd[1], qdd[1]))
    rig.send(messages.setpoint_msg(stamp(9), q[2], qd[2], qdd[2]))
    ros.spin_until(lambda: rig.markers[-1].markers[0].header.stamp == stamp(9), 10, "markers again")
    assert all(len(m.points) == 2 for m in rig.markers[-1].markers if m.ns == "fingertip_paths")


def _bad_setpoints(q, qd, qdd):
    """(what, message, reason fragment) of every kind of bad set-point."""
    def sp(i, **kw):
        msg = messages.setpoint_msg(stamp(i), q, qd, qdd)
        for k, v in kw.items():
            if k == "names":
                msg.joint_names = v
            else:
                setattr(msg.points[0], k, v)
        return msg

    nan = q.copy()
    nan[4] = np.nan
    inf = qd.copy()
    inf[10] = np.inf
    far = q.copy()
    far[9] = 0.2  # finger 2's rod 0.2 m out: its slider-crank cannot close
    with pytest.raises(AssemblyError):
        kinematics(MODEL, far, qd, qdd)
    huge = qd.copy()
    huge[0] = 1e200  # finite, but absurd: refused before it could overflow the dynamics
    assert not np.isfinite(kinematics(MODEL, q, huge, qdd).a).all()
    names = list(CONTROL_NAMES)
    two = sp(20)
    two.points.append(JointTrajectoryPoint(positions=list(q)))
    return [
        ("NaN position", sp(21, positions=list(nan)), "not a finite number"),
        ("inf velocity", sp(22, velocities=list(inf)), "not a finite number"),
        ("short positions", sp(23, positions=list(q[:12])), "12 values"),
        ("long accelerations", sp(24, accelerations=list(qdd) + [0.0]), "14 values"),
        ("unknown name", sp(25, names=names[:12] + ["elbow"]), "unknown joint name 'elbow'"),
        ("missing name", sp(26, names=names[:12], positions=list(q[:12]), velocities=[], accelerations=[]),
         "missing joint name finger_5_actuator"),
        ("duplicated name", sp(27, names=names[:12] + [names[0]]), "appears twice"),
        ("two points", two, "exactly one trajectory point"),
        ("out of range", sp(28, positions=list(far)), "outside its admissible range"),
        ("overflow", sp(29, velocities=list(huge)), "over max_speed_factor"),
        ("stamp backwards", messages.setpoint_msg(stamp(1), q, qd, qdd), "earlier than the previous"),
    ]


def test_every_bad_setpoint_is_refused_and_the_node_answers_after(ros):
    rig = Rig(ros, marker_rate=0.0)
    q, qd, qdd = (x[3] for x in motion_samples(7))
    good = rig.send(messages.setpoint_msg(stamp(10), q, qd, qdd))
    bad = _bad_setpoints(q, qd, qdd)
    for what, msg, reason in bad:
        rig.send(msg, accepted=False)
        assert reason in rig.node.refusals.last["setpoint"], (what, rig.node.refusals.last)
    assert rig.node.refusals.count == {"setpoint": len(bad)}
    # The last good state is kept whole: the markers would show it, finite.
    spheres = rig.node.markers().markers[-1]
    np.testing.assert_array_equal([[p.x, p.y, p.z] for p in spheres.points], messages.read_cloud(good[1])[1][:, :3])
    # /diagnostics says so, with the reason and the figures.
    ros.spin_until(lambda: any(s.level == WARN and "earlier than the previous" in s.message
                               for d in rig.diags for s in d.status), 10, "a diagnostics warning")
    st = [s for d in rig.diags for s in d.status if s.level == WARN][-1]
    assert st.name == "/kinematics: kinematics"
    values = {kv.key: kv.value for kv in st.values}
    assert values["refused setpoint"] == str(len(bad)) and "input rate (Hz)" in values
    assert float(values["last compute time (us)"]) > 0
    # The node still answers, and nothing it published came from a bad input or is not finite.
    js, pc = rig.send(messages.setpoint_msg(stamp(40), q, qd, qdd))
    np.testing.assert_array_equal(messages.read_cloud(pc)[1], messages.read_cloud(good[1])[1])
    assert [m.header.stamp for m in rig.joints] == [stamp(10), stamp(40)]
    assert [m.header.stamp for m in rig.points] == [stamp(10), stamp(40)]
    for m in rig.points:
        assert np.isfinite(messages.read_cloud(m)[1]).all()
    # An equal stamp is not going backwards: the same set-point again is answered.
    rig.send(messages.setpoint_msg(stamp(40), q, qd, qdd))


def test_every_bad_state_is_refused_and_the_estimate_keeps_its_last_good_state(ros):
    cutoff = 60.0
    rig = Rig(ros, source="measured", accel_cutoff_hz=cutoff, marker_rate=0.0)
    q, qd, _ = motion_samples(8)
    est = AccelerationEstimator(13, cutoff, ACCEL_MAX_GAP)
    t0 = 7_000_000_000
    ns = [t0 + i * 1_000_000 for i in range(8)]

    def good(i):
        js, pc = rig.send(state_msg(messages.ns_to_stamp(ns[i]), q[i], qd[i]))
        a = est.update((ns[i] - t0) * 1e-9, qd[i])
        np.testing.assert_allclose(messages.read_cloud(pc)[1], cloud_of(kinematics(MODEL, q[i], qd[i], a)),
                                   rtol=1e-12, atol=1e-12)

    good(0)
    good(1)
    far = q[2].copy()
    far[12] = -0.3
    nan = qd[2].copy()
    nan[0] = np.nan
    no_velocity = state_msg(messages.ns_to_stamp(ns[2]), q[2], qd[2])
    no_velocity.velocity = []
    bad = [
        (state_msg(messages.ns_to_stamp(ns[2]), far, qd[2]), "outside its admissible range"),
        (state_msg(messages.ns_to_stamp(ns[2]), q[2], nan), "not a finite number"),
        (no_velocity, "velocity is empty"),
        (state_msg(messages.ns_to_stamp(ns[2]), q[2][:12], qd[2][:12], names=CONTROL_NAMES[:12]),
         "missing joint name"),
        (state_msg(messages.ns_to_stamp(ns[2]), q[2], qd[2], names=CONTROL_NAMES[:12] + ("arm_joint_1",)),
         "appears twice"),
        (state_msg(messages.ns_to_stamp(ns[0]), q[2], qd[2]), "earlier than the previous state's"),  # backwards
        (state_msg(messages.ns_to_stamp(ns[1]), q[2], qd[2]), "does not follow"),  # equal
    ]
    for msg, reason in bad:
        rig.send(msg, accepted=False)
        assert reason in rig.node.refusals.last["measured"], rig.node.refusals.last
    # The refused samples never reached the estimator: it continues from sample 1.
    for i in range(2, 5):
        good(i)
    assert rig.node.refusals.total() == len(bad) and rig.node.samples == 5


def test_parameter_refusals_and_changes(ros):
    rig = Rig(ros, marker_rate=0.0)
    node = rig.node
    refused = {
        "source": ("joystick", "must be one of setpoint, measured"),
        "accel_cutoff_hz": (-1.0, ""),
        "marker_rate": (1e9, ""),
        "trail_length": (1, ""),
        "frame_id": ("", "frame_id must be a frame name"),
        "model": ("/tmp/other.yaml", ""),
    }
    for name, (value, reason) in refused.items():
        before = node.get_parameter(name).value
        res = node.set_parameters([Parameter(name, value=value)])[0]
        assert not res.successful and res.reason and reason in res.reason, (name, res.reason)
        assert node.get_parameter(name).value == before
    # Valid changes apply at once.
    assert node.set_parameters([Parameter("frame_id", value="base"),
                                Parameter("accel_cutoff_hz", value=25.0)])[0].successful
    q, qd, qdd = motion_samples(3)
    _, pc = rig.send(messages.setpoint_msg(stamp(0), q[0], qd[0], qdd[0]))
    assert pc.header.frame_id == "base"
    # source: measured re-subscribes; set-points are no longer taken.
    assert node.set_parameters([Parameter("source", value="measured")])[0].successful
    ros.spin_until(lambda: rig.st.get_subscription_count() > 0 and rig.sp.get_subscription_count() == 0, 10,
                   "re-subscription")
    assert node.get_parameter("accel_cutoff_hz").value == 25.0
    js, pc = rig.send(state_msg(stamp(1), q[1], qd[1]))
    # The first measured sample: no velocity to difference yet, so qdd = 0.
    np.testing.assert_array_equal(messages.read_cloud(pc)[1], cloud_of(kinematics(MODEL, q[1], qd[1])))
    assert node.set_parameters([Parameter("source", value="setpoint")])[0].successful
    ros.spin_until(lambda: rig.sp.get_subscription_count() > 0, 10, "re-subscription")
    # A new time line: an earlier stamp than the measured one is fine after the switch.
    rig.send(messages.setpoint_msg(stamp(0), q[2], qd[2], qdd[2]))


def test_a_clock_jumping_back_restarts_the_order_of_stamps(ros):
    rig = Rig(ros, marker_rate=0.0, use_sim_time=True)

    q, qd, qdd = (x[1] for x in motion_samples(2))
    ros.set_clock(rig.node, 100)
    rig.send(messages.setpoint_msg(Time(sec=100), q, qd, qdd))
    rig.send(messages.setpoint_msg(Time(sec=5), q, qd, qdd), accepted=False)
    ros.set_clock(rig.node, 5)  # the simulator restarted
    rig.send(messages.setpoint_msg(Time(sec=5), q, qd, qdd))


def test_the_stamp_rule_reads_the_node_clock_whether_or_not_clock_drives_it(ros):
    """The stamp rule's clock read (the system time read directly while /clock does not drive the node's
    clock) follows use_sim_time switched at run time, both ways."""
    rig = Rig(ros, marker_rate=0.0)
    node, inp = rig.node, rig.node.input
    assert abs(inp._now_ns() - node.get_clock().now().nanoseconds) < 100_000_000
    assert node.set_parameters([Parameter("use_sim_time", value=True)])[0].successful
    ros.set_clock(node, 100)
    assert inp._now_ns() == node.get_clock().now().nanoseconds == 100 * 10**9
    q, qd, qdd = (x[1] for x in motion_samples(2))
    rig.send(messages.setpoint_msg(Time(sec=102), q, qd, qdd), accepted=False)  # 2 s ahead of the clock
    rig.send(messages.setpoint_msg(Time(sec=100), q, qd, qdd))
    assert node.set_parameters([Parameter("use_sim_time", value=False)])[0].successful
    assert abs(inp._now_ns() - time.time_ns()) < 100_000_000
    rig.send(messages.setpoint_msg(messages.ns_to_stamp(time.time_ns()), q, qd, qdd))


def _start(*ros_args):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([str(ROOT / ".venv/bin/kinematics"), "--ros-args", "-p", "marker_rate:=0.0",
                             *ros_args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)


def test_console_script_answers_in_its_namespace_and_stops_on_sigint(ros):
    procs = {"": _start(), "/left": _start("-r", "__ns:=/left")}
    try:
        q, qd, qdd = (x[2] for x in motion_samples(3))
        pubs, got = {}, {}
        for ns in procs:
            pubs[ns] = ros.helper.create_publisher(JointTrajectory, f"{ns}/{SETPOINT}", STREAM)
            got[ns] = ros.collect(JointState, f"{ns}/{JOINT_STATES}")
        sent = {ns: [] for ns in procs}
        i = 0
        deadline = time.monotonic() + 30  # the first start in a fresh environment loads numba's cache
        # Until discovery completes a set-point can be lost (volatile): keep sending, new stamps each time.
        while not all(got.values()):
            assert time.monotonic() < deadline, {ns: p.poll() for ns, p in procs.items()}
            for k, ns in enumerate(procs):
                if pubs[ns].get_subscription_count() and not got[ns]:
                    st = stamp(i, base=2000 + 1000 * k)
                    pubs[ns].publish(messages.setpoint_msg(st, q, qd, qdd))
                    sent[ns].append(st)
                    i += 1
            ros.spin_for(0.05)
        ros.spin_for(0.2)
        for ns in procs:
            assert got[ns] and all(m.header.stamp in sent[ns] for m in got[ns]), ns  # no crosstalk
            np.testing.assert_array_equal(got[ns][0].position, kinematics(MODEL, q, qd, qdd).jq[0, TREE])
        names = ros.helper.get_node_names_and_namespaces()
        assert ("kinematics", "/left") in names and ("kinematics", "/") in names
    finally:
        outs = {ns: stop_process(p) for ns, p in procs.items()}
    for ns, p in procs.items():
        assert p.returncode == 0, (ns, p.returncode, outs[ns][1])
        assert "Traceback" not in outs[ns][1] + outs[ns][0], outs[ns][1]


def test_console_script_refuses_bad_start_parameters_in_one_line():
    bad = {"accel_cutoff_hz:=-1.0": "out of range", "source:=joystick": "must be one of setpoint, measured",
           "accel_cutoff_hz:=abc": "expecting type 'DOUBLE'"}
    procs = {a: _start("-p", a) for a in bad}
    try:
        for a, p in procs.items():
            out, err = p.communicate(timeout=30)
            assert p.returncode == 2, (a, p.returncode, err)
            assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and bad[a] in err, err
    finally:  # a node that wrongly started must not outlive the test
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.communicate()
