#!/usr/bin/env python3
"""What ROS 2 itself costs per message, apart from any node's work: rmw_fastrtps (the middleware of
these wheels) moving the project's own messages inside one process, as bringup runs the four nodes.

    tools/isolated .venv/bin/python bench/bench_transport.py [--rate 1000] [--seconds 3]

For each message (handarm/setpoint, handarm/actuator_states, joint_states of 45 joints), its serialized
bytes are published at ``rate`` by a timer of one node, to 0, 1 and 3 subscriptions of another node in
the same process, on rclpy's EventsExecutor; the subscriptions take the bytes (raw) and do nothing with
them. Printed per message: the process's CPU time (every thread: the executor's and the middleware's)
per tick of the publishing timer alone, what publishing adds with 0, 1 and 3 subscriptions and, from
the differences, per delivery; the messages received per second; and
what turning the bytes into a Python message costs (rclpy.serialization.deserialize_message), which a
subscription without ``raw`` pays on top of the delivery.

The load average at the start is printed: the figures depend on what else the machine runs.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _node_rig import require_isolation  # noqa: E402
from _timing import best_time  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args(argv)
    if not require_isolation():
        return 2
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.serialization import deserialize_message
    from rclpy.task import Future
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from handarm_ros.core import load_model
    from handarm_ros.core.model import CONTROL_NAMES
    from handarm_ros.nodes.messages import JointStateOut, SetpointOut
    from handarm_ros.nodes.qos import STREAM

    print(f"transport benchmark: rmw {os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)')}, "
          f"{args.rate:.0f} Hz, {args.seconds:.0f} s per case; load average at start: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    joints = [j.name for j in load_model().tree_joints]  # kinematics' joint_states
    n13 = len(CONTROL_NAMES)
    z = np.zeros(n13)
    cases = [
        ("handarm/setpoint", JointTrajectory, SetpointOut().fill_ns(1, z, z, z)),
        ("handarm/actuator_states", JointState, JointStateOut(CONTROL_NAMES).fill_ns(1, z, z, z)),
    ]
    zj = np.zeros(len(joints))
    cases.append((f"joint_states ({len(joints)} joints)", JointState,
                  JointStateOut(joints, ("position", "velocity")).fill_ns(1, zj, zj)))

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        for title, typ, blob in cases:
            cpu = {}
            rate = {}
            for k in (-1, 0, 1, 3):  # -1: the timer alone, no publication
                pub_node = rclpy.create_node("bench_transport_pub", context=ctx)
                sub_node = rclpy.create_node("bench_transport_sub", context=ctx)
                pub = pub_node.create_publisher(typ, "bench_transport", STREAM)
                got = [0]

                def take(_m: bytes, got: list[int] = got) -> None:
                    got[0] += 1

                subs = [sub_node.create_subscription(typ, "bench_transport", take, STREAM, raw=True)
                        for _ in range(max(k, 0))]
                ex = EventsExecutor(context=ctx)
                ex.add_node(pub_node)
                ex.add_node(sub_node)
                deadline = time.monotonic() + 10.0
                while pub.get_subscription_count() < k and time.monotonic() < deadline:
                    ex.spin_once(timeout_sec=0.01)
                sent = [0]

                def send(pub=pub, blob=blob, sent=sent, k=k) -> None:
                    if k >= 0:
                        pub.publish(blob)
                    sent[0] += 1

                pub_node.create_timer(1.0 / args.rate, send)
                done = Future()
                stop = pub_node.create_timer(args.seconds, lambda done=done: done.set_result(True))
                c0, g0, s0 = time.process_time(), got[0], sent[0]
                ex.spin_until_future_complete(done, timeout_sec=args.seconds + 5.0)
                c, n_sent, n_got = time.process_time() - c0, sent[0] - s0, got[0] - g0
                pub_node.destroy_timer(stop)
                cpu[k] = c / max(n_sent, 1)
                rate[k] = n_got / args.seconds / max(k, 1)
                ex.shutdown()
                for s in subs:
                    sub_node.destroy_subscription(s)
                sub_node.destroy_node()
                pub_node.destroy_node()
            deliver = (cpu[3] - cpu[0]) / 3
            py = best_time(lambda blob=blob, typ=typ: deserialize_message(blob, typ), 5)
            print(f"{title} ({len(blob)} bytes): CPU per timer tick alone {cpu[-1] * 1e6:.0f} us; publishing "
                  f"to 0 / 1 / 3 subscriptions +{(cpu[0] - cpu[-1]) * 1e6:.0f} / +{(cpu[1] - cpu[-1]) * 1e6:.0f} / "
                  f"+{(cpu[3] - cpu[-1]) * 1e6:.0f} us, per delivery ~{deliver * 1e6:.0f} us; "
                  f"received {rate[1]:.0f} / {rate[3]:.0f} per s per subscription; "
                  f"as a Python message +{py * 1e6:.0f} us per subscription")
    finally:
        ctx.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
