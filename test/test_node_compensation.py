"""A compensated model live, in real rclpy (private context, deadlines): hardware_sim, kinematics and
inverse_dynamics read it through their ``model`` parameter. With springs that balance servos 2 and 4 at
the thesis scenario's start pose (the zero-free-length balancer, k a b = m g r, exact: test_compensation),
the arm stays at its start pose when hardware_sim starts (the balanced servos within their deadband, the
others within the droop of their proportional loops under the hand's small offset loads), and servo 2's
measured effort is near zero and its status ok on /diagnostics; the same start without them lets the arm
fall. The published efforts and point states are the core's for the compensated model, and differ from the
uncompensated ones."""
from __future__ import annotations

import copy

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from _ros import params
from handarm_ros.core import kinematics, load_model, load_motion
from handarm_ros.core.compensation import parse, to_yaml
from handarm_ros.core.dynamics import efforts
from handarm_ros.core.model import default_model_path
from handarm_ros.nodes import messages
from handarm_ros.nodes.qos import ACTUATOR_STATES, DIAGNOSTICS_TOPIC
from handarm_ros.nodes.hardware_sim import HardwareSimNode
from test_node_inverse_dynamics import Rig as DynamicsRig
from test_node_inverse_dynamics import close, stamp
from test_node_kinematics import Rig as KinematicsRig

MODEL = load_model()
Q0 = load_motion().evaluate(np.array([0.0]))[0][0]  # hardware_sim's default initial_positions
T_WATCH = 0.5  # s of simulated time watched after the start (the uncompensated arm falls to its stop in it)
DEADBAND = MODEL.actuators[1].params["deadband"]


def balancer(model, pose, joint: int, a=0.06, b=0.05):
    """The zero-free-length spring that balances arm joint ``joint`` (1-based) at ``pose`` with the joints
    beyond held: from a above the joint on the parent link to b from it towards the centre of mass of
    everything the joint carries, k a b = m g r."""
    kin = kinematics(model, pose)
    child, parent = joint - 1, joint - 2
    jt = model.joints[model.joint_index(f"arm_joint_{joint}")]
    carried = np.arange(child, len(model.body_names))
    m = model.mass[carried].sum()
    c = (model.mass[carried, None] * kin.p[0, -45:][carried]).sum(0) / m
    Rc, oc = kin.R[0, child], kin.origin[0, child]
    rc = Rc.T @ (c - oc)
    perp = rc - (rc @ jt.axis) * jt.axis
    r = np.linalg.norm(perp)
    g = np.linalg.norm(model.gravity)
    up_parent = kin.R[0, parent].T @ (-model.gravity / g)
    return {"name": f"balancer_{joint}", "a": {"body": model.body_names[parent],
                                               "position": (jt.origin + a * up_parent).tolist()},
            "b": {"body": model.body_names[child], "position": (b * perp / r).tolist()},
            "stiffness": float(m * g * r / (a * b)), "arrangement": "pulley"}


def compensated_file(tmp_path):
    # servos 2 and 4 need 650 % and 280 % of their stall torque here; 7 needs 31 %, which its loop holds 67 mrad off
    section = {"linear_springs": [balancer(MODEL, Q0, 2), balancer(MODEL, Q0, 4), balancer(MODEL, Q0, 7)],
               # on the vertical shoulder link: it loads no servo at rest, but moves that link's centre of mass
               "counterweights": [{"body": "arm_link_1", "mass": 0.2, "position": [0.03, 0.02, 0.0]}]}
    data = copy.deepcopy(yaml.safe_load(default_model_path().read_text()))
    data["compensation"] = to_yaml(MODEL, parse(section, MODEL))
    path = tmp_path / "compensated.yaml"
    path.write_text(yaml.safe_dump(data))
    return path, load_model(path)


def watch(ros, model_path: str):
    """hardware_sim started at its default pose with no command: its states over T_WATCH simulated s."""
    states = ros.collect(JointState, ACTUATOR_STATES)
    diags = ros.collect(DiagnosticArray, DIAGNOSTICS_TOPIC)
    node = ros.add(HardwareSimNode(context=ros.context, parameter_overrides=params(model=model_path, rate=200.0)))
    assert node.lifecycle_state == "active"

    def elapsed():
        if len(states) < 2:
            return 0.0
        return (messages.stamp_to_ns(states[-1].header.stamp) - messages.stamp_to_ns(states[0].header.stamp)) * 1e-9

    ros.spin_until(lambda: elapsed() >= T_WATCH, 30, f"{T_WATCH} s of states")
    q = np.array([m.position for m in states])
    e = np.array([m.effort for m in states])
    seen = len(diags)
    name = f"{node.get_fully_qualified_name()}: arm_joint_2"

    def servo2():
        for arr in diags[seen:]:
            for s in arr.status:
                if s.name == name:
                    return s.message
        return None

    ros.spin_until(lambda: servo2() is not None, 10, "servo 2's status on /diagnostics")
    status = servo2()
    ros.executor.remove_node(node)
    node.destroy_node()
    ros.nodes.remove(node)
    return q, e, status


def test_hardware_sim_holds_the_start_pose_with_the_balancers_and_not_without(ros, tmp_path):
    path, model = compensated_file(tmp_path)
    assert np.abs(efforts(model, Q0)[0, [1, 3, 6]]).max() < 1e-9  # the design holds the pose, statically
    q, e, status = watch(ros, str(path))
    assert status == "ok", status
    drift = np.abs(q[:, :7] - Q0[:7]).max(axis=0)
    assert drift[[1, 3, 6]].max() <= DEADBAND  # the balanced servos stay inside their deadband
    # the others carry the hand's small offset loads (0.01 N m), on which a proportional loop droops by
    # load / stiffness, stiffness = stall torque x loop gain / no-load speed (docs/actuators.md)
    p = MODEL.actuators[0].params
    stiffness = p["stall_torque"] * p["loop_gain"] / p["no_load_speed"]
    droop = DEADBAND + np.abs(efforts(model, Q0)[0, :7]) / stiffness
    assert np.all(drift <= 1.5 * droop), (drift, droop)
    assert np.abs(e[:, 1]).max() < 0.05 * MODEL.actuators[1].params["stall_torque"]
    q_bare, e_bare, status_bare = watch(ros, "")
    assert status_bare != "ok", status_bare
    fall = abs(q_bare[-1, 1] - Q0[1])
    assert fall > 100 * DEADBAND  # without the springs servo 2 lets the arm fall
    assert np.abs(e_bare[:, 1]).max() > 0.9 * MODEL.actuators[1].params["stall_torque"]


def _scenario(n=5):
    return load_motion().evaluate(np.linspace(0.0, 0.8, n))


def test_kinematics_publishes_the_compensated_model(ros, tmp_path):
    """The counterweight on link 1 moves that link's centre of mass in the point states."""
    path, model = compensated_file(tmp_path)
    q, qd, qdd = _scenario()
    rig = KinematicsRig(ros, model=str(path), marker_rate=0.0)
    ref = kinematics(model, q, qd, qdd)
    com1 = model.point_index("arm_link_1_com")
    for i in range(q.shape[0]):
        _, cloud = rig.send(messages.setpoint_msg(stamp(i), q[i], qd[i], qdd[i]))
        close(messages.read_cloud(cloud)[1][com1, :3], ref.p[i, com1])
    assert np.linalg.norm(ref.p[:, com1] - kinematics(MODEL, q).p[:, com1], axis=-1).min() > 1e-3


def test_inverse_dynamics_publishes_the_compensated_efforts(ros, tmp_path):
    path, model = compensated_file(tmp_path)
    q, qd, qdd = _scenario()
    rig = DynamicsRig(ros, model=str(path), publish_reactions=False)
    ref = efforts(model, q, qd, qdd)
    for i in range(q.shape[0]):
        e, _ = rig.send(messages.setpoint_msg(stamp(i), q[i], qd[i], qdd[i]), reactions=False)
        close(np.array(e.effort), ref[i])
    assert np.abs(ref[:, 1] - efforts(MODEL, q, qd, qdd)[:, 1]).min() > 1.0  # the springs changed servo 2's
