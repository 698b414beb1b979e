#!/usr/bin/env python3
"""Per-sample cost of the inverse_dynamics node's callback, and what it is made of.

Builds an InverseDynamicsNode on a private rclpy context with one subscriber on each output (so
publishing serializes and delivers, as in use) and prints the best of several repetitions (the least
disturbed by the machine) of:

* the whole set-point callback as the node runs it (raw subscription: the CDR bytes the generator
  publishes, read by messages.RawReader), and as it ran before (the bytes deserialized into a message
  by rclpy, then the message callback), with and without the reaction cloud, with tip wrenches and a
  payload, and the measured-state callback both ways; then the parts: deserializing, reading the
  bytes, the stamp (messages.Stamp or a Time), the input's admission, the stamp rule, the
  callback-cost ring, the one compiled call (core.stream.SampleDynamics), the actuator check,
  filling and publishing the two messages;
* for comparison, what the plain fast-path wrappers would cost per sample for the same outputs
  (kinematics() for the joint points + inverse_dynamics() with Loads);
* the distribution (p50, p99, max) of the whole callback over 5000 samples of the thesis scenario;
* a loopback: a set-point published by another node of the process, taken by the executor, computed
  and published, per sample.

    tools/isolated .venv/bin/python bench/bench_inverse_dynamics_node.py [--repeat N]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from geometry_msgs.msg import WrenchStamped  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from std_msgs.msg import Header  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402
from builtin_interfaces.msg import Time  # noqa: E402

from _node_rig import NodeRig, input_rows, require_isolation  # noqa: E402
from _timing import best_time  # noqa: E402
from handarm_ros.core import load_motion  # noqa: E402
from handarm_ros.core.dynamics import inverse_dynamics  # noqa: E402
from handarm_ros.core.kinematics import kinematics  # noqa: E402
from handarm_ros.nodes import messages  # noqa: E402
from handarm_ros.nodes.qos import ACTUATOR_EFFORTS, JOINT_REACTIONS  # noqa: E402
from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    if not require_isolation():
        return 2
    rig = NodeRig(lambda ctx: InverseDynamicsNode(context=ctx),
                  ((JointState, ACTUATOR_EFFORTS), (PointCloud2, JOINT_REACTIONS)))
    node, got = rig.node, rig.got
    if not rig.discover((node.efforts_pub, node.reactions_pub)):
        return 1

    motion = load_motion()
    q, qd, qdd = (x[0] for x in motion.evaluate(np.array([0.3])))
    st = messages.ns_to_stamp(10**9)
    sp = messages.setpoint_msg(st, q, qd, qdd)
    r = args.repeat
    us = 1e6
    rows = []
    dyn = node.dynamics

    blob = messages.SetpointOut().fill(st, q, qd, qdd)  # what the generator publishes
    inp = node.input
    rows.append(("set-point callback, whole (efforts + reactions), bytes in", best_time(
        lambda: inp._on_setpoint_raw(blob), r)))
    got.clear()
    rows.append(("  (before: deserialized by rclpy, then the message callback)", best_time(
        lambda: inp._on_setpoint(deserialize_message(blob, JointTrajectory)), r)))
    got.clear()
    rows.append(("  (deserialize_message alone)", best_time(lambda: deserialize_message(blob, JointTrajectory), r)))
    reader = inp._sp_reader
    rows.append(("  read the bytes: RawReader.take", best_time(lambda: reader.take(blob), r)))
    rows.append(("  the stamp from the bytes (messages.Stamp)", best_time(lambda: reader.stamp(blob), r)))
    rows.append(("  (instead: a builtin_interfaces Time)", best_time(lambda: Time(sec=1, nanosec=2), r)))
    rows += input_rows(node, sp, st, r)
    rows.append(("  SampleDynamics.of_arrays: the one compiled call", best_time(lambda: dyn.of_arrays(q, qd, qdd), r)))
    rows.append(("  ActuatorLoad.of_arrays (13 ratings, 8 envelopes)", best_time(lambda: node.load.of_arrays(
        dyn.efforts, qd), r)))
    m = node._efforts_out.fill(st, q, qd, dyn.efforts)
    c = node._cloud_out.fill(st, dyn.cloud)
    rows.append(("  fill efforts message (serialized, 13 x 3)",
                 best_time(lambda: node._efforts_out.fill(st, q, qd, dyn.efforts), r)))
    rows.append(("  fill reactions cloud (serialized, 61 x 9)",
                 best_time(lambda: node._cloud_out.fill(st, dyn.cloud), r)))
    rows.append(("  publish efforts (bytes)", best_time(lambda: node.efforts_pub.publish(m), r)))
    got.clear()
    rows.append(("  publish reactions (bytes)", best_time(lambda: node.reactions_pub.publish(c), r)))
    got.clear()

    def two_wrappers():
        kinematics(node.model, q, qd, qdd)
        inverse_dynamics(node.model, q, qd, qdd, dyn.loads)

    rows.append(("  (instead: kinematics() + inverse_dynamics(Loads))", best_time(two_wrappers, r)))

    node.set_parameters([Parameter("publish_reactions", value=False)])
    rows.append(("set-point callback, efforts only, bytes in", best_time(lambda: inp._on_setpoint_raw(blob), r)))
    got.clear()
    rows.append(("  (before: deserialized, then the message callback)", best_time(
        lambda: inp._on_setpoint(deserialize_message(blob, JointTrajectory)), r)))
    got.clear()
    node.set_parameters([Parameter("publish_reactions", value=True)])

    w = WrenchStamped(header=Header(frame_id="world"))
    w.wrench.force.z = 5.0
    node._on_wrench(2, w)
    node.set_parameters_atomically([Parameter("payload.mass", value=0.2),
                                    Parameter("payload.com", value=[0.05, 0.0, -0.03])])
    rows.append(("set-point callback, tip wrench + payload, bytes in", best_time(lambda: inp._on_setpoint_raw(blob),
                                                                                r)))
    got.clear()
    rows.append(("  tip wrench message (check + new loads)", best_time(lambda: node._on_wrench(2, w), r)))

    node.set_parameters([Parameter("source", value="measured")])
    measured = rig.measured_state(st, q, qd)

    rows.append(("measured-state callback, whole (with the estimator), bytes in", best_time(measured, r)))
    got.clear()
    rows.append(("  (before: deserialized, then the message callback)",
                 best_time(rig.measured_state(st, q, qd, raw=False), r)))
    got.clear()
    assert node.refusals.total() == 0, node.refusals.last

    # Distribution over the thesis scenario at 1 kHz, whole callback (perf_counter around it).
    node.set_parameters([Parameter("source", value="setpoint")])
    t = motion.sample_times(1e-3)
    Q, QD, QDD = motion.evaluate(t)
    sp_out = messages.SetpointOut()
    msgs = [sp_out.fill_ns(2 * 10**9 + 10**6 * i, Q[i], QD[i], QDD[i]) for i in range(len(t))]
    times = []
    for _ in range(6):
        for msg in msgs:
            t0 = time.perf_counter_ns()
            node.input._on_setpoint_raw(msg)
            times.append(time.perf_counter_ns() - t0)
        node.input.restart()
        got.clear()
    times = np.array(times[:5000]) * 1e-3
    assert node.refusals.total() == 0, node.refusals.last

    loop = rig.loopback(blob)
    node.input.restart()
    rows.append(("loopback per sample (publish + executor + callback)", best_time(loop, r)))
    assert node.refusals.total() == 0, node.refusals.last

    print(f"inverse_dynamics node, per sample, best of {r} (us); python {sys.version.split()[0]}, "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    for name, tt in rows:
        print(f"  {name:<72s} {tt * us:8.1f}")
    print(f"  whole set-point callback (bytes in) over {len(times)} scenario samples: "
          f"p50 {np.percentile(times, 50):.1f}, "
          f"p99 {np.percentile(times, 99):.1f}, max {times.max():.1f}")
    whole = rows[0][1]
    print(f"  -> the set-point callback alone would sustain {1 / whole:,.0f} samples/s on one core")
    rig.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
