#!/usr/bin/env python3
"""Per-sample cost of the kinematics node's callback, and what it is made of.

Builds a KinematicsNode on a private rclpy context with one subscriber on each
output (so publishing serializes and delivers, as in use) and prints the best of
several repetitions (the least disturbed by the machine) of:

* the whole set-point callback and the whole measured-state callback as the
  node runs them (raw subscriptions: the CDR bytes the generator and hardware_sim
  publish, read by messages.RawReader) and as they ran before (the bytes
  deserialized into a message by rclpy, then the message callback), then the
  parts: deserializing, reading the bytes, the admission, the stamp rule, the callback-cost ring, the compiled
  kinematics, building the two output messages, publishing each; for the
  measured states reading them and the acceleration estimate;
* one marker message at trail_length 200 (the default) and 1000 (built and published
  at marker_rate);
* a loopback: a set-point published by another node of the process, taken by
  the executor, computed and published, per sample.

    tools/isolated .venv/bin/python bench/bench_kinematics_node.py [--repeat N]
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rclpy.parameter import Parameter  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2  # noqa: E402
from visualization_msgs.msg import MarkerArray  # noqa: E402

from _node_rig import NodeRig, input_rows, require_isolation  # noqa: E402
from _timing import best_time  # noqa: E402
from handarm_ros.core import load_motion  # noqa: E402
from handarm_ros.core.estimation import AccelerationEstimator  # noqa: E402
from handarm_ros.core.kinematics import kinematics  # noqa: E402
from handarm_ros.core.model import CONTROL_NAMES  # noqa: E402
from handarm_ros.nodes import messages  # noqa: E402
from handarm_ros.nodes.qos import JOINT_STATES, MARKERS, POINT_STATES  # noqa: E402
from handarm_ros.nodes.kinematics import KinematicsNode  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    if not require_isolation():
        return 2
    rig = NodeRig(lambda ctx: KinematicsNode(context=ctx, parameter_overrides=[Parameter("marker_rate", value=0.0)]),
                  ((JointState, JOINT_STATES), (PointCloud2, POINT_STATES),
                   (MarkerArray, MARKERS)))
    node, got = rig.node, rig.got
    if not rig.discover((node.joint_states_pub, node.point_states_pub, node.markers_pub)):
        return 1

    q, qd, qdd = (x[0] for x in load_motion().evaluate(np.array([0.3])))
    st = messages.ns_to_stamp(10**9)
    sp = messages.setpoint_msg(st, q, qd, qdd)
    r = args.repeat
    us = 1e6

    def drain():
        got.clear()

    rows = []
    blob = messages.SetpointOut().fill(st, q, qd, qdd)  # what the generator publishes
    inp = node.input
    rows.append(("set-point callback, whole, bytes in", best_time(lambda: inp._on_setpoint_raw(blob), r)))
    drain()
    rows.append(("  (before: deserialized by rclpy, then the message callback)", best_time(
        lambda: inp._on_setpoint(deserialize_message(blob, JointTrajectory)), r)))
    drain()
    rows.append(("  (deserialize_message alone)", best_time(lambda: deserialize_message(blob, JointTrajectory), r)))
    reader = inp._sp_reader
    rows.append(("  read the bytes: RawReader.take + the stamp", best_time(
        lambda: (reader.take(blob), reader.stamp(blob)), r)))
    rows += input_rows(node, sp, st, r)
    order, out = inp._order, np.zeros((3, 13))  # for the measured state's admission below
    rows.append(("  SampleKinematics.of_arrays: the node's one compiled call",
                 best_time(lambda: node.sample.of_arrays(q, qd, qdd), r)))
    rows.append(("  (instead: kinematics() (1 sample), no gather)",
                 best_time(lambda: kinematics(node.model, q, qd, qdd), r)))
    k = kinematics(node.model, q, qd, qdd)
    tree = node._tree
    cloud = np.concatenate([k.p[0], k.v[0], k.a[0]], axis=1)
    rows.append(("  (instead: joint_state_msg, a new message, 45 joints)",
                 best_time(lambda: messages.joint_state_msg(st, node.joint_names, k.jq[0, tree], k.jqd[0, tree]), r)))
    rows.append(("  (instead: cloud_msg, a new message, 115 x 9)",
                 best_time(lambda: messages.cloud_msg(st, "world", node._fields, cloud), r)))
    rows.append(("  joint_states filled (the node's: serialized once, 45 x 2)",
                 best_time(lambda: node._joint_states_out.fill_rows(st, node.sample.joints), r)))
    rows.append(("  point_states filled (the node's: serialized once, 115 x 9)",
                 best_time(lambda: node._cloud_out.fill(st, cloud, "world"), r)))
    js = messages.joint_state_msg(st, node.joint_names, k.jq[0, tree], k.jqd[0, tree])
    pc = messages.cloud_msg(st, "world", node._fields, cloud)
    rows.append(("  (publish joint_states as a message object)",
                 best_time(lambda: node.joint_states_pub.publish(js), r)))
    drain()
    rows.append(("  (publish point_states as a message object)",
                 best_time(lambda: node.point_states_pub.publish(pc), r)))
    drain()
    jsb = node._joint_states_out.fill(st, k.jq[0, tree], k.jqd[0, tree])
    pcb = node._cloud_out.fill(st, cloud, "world")
    rows.append(("  publish joint_states (the node's: bytes)",
                 best_time(lambda: node.joint_states_pub.publish(jsb), r)))
    drain()
    rows.append(("  publish point_states (the node's: bytes)",
                 best_time(lambda: node.point_states_pub.publish(pcb), r)))
    drain()

    # Measured states: stamps must increase, one per call.
    node.set_parameters([Parameter("source", value="measured")])
    ms = messages.joint_state_msg(st, CONTROL_NAMES, q, qd, np.zeros(13))
    measured = rig.measured_state(st, q, qd)

    rows.append(("measured-state callback, whole, bytes in", best_time(measured, r)))
    drain()
    rows.append(("  (before: deserialized, then the message callback)",
                 best_time(rig.measured_state(st, q, qd, raw=False), r)))
    drain()
    no_qdd = np.zeros(13)
    rows.append(("  read + admission: SampleLimits.gather (the node's path)", best_time(
        lambda: node.input.limits.gather(ms.position, ms.velocity, no_qdd, order, out), r)))
    rows.append(("  (instead: read_joint_state, then the checks in Python)", best_time(
        lambda: messages.read_joint_state(ms, CONTROL_NAMES, ("position", "velocity")), r)))
    est = AccelerationEstimator(13, node.input.estimator.cutoff_hz, node.input.estimator.max_gap)
    tick = [0]

    def estimate():
        tick[0] += 1
        est.update(tick[0] * 1e-3, qd)

    rows.append(("  acceleration estimate: AccelerationEstimator.update", best_time(estimate, r)))
    assert node.refusals.total() == 0, node.refusals.last

    for length in (200, 1000):  # the default, and more
        node.set_parameters([Parameter("trail_length", value=length)])
        for _ in range(length):
            measured()
        rows.append((f"marker message, 5 x {length} + 115 points: build", best_time(node.markers, r)))
        ma = node.markers()
        rows.append(("  publish", best_time(lambda ma=ma: node.markers_pub.publish(ma), r)))
        drain()

    # Loopback through the executor: publish, take, deserialize, compute, publish.
    node.set_parameters([Parameter("source", value="setpoint")])
    rows.append(("loopback per sample (publish + executor + callback)", best_time(rig.loopback(blob), r)))
    assert node.refusals.total() == 0, node.refusals.last

    print(f"kinematics node, per sample, best of {r} (us); python {sys.version.split()[0]}, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    for name, t in rows:
        print(f"  {name:<72s} {t * us:8.1f}")
    whole = rows[0][1]
    print(f"  -> set-point callback alone would sustain {1 / whole:,.0f} samples/s on one core")
    rig.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
