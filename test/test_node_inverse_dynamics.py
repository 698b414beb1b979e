"""The inverse_dynamics node, with real rclpy on a private context: its efforts and joint reactions
equal the core's inverse dynamics for the same input and loads (and the virtual-power efforts, an
independent method), stamps match exactly, the actuator diagnostics follow the sizing rule, every
bad input and parameter is refused and the node answers afterwards.

Tolerance "1e-12 relative": |got - ref| <= 1e-12 x max(1, max |ref|) over each array. The node runs
the core's compiled kernels; the references are the core's inverse dynamics (what the node must only
translate) and two independent methods in numpy: the virtual-power efforts (6.28) and the dense
270 x 270 solve of the reactions; they differ by rounding only (~1e-13)."""
from __future__ import annotations

import math
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Header, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from _ros import params, stop_process
from handarm_ros.core import kinematics, load_model, load_motion
from handarm_ros.core.dynamics import Loads, efforts_virtual_power, inverse_dynamics, inverse_dynamics_dense, \
    with_payload
from handarm_ros.core.estimation import AccelerationEstimator
from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.nodes import messages
from handarm_ros.nodes.diagnostics import OK, WARN
from handarm_ros.nodes.qos import (ACTUATOR_EFFORTS, ACTUATOR_STATES, DIAGNOSTICS_TOPIC, JOINT_REACTIONS, LATCHED,
                                   SETPOINT, STREAM, TIP_WRENCH, WRENCH_MARKERS)
from handarm_ros.nodes.inputs import ACCEL_MAX_GAP
from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode
from handarm_ros.sizing import EXCEEDS, size_actuators

ROOT = Path(__file__).resolve().parents[1]
MODEL = load_model()
JOINT_POINTS = [MODEL.point_index(j.point) for j in MODEL.joints]
TIPS = [MODEL.point_index(f"finger_{d}_E") for d in range(1, 6)]
REL = 1e-12
NODE = "inverse_dynamics"


def close(got, ref, rel=REL):
    ref = np.asarray(ref, dtype=float)
    np.testing.assert_allclose(np.asarray(got, dtype=float), ref, rtol=0,
                               atol=rel * max(1.0, float(np.abs(ref).max())))


def samples(n: int):
    return load_motion().evaluate(np.linspace(0.0, 0.8, n))


def stamp(i: int, base: int = 1000) -> Time:
    return Time(sec=base + i // 1000, nanosec=(i % 1000) * 1_000_000)


def core(model, q, qd, qdd, loads=None):
    """The core's result: (kinematics, InverseDynamics) of one sample."""
    k = kinematics(model, q, qd, qdd)
    return k, inverse_dynamics(model, q, qd, qdd, loads)


def wrench(force, torque=(0.0, 0.0, 0.0), frame_id="world") -> WrenchStamped:
    m = WrenchStamped(header=Header(frame_id=frame_id))
    m.wrench.force.x, m.wrench.force.y, m.wrench.force.z = (float(x) for x in force)
    m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z = (float(x) for x in torque)
    return m


def state_msg(st, q, qd, names=CONTROL_NAMES):
    return messages.joint_state_msg(st, names, q, qd, np.zeros(len(names)))


class Rig:
    """The node under test, publishers of its inputs and collectors of its outputs, all matched."""

    def __init__(self, ros, **kw):
        self.ros = ros
        self.node = n = ros.add(InverseDynamicsNode(context=ros.context, parameter_overrides=params(**kw)))
        self.efforts = ros.collect(JointState, ACTUATOR_EFFORTS)
        self.reactions = ros.collect(PointCloud2, JOINT_REACTIONS)
        self.markers = ros.collect(MarkerArray, WRENCH_MARKERS)
        self.diags = ros.collect(DiagnosticArray, DIAGNOSTICS_TOPIC)
        h = ros.helper
        self.sp = h.create_publisher(JointTrajectory, SETPOINT, STREAM)
        self.st = h.create_publisher(JointState, ACTUATOR_STATES, STREAM)
        self.tip = {d: h.create_publisher(WrenchStamped, TIP_WRENCH.format(d), STREAM)
                    for d in range(1, 6)}
        ros.spin_until(lambda: n.efforts_pub.get_subscription_count() > 0
                       and n.reactions_pub.get_subscription_count() > 0
                       and n.markers_pub.get_subscription_count() > 0
                       and self.input_pub().get_subscription_count() > 0
                       and all(p.get_subscription_count() > 0 for p in self.tip.values()), 10, "discovery")

    def input_pub(self):
        return self.sp if self.node.get_parameter("source").value == "setpoint" else self.st

    def handled(self) -> int:
        return self.node.samples + self.node.refusals.total()

    def send(self, msg, accepted: bool = True, reactions: bool = True):
        """Publish one input, wait until the node took it and, if accepted, its outputs arrived."""
        before, refused = self.handled(), self.node.refusals.total()
        ne, nr = len(self.efforts), len(self.reactions)
        (self.sp if isinstance(msg, JointTrajectory) else self.st).publish(msg)
        self.ros.spin_until(lambda: self.handled() > before, 10, "the node to take the input")
        if not accepted:
            assert self.node.refusals.total() == refused + 1, "the input was not refused"
            return None
        assert self.node.refusals.total() == refused, self.node.refusals.last
        self.ros.spin_until(lambda: len(self.efforts) > ne and (len(self.reactions) > nr or not reactions), 10,
                            "outputs")
        e = self.efforts[-1]
        assert e.header.stamp == msg.header.stamp
        if not reactions:
            return e, None
        r = self.reactions[-1]
        assert r.header.stamp == msg.header.stamp
        return e, r

    def send_wrench(self, finger: int, msg, accepted: bool = True) -> None:
        before, refused = self.node.wrenches + self.node.refusals.total(), self.node.refusals.total()
        self.tip[finger].publish(msg)
        self.ros.spin_until(lambda: self.node.wrenches + self.node.refusals.total() > before, 10, "the wrench")
        assert self.node.refusals.total() == refused + (0 if accepted else 1), self.node.refusals.last

    def status(self, name: str, level=None, timeout: float = 10.0):
        """The first status '<node>: name' (at ``level``) published from now on."""
        start = len(self.diags)
        found = []

        def look():
            for arr in self.diags[start:]:
                for s in arr.status:
                    if s.name == f"/{NODE}: {name}" and (level is None or s.level == level):
                        found.append(s)
                        return True
            return False

        self.ros.spin_until(look, timeout, f"status {name} at level {level!r}")
        return found[0]


def values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def check_outputs(e, r, model, q, qd, qdd, loads=None):
    """The published efforts and reactions against the reference and the virtual powers."""
    assert list(e.name) == list(CONTROL_NAMES)
    np.testing.assert_array_equal(e.position, q)
    np.testing.assert_array_equal(e.velocity, qd)
    k, d = core(model, q, qd, qdd, loads)
    close(e.effort, d.efforts[0])
    close(e.effort, efforts_virtual_power(model, q, qd, qdd, loads)[0])
    if r is not None:
        names, data = messages.read_cloud(r)
        assert tuple(names) == messages.REACTION_FIELDS and r.header.frame_id == "world"
        assert data.shape == (len(MODEL.joint_names), 9)
        close(data[:, 0:3], k.p[0, JOINT_POINTS])
        close(data[:, 3:6], d.R[0])
        close(data[:, 6:9], d.M[0])
        dense = inverse_dynamics_dense(model, k, loads)
        close(data[:, 3:6], dense.R[0])
        close(data[:, 6:9], dense.M[0])
        assert np.isfinite(data).all()


# --------------------------------------------------------------------------- outputs = core


def test_efforts_and_reactions_equal_the_core_with_exact_stamps(ros):
    rig = Rig(ros)
    names = ros.collect(String, JOINT_REACTIONS + "/names", qos=LATCHED)  # a late joiner
    q, qd, qdd = samples(5)
    for i in range(5):
        e, r = rig.send(messages.setpoint_msg(stamp(i), q[i], qd[i], qdd[i]))
        check_outputs(e, r, MODEL, q[i], qd[i], qdd[i])
    # velocities and accelerations may be left empty: zero
    msg = messages.setpoint_msg(stamp(9), q[2], qd[2], qdd[2])
    msg.points[0].velocities = []
    msg.points[0].accelerations = []
    e, r = rig.send(msg)
    check_outputs(e, r, MODEL, q[2], np.zeros(13), np.zeros(13))
    ros.spin_until(lambda: names, 10, "the reaction names")
    assert names[0].data.split("\n") == list(MODEL.joint_names)


def test_without_reactions_only_the_efforts(ros):
    rig = Rig(ros, publish_reactions=False)
    q, qd, qdd = samples(3)
    e, _ = rig.send(messages.setpoint_msg(stamp(0), q[1], qd[1], qdd[1]), reactions=False)
    check_outputs(e, None, MODEL, q[1], qd[1], qdd[1])
    assert rig.node.set_parameters([Parameter("publish_reactions", value=True)])[0].successful
    e, r = rig.send(messages.setpoint_msg(stamp(1), q[2], qd[2], qdd[2]))
    assert len(rig.reactions) == 1  # none before the switch
    check_outputs(e, r, MODEL, q[2], qd[2], qdd[2])


# --------------------------------------------------------------------------- loads


def test_tip_wrench_changes_the_efforts_as_the_core_and_times_out(ros):
    rig = Rig(ros, tip_wrench_timeout=0.3)
    q, qd, qdd = (x[3] for x in samples(5))
    e0, _ = rig.send(messages.setpoint_msg(stamp(0), q, qd, qdd))
    force, torque = (0.0, 0.0, 5.0), (0.01, 0.0, 0.0)
    rig.send_wrench(2, wrench(force, torque))
    t_in = rig.node.get_clock().now().nanoseconds
    e1, r1 = rig.send(messages.setpoint_msg(stamp(1), q, qd, qdd))
    tf, tm = np.zeros((5, 3)), np.zeros((5, 3))
    tf[1], tm[1] = force, torque
    check_outputs(e1, r1, MODEL, q, qd, qdd, Loads(tip_force=tf, tip_moment=tm))
    assert abs(e1.effort[9] - e0.effort[9]) > 1.0  # finger 2's rod feels 5 N at its tip
    # the same wrench again, held, then dropped 0.3 s after the last arrival
    i = 2
    deadline = time.monotonic() + 10
    while True:
        e, _ = rig.send(messages.setpoint_msg(stamp(i), q, qd, qdd))
        i += 1
        if np.array_equal(e.effort, e0.effort):
            break
        close(e.effort, e1.effort, 0.0)
        assert time.monotonic() < deadline, "the wrench never timed out"
        ros.spin_for(0.02)
    assert rig.node.get_clock().now().nanoseconds - t_in >= 0.3e9

    # timeout 0 holds; a parameter constant adds to the topic's; frame '' is the global frame too
    assert rig.node.set_parameters([Parameter("tip_wrench_timeout", value=0.0),
                                    Parameter("tip_force.finger_3", value=[1.0, -2.0, 0.5])])[0].successful
    rig.send_wrench(3, wrench((0.0, 3.0, 0.0), frame_id=""))
    ros.spin_for(0.5)
    e, r = rig.send(messages.setpoint_msg(stamp(i), q, qd, qdd))
    tf = np.zeros((5, 3))
    tf[2] = [1.0, 1.0, 0.5]
    check_outputs(e, r, MODEL, q, qd, qdd, Loads(tip_force=tf))


def test_gravity_and_payload_parameters(ros):
    rig = Rig(ros)
    q, qd, qdd = (x[2] for x in samples(4))
    g = [0.0, 4.0, -8.0]
    assert rig.node.set_parameters([Parameter("gravity", value=g)])[0].successful
    e, r = rig.send(messages.setpoint_msg(stamp(0), q, qd, qdd))
    check_outputs(e, r, MODEL, q, qd, qdd, Loads(gravity=np.array(g)))
    res = rig.node.set_parameters_atomically([Parameter("gravity", value=list(MODEL.gravity)),
                                              Parameter("payload.mass", value=0.2),
                                              Parameter("payload.com", value=[0.05, 0.0, -0.03])])
    assert res.successful, res.reason
    e, r = rig.send(messages.setpoint_msg(stamp(1), q, qd, qdd))
    loaded = with_payload(MODEL, 0.2, [0.05, 0.0, -0.03])
    check_outputs(e, r, loaded, q, qd, qdd)
    assert abs(e.effort[1] - core(MODEL, q, qd, qdd)[1].efforts[0, 1]) > 0.1  # servo 2 carries 200 g more
    inertia = [1e-4, 0.0, 0.0, 0.0, 2e-4, 0.0, 0.0, 0.0, 2.5e-4]
    assert rig.node.set_parameters([Parameter("payload.inertia", value=inertia)])[0].successful
    e, r = rig.send(messages.setpoint_msg(stamp(2), q, qd, qdd))
    check_outputs(e, r, with_payload(MODEL, 0.2, [0.05, 0.0, -0.03], np.reshape(inertia, (3, 3))), q, qd, qdd)
    assert rig.node.set_parameters([Parameter("payload.mass", value=0.0)])[0].successful
    e, r = rig.send(messages.setpoint_msg(stamp(3), q, qd, qdd))
    check_outputs(e, r, MODEL, q, qd, qdd)


def test_parameter_refusals_give_the_core_reason_and_keep_the_state(ros):
    rig = Rig(ros)
    q, qd, qdd = (x[1] for x in samples(3))
    bad = [
        ("gravity", [0.0, math.nan, -9.81], "gravity must be 3 finite numbers"),
        ("gravity", [0.0, -9.81], "gravity must be 3 numbers"),
        ("payload.mass", -1.0, "payload mass must be positive"),
        ("payload.mass", math.nan, "payload mass must be positive"),
        ("payload.com", [0.0, 0.0], "payload.com must be 3 numbers"),
        ("payload.com", [0.0, math.inf, 0.0], "must be finite"),
        ("payload.inertia", [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 5.0], "triangle inequality"),
        ("tip_force.finger_2", [math.inf, 0.0, 0.0], "tip_force contains non-finite values"),
        ("tip_moment.finger_5", [0.0, 0.0], "tip_moment.finger_5 must be 3 numbers"),
        ("source", "camera", "must be one of"),
        ("frame_id", "", "frame name"),
        ("tip_wrench_timeout", -1.0, ""),
        ("accel_cutoff_hz", 0.0, ""),
        ("wrench_marker_rate", math.nan, ""),
    ]
    before = {name: rig.node.get_parameter(name).value for name, _, _ in bad}
    for name, value, reason in bad:
        res = rig.node.set_parameters([Parameter(name, value=value)])[0]
        assert not res.successful, name
        assert reason in res.reason, (name, res.reason)
        assert rig.node.get_parameter(name).value == before[name]
    # and through the service, as `ros2 param set` does it
    client = ros.helper.create_client(SetParameters, f"/{NODE}/set_parameters")
    req = SetParameters.Request(parameters=[Parameter("payload.mass", value=-2.0).to_parameter_msg()])
    res = ros.call(client, req).results[0]
    assert not res.successful and "payload mass must be positive" in res.reason and "0 = no payload" in res.reason
    e, r = rig.send(messages.setpoint_msg(stamp(0), q, qd, qdd))
    check_outputs(e, r, MODEL, q, qd, qdd)


def test_a_bad_override_at_start_is_one_line_and_exit_2():
    """What runner.run turns a ValueError at construction into: the node refuses to start."""
    import rclpy

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        with pytest.raises(ValueError, match="payload mass must be positive"):
            InverseDynamicsNode(context=ctx, parameter_overrides=params(payload__mass=-1.0))
    finally:
        ctx.try_shutdown()


# --------------------------------------------------------------------------- diagnostics


def test_diagnostics_warn_for_servo_2_at_the_thesis_peak_and_ok_for_small_loads(ros):
    motion = load_motion()
    t = motion.sample_times(1e-3)
    Q, QD, QDD = motion.evaluate(t)
    eff = inverse_dynamics(MODEL, Q, QD, QDD).efforts
    i = int(np.argmax(np.abs(eff[:, 1])))
    assert abs(eff[i, 1]) == pytest.approx(4.338, abs=5e-4)  # the README's sizing table: 4.338 N m at 0.598 s
    assert t[i] == pytest.approx(0.598, abs=1e-3)

    rig = Rig(ros)
    rig.send(messages.setpoint_msg(stamp(0), Q[i], QD[i], QDD[i]))
    s2 = rig.status("arm_joint_2", WARN)
    v = values(s2)
    assert float(v["effort (N m)"]) == pytest.approx(eff[i, 1], rel=1e-5)
    assert float(v["rating (N m)"]) == 0.59
    assert float(v["load (%)"]) == pytest.approx(100 * abs(eff[i, 1]) / 0.59, rel=1e-5)  # 735 %
    assert float(v["envelope (%)"]) == pytest.approx(
        100 * abs(eff[i, 1]) / (0.59 * (1 - abs(QD[i, 1]) / MODEL.actuators[1].params["no_load_speed"])), rel=1e-5)
    assert "exceeds its stall torque 0.59 N m" in s2.message
    # every actuator as size_actuators says for this sample, as a consumer keeping statuses by name holds
    # them when s2 arrives (an array on change holds the statuses that changed)
    k = next(j for j in range(len(rig.diags) - 1, -1, -1) if s2 in rig.diags[j].status)
    by_name = {s.name: s for arr in rig.diags[:k + 1] for s in arr.status}
    for r in size_actuators(MODEL, [t[i]], eff[i:i + 1], QD[i:i + 1]):
        assert by_name[f"/{NODE}: {r.name}"].level == (WARN if r.status == EXCEEDS else OK), r.name
    assert by_name[f"/{NODE}: arm_joint_7"].level == OK  # 0.18 N m, 31 % of its stall torque
    assert by_name[f"/{NODE}: input"].level == OK

    # without gravity and at rest servo 2 carries nothing: OK, published on the change
    assert rig.node.set_parameters([Parameter("gravity", value=[0.0, 0.0, 0.0])])[0].successful
    rig.send(messages.setpoint_msg(stamp(1), Q[i], np.zeros(13), np.zeros(13)))
    s2 = rig.status("arm_joint_2", OK)
    assert float(values(s2)["load (%)"]) == 0.0


# --------------------------------------------------------------------------- bad input


def test_every_bad_setpoint_is_refused_and_the_node_answers_after(ros):
    rig = Rig(ros)
    q, qd, qdd = (x[2] for x in samples(4))
    e, r = rig.send(messages.setpoint_msg(stamp(10), q, qd, qdd))
    good_efforts = list(e.effort)

    def sp(st, q=q, qd=qd, qdd=qdd, names=CONTROL_NAMES):
        return messages.setpoint_msg(st, q, qd, qdd, names)

    def with_(x, k, v):
        x = np.array(x, dtype=float)
        x[k] = v
        return x

    two = sp(stamp(20))
    two.points.append(JointTrajectoryPoint(positions=list(q)))
    none = sp(stamp(21))
    none.points = []
    names = list(CONTROL_NAMES)
    bad = [
        (sp(stamp(22), q=with_(q, 0, math.nan)), "positions of 'arm_joint_1'"),
        (sp(stamp(23), qd=with_(qd, 4, math.inf)), "velocities of 'arm_joint_5'"),
        (sp(stamp(24), qdd=with_(qdd, 12, -math.inf)), "accelerations of 'finger_5_actuator'"),
        (sp(stamp(25), q=q[:12]), "positions has 12 values"),
        (sp(stamp(26), names=names[:6] + ["elbow"] + names[7:]), "unknown joint name 'elbow'"),
        (sp(stamp(27), q=q[:12], qd=qd[:12], qdd=qdd[:12], names=names[:12]), "missing joint name"),
        (sp(stamp(28), names=names[:12] + [names[0]]), "appears twice"),
        (two, "exactly one trajectory point"),
        (none, "exactly one trajectory point"),
        (sp(stamp(29), q=with_(q, 9, 1.0)), "outside its admissible range"),  # finger 2's rod a metre out
        (sp(stamp(30), qd=np.full(13, 1e200)), "over max_speed_factor"),  # finite, but absurd
        (sp(stamp(5)), "earlier than the previous"),
    ]
    bad_stamps = []
    for msg, reason in bad:
        bad_stamps.append(msg.header.stamp)
        rig.send(msg, accepted=False)
        assert reason in rig.node.refusals.last["setpoint"], (reason, rig.node.refusals.last)
    assert rig.node.refusals.count["setpoint"] == len(bad)
    s = rig.status("input", WARN)
    assert "refused setpoint" in s.message
    e, r = rig.send(messages.setpoint_msg(stamp(40), q, qd, qdd))
    assert list(e.effort) == good_efforts
    for m in rig.efforts + rig.reactions:
        assert m.header.stamp not in bad_stamps
        assert np.isfinite(m.effort if isinstance(m, JointState) else messages.read_cloud(m)[1]).all()


def test_bad_wrenches_are_refused_with_the_reason(ros):
    rig = Rig(ros)
    q, qd, qdd = (x[2] for x in samples(4))
    e0, _ = rig.send(messages.setpoint_msg(stamp(0), q, qd, qdd))
    for msg, reason in [(wrench((0.0, 0.0, 5.0), frame_id="finger_2_link_16"), "is not the global frame"),
                        (wrench((math.nan, 0.0, 5.0)), "force"),
                        (wrench((0.0, 0.0, 5.0), (0.0, math.inf, 0.0)), "torque")]:
        rig.send_wrench(2, msg, accepted=False)
        assert reason in rig.node.refusals.last["tip_wrench finger_2"], rig.node.refusals.last
    e, _ = rig.send(messages.setpoint_msg(stamp(1), q, qd, qdd))
    np.testing.assert_array_equal(e.effort, e0.effort)  # none of them applied
    rig.send_wrench(2, wrench((0.0, 0.0, 5.0)))
    e, r = rig.send(messages.setpoint_msg(stamp(2), q, qd, qdd))
    tf = np.zeros((5, 3))
    tf[1] = [0.0, 0.0, 5.0]
    check_outputs(e, r, MODEL, q, qd, qdd, Loads(tip_force=tf))


def test_measured_states_with_estimated_accelerations_and_bad_states(ros):
    rig = Rig(ros)
    assert rig.node.set_parameters([Parameter("source", value="measured")])[0].successful
    ros.spin_until(lambda: rig.st.get_subscription_count() > 0 and rig.sp.get_subscription_count() == 0, 10,
                   "the node to re-subscribe")
    motion = load_motion()
    t = 0.2 + 0.002 * np.arange(6)
    Q, QD, _ = motion.evaluate(t)
    est = AccelerationEstimator(13, 50.0, ACCEL_MAX_GAP)
    base = 50_000_000_000
    for i in range(4):
        ns = base + 2_000_000 * i
        qdd = est.update((ns - base) * 1e-9, QD[i])
        e, r = rig.send(state_msg(messages.ns_to_stamp(ns), Q[i], QD[i]))
        check_outputs(e, r, MODEL, Q[i], QD[i], qdd)
    last = messages.ns_to_stamp(base + 2_000_000 * 3)
    no_velocity = messages.joint_state_msg(messages.ns_to_stamp(base + 10_000_000), CONTROL_NAMES, Q[4])
    for msg, reason in [(state_msg(last, Q[4], QD[4]), "does not follow"),
                        (state_msg(messages.ns_to_stamp(base), Q[4], QD[4]), "earlier than the previous state's"),
                        (no_velocity, "velocity is empty"),
                        (state_msg(messages.ns_to_stamp(base + 10_000_000), Q[4], np.full(13, math.nan)),
                         "not a finite number"),
                        (state_msg(messages.ns_to_stamp(base + 10_000_000), Q[4][:5], QD[4][:5],
                                   CONTROL_NAMES[:5]), "missing joint names")]:
        rig.send(msg, accepted=False)
        assert reason in rig.node.refusals.last["measured"], rig.node.refusals.last
    # the estimate continues from its last good sample
    ns = base + 2_000_000 * 4
    qdd = est.update((ns - base) * 1e-9, QD[4])
    e, r = rig.send(state_msg(messages.ns_to_stamp(ns), Q[4], QD[4]))
    check_outputs(e, r, MODEL, Q[4], QD[4], qdd)


def test_a_clock_jumping_back_restarts_the_order_of_stamps(ros):
    rig = Rig(ros, use_sim_time=True)

    q, qd, qdd = (x[1] for x in samples(2))
    ros.set_clock(rig.node, 100)
    rig.send(messages.setpoint_msg(Time(sec=100), q, qd, qdd))
    rig.send(messages.setpoint_msg(Time(sec=5), q, qd, qdd), accepted=False)
    ros.set_clock(rig.node, 5)  # the simulator restarted
    e, r = rig.send(messages.setpoint_msg(Time(sec=5), q, qd, qdd))
    check_outputs(e, r, MODEL, q, qd, qdd)


# --------------------------------------------------------------------------- markers


def test_wrench_markers_are_off_by_default_and_show_the_loads(ros):
    rig = Rig(ros)
    assert rig.node._marker_timer is None
    assert rig.node.set_parameters([Parameter("wrench_markers", value=True),
                                    Parameter("wrench_marker_rate", value=50.0)])[0].successful
    q, qd, qdd = (x[2] for x in samples(4))
    rig.send_wrench(4, wrench((1.0, 2.0, -3.0), (0.0, 0.1, 0.0)))
    n0 = len(rig.markers)
    e, r = rig.send(messages.setpoint_msg(stamp(0), q, qd, qdd))
    # (switching the timer on and changing its rate may also have published a DELETEALL alone)
    ros.spin_until(lambda: any(len(a.markers) > 1 for a in rig.markers[n0:]), 10, "markers")
    arr = next(a for a in rig.markers[n0:] if len(a.markers) > 1)
    assert arr.markers[0].action == Marker.DELETEALL
    by_ns = {}
    for m in arr.markers[1:]:
        assert m.header.stamp == e.header.stamp and m.header.frame_id == "world" and m.type == Marker.ARROW
        by_ns.setdefault(m.ns, []).append(m)
    k, d = core(MODEL, q, qd, qdd)
    tip = k.p[0, TIPS[3]]
    (f,), (mo,) = by_ns["tip_force"], by_ns["tip_moment"]
    scale = 0.01
    close([f.points[0].x, f.points[0].y, f.points[0].z], tip)
    close([f.points[1].x, f.points[1].y, f.points[1].z], tip + scale * np.array([1.0, 2.0, -3.0]))
    close([mo.points[1].x - mo.points[0].x, mo.points[1].y - mo.points[0].y, mo.points[1].z - mo.points[0].z],
          [0.0, scale * 0.1, 0.0])
    _, dl = core(MODEL, q, qd, qdd, Loads(tip_force=np.array([[0, 0, 0]] * 3 + [[1.0, 2.0, -3.0], [0, 0, 0]]),
                                          tip_moment=np.array([[0, 0, 0]] * 3 + [[0.0, 0.1, 0.0], [0, 0, 0]])))
    largest = np.argsort(-np.linalg.norm(dl.R[0], axis=1))[:5]
    reac = sorted(by_ns["reaction_force"], key=lambda m: m.id)
    assert len(reac) == 5
    for m, j in zip(reac, largest, strict=True):
        close([m.points[0].x, m.points[0].y, m.points[0].z], k.p[0, JOINT_POINTS[j]])


# --------------------------------------------------------------------------- console script


def test_console_script_answers_a_setpoint_and_stops_on_sigint(ros):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([str(ROOT / ".venv/bin/inverse_dynamics"), "--ros-args", "-r", "__ns:=/id_script"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        q, qd, qdd = (x[3] for x in samples(5))
        pub = ros.helper.create_publisher(JointTrajectory, f"/id_script/{SETPOINT}", STREAM)
        got = ros.collect(JointState, f"/id_script/{ACTUATOR_EFFORTS}")
        sent = []
        deadline = time.monotonic() + 40  # a fresh environment compiles the kernel (~10 s)
        # Until discovery completes a set-point can be lost (volatile): keep sending, new stamps each time.
        while not got:
            assert time.monotonic() < deadline and p.poll() is None, p.poll()
            if pub.get_subscription_count():
                sent.append(stamp(len(sent), base=3000))
                pub.publish(messages.setpoint_msg(sent[-1], q, qd, qdd))
            ros.spin_for(0.05)
        assert got[0].header.stamp in sent
        close(got[0].effort, core(MODEL, q, qd, qdd)[1].efforts[0])
    finally:
        out, err = stop_process(p)
    assert p.returncode == 0, err
    assert "Traceback" not in out + err, err
