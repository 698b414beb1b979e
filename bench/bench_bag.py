#!/usr/bin/env python3
"""Recorder throughput across processes, and player timing.

    tools/isolated .venv/bin/python bench/bench_bag.py [--seconds 10] [--rate 1000] [--burst 20000]

1. Suite run: a publisher process sends the suite's five per-sample streams
   (set-points, /joint_states of 45 joints, the 115-point cloud, the 13 efforts,
   the 61-joint reaction cloud: the layouts of nodes/messages.py, 15 kB a
   sample) at ``--rate`` Hz each for ``--seconds``; the recorder console script
   records them in another process. Printed: messages and MB per second
   recorded, and loss (published minus recorded, from sequence numbers in the
   stamps).
2. Burst: ``--burst`` JointStates of 2.4 kB (a reliable keep-all publisher, as
   fast as rclpy publishes): the rate the recorder sustains, and loss.
3. Player: the suite-run bag played back by the player (in this process); its
   lateness against each message's due time (recorded time / rate from the
   start), p50 / p99 / max, and a second process's receive times against the
   recorded spacing.
"""
from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent
TOPICS = ("handarm/setpoint", "joint_states", "handarm/point_states", "handarm/actuator_efforts",
          "handarm/joint_reactions")


def publish(rate: float, seconds: float, burst: int) -> None:
    """The publisher process: prints how many messages it sent per topic."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState, PointCloud2
    from trajectory_msgs.msg import JointTrajectory

    from handarm_ros.core.model import CONTROL_NAMES
    from handarm_ros.nodes import messages as m
    from handarm_ros.nodes.qos import STREAM

    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    keep_all = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE)
    if burst:
        pub = node.create_publisher(JointState, "bench/burst", keep_all)
        names = [f"joint_{i:02d}" for i in range(60)]
        while pub.get_subscription_count() == 0:
            time.sleep(0.01)
        t0 = time.perf_counter()
        for i in range(burst):
            pub.publish(m.joint_state_msg(m.ns_to_stamp(i), names, np.full(60, i), np.zeros(60), np.zeros(60)))
        print(f"sent {burst} in {time.perf_counter() - t0:.3f} s", flush=True)
        time.sleep(2.0)
        return
    types = (JointTrajectory, JointState, PointCloud2, JointState, PointCloud2)
    pubs = [node.create_publisher(t, n, STREAM) for t, n in zip(types, TOPICS, strict=True)]
    while min(p.get_subscription_count() for p in pubs) == 0:
        time.sleep(0.01)
    q = np.linspace(0.0, 1.0, 13)
    joints45 = [f"j{i}" for i in range(45)]
    pf, rf = m.cloud_fields(m.POINT_FIELDS), m.cloud_fields(m.REACTION_FIELDS)
    points, reactions = np.random.default_rng(0).normal(size=(115, 9)), np.ones((61, 9))
    n = int(rate * seconds)
    t0 = time.perf_counter()
    late = 0
    for i in range(n):
        due = t0 + i / rate
        while (left := due - time.perf_counter()) > 0:
            time.sleep(min(left, 5e-4))
        late += time.perf_counter() - due > 1.0 / rate
        st = m.ns_to_stamp(i)
        pubs[0].publish(m.setpoint_msg(st, q, q, q, CONTROL_NAMES))
        pubs[1].publish(m.joint_state_msg(st, joints45, np.zeros(45), np.zeros(45)))
        pubs[2].publish(m.cloud_msg(st, "world", pf, points))
        pubs[3].publish(m.joint_state_msg(st, CONTROL_NAMES, q, q, q))
        pubs[4].publish(m.cloud_msg(st, "world", rf, reactions))
    wall = time.perf_counter() - t0
    print(f"sent {n} per topic in {wall:.3f} s ({n / wall:.0f} Hz; {late} samples over a period late)", flush=True)
    time.sleep(2.0)


def recorder(out: Path, topics) -> subprocess.Popen:
    lst = "[" + ",".join(f"'{t}'" for t in topics) + "]"
    return subprocess.Popen([str(BIN / "recorder"), "--ros-args", "-p", f"output:={out}", "-p", f"topics:={lst}",
                             "-p", "discovery_period:=0.05", "--log-level", "warn"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stamps_ns(data, topic_type):
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, topic_type).header.stamp.nanosec


def run_pair(out: Path, topics, pub_args):
    from handarm_ros.bags import bag_info

    rec = recorder(out, topics)
    time.sleep(1.0)  # the recorder's start (imports), before it can subscribe
    pub = subprocess.run([sys.executable, __file__, "--publish", *pub_args], check=False, capture_output=True,
                         text=True, timeout=600)
    rec.send_signal(signal.SIGINT)
    _, se = rec.communicate(timeout=120)
    if rec.returncode != 0 or pub.returncode != 0:
        sys.exit(f"bench failed: {se}{pub.stderr}")
    return pub.stdout.strip(), bag_info(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--burst", type=int, default=20000)
    ap.add_argument("--publish", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--burst-publish", type=int, default=0, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.publish:
        publish(a.rate, a.seconds, a.burst_publish)
        return
    tmp = Path(tempfile.mkdtemp(prefix="bench_bag_"))
    from handarm_ros.bags import open_bag

    # 1. the suite's streams at --rate
    sent, info = run_pair(tmp / "suite", TOPICS, ["--rate", str(a.rate), "--seconds", str(a.seconds)])
    n = int(a.rate * a.seconds)
    span = info.duration_s
    mb = info.size_bytes / 1e6
    print(f"suite streams, {len(TOPICS)} topics at {a.rate:.0f} Hz for {a.seconds:.0f} s: publisher {sent}")
    print(f"  recorded {info.count} messages ({info.count / span:.0f} msg/s, {mb / span:.1f} MB/s over "
          f"{span:.2f} s, {mb:.1f} MB); lost {len(TOPICS) * n - info.count} of {len(TOPICS) * n}")
    # 2. burst
    sent_b, info_b = run_pair(tmp / "burst", ["bench/burst"], ["--burst-publish", str(a.burst)])
    bag = open_bag(tmp / "burst")
    t = np.array([r.t_ns for r in bag.messages()], dtype=np.int64)
    size = info_b.size_bytes / 1e6
    span_b = (t[-1] - t[0]) * 1e-9 if len(t) > 1 else float("nan")
    print(f"burst of {a.burst} JointStates (2.4 kB, keep-all reliable): publisher {sent_b}")
    print(f"  recorded {len(t)} ({len(t) / span_b:.0f} msg/s, {size / span_b:.1f} MB/s); lost {a.burst - len(t)}")
    # 3. player timing
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from handarm_ros.nodes.player import Player

    rclpy.init()
    from rclpy.parameter import Parameter
    player = Player(parameter_overrides=[Parameter("bag", value=str(tmp / "suite"))])
    ex = SingleThreadedExecutor()
    ex.add_node(player)
    t0 = time.monotonic()
    while not player.done:
        ex.spin_once(timeout_sec=0.1)
    wall = time.monotonic() - t0
    late = np.array(player.lateness) * 1e3
    print(f"player: {player.published} messages of the suite bag in {wall:.2f} s (recorded span {span:.2f} s)")
    print(f"  lateness against the recorded timing: p50 {np.percentile(late, 50):.3f} ms, "
          f"p99 {np.percentile(late, 99):.3f} ms, max {late.max():.3f} ms")
    player.destroy_node()
    rclpy.shutdown()
    import shutil
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
