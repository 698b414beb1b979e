"""What the per-node benchmarks share: a node under test on a private rclpy context, a sink node
subscribed to its outputs (so publishing serializes and delivers, as in use) and publishing its
set-points, one executor for both, and the timed pieces built on them."""
from __future__ import annotations

import os
import sys
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.nodes import messages
from handarm_ros.nodes.qos import SETPOINT, STREAM

from _timing import best_time


def require_isolation() -> bool:
    if os.environ.get("HANDARM_NET_ISOLATED") != "1":
        print("run it inside tools/isolated", file=sys.stderr)
        return False
    return True


def input_rows(node, sp, st, r):
    """The timed pieces of a motion node's set-point input (nodes/inputs.py) after the bytes are read: the
    admission on the reader's views, against a message's fields and against the Python checks of before,
    the stamp rule and the cost ring. ``sp`` a set-point message, ``st`` its stamp, ``r`` repeats."""
    inp = node.input
    reader = inp._sp_reader
    pt, order, out = sp.points[0], inp._order, np.zeros((3, 13))
    p, v, a = reader.views
    gate, ns = inp.gate, messages.stamp_to_ns(st)
    return [
        ("  admission: SampleLimits.gather on the reader's views (the node's path)", best_time(
            lambda: inp.limits.gather(p, v, a, order, out), r)),
        ("  (gather on a message's array.array fields)", best_time(
            lambda: inp.limits.gather(pt.positions, pt.velocities, pt.accelerations, order, out), r)),
        ("  (instead: read_setpoint, then the checks in Python)", best_time(lambda: messages.read_setpoint(sp), r)),
        ("  stamp rule: the clock read + StampGate.check", best_time(lambda: gate.check(ns, inp._now_ns()), r)),
        ("  callback-cost ring: CallbackCost.add", best_time(lambda: inp.cost.add(20_000), r)),
    ]


class NodeRig:
    """``make_node(context)`` builds the node under test; ``outputs`` are (type, topic) pairs the sink
    subscribes to. ``got`` collects what arrives (clear it after timing a publication)."""

    def __init__(self, make_node, outputs):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = make_node(self.ctx)
        self.sink = rclpy.create_node("bench_sink", context=self.ctx)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(self.sink)
        self.got: list = []
        self.subs = [self.sink.create_subscription(typ, topic, self.got.append, 10) for typ, topic in outputs]
        self.pub = self.sink.create_publisher(JointTrajectory, SETPOINT, STREAM)
        self.state_ns: int | None = None  # the stamp of the last measured state fed

    def discover(self, node_publishers, timeout: float = 10.0) -> bool:
        """Spin until every one of the node's publishers and the set-point publisher are matched."""
        deadline = time.monotonic() + timeout
        while not (all(p.get_subscription_count() for p in node_publishers) and self.pub.get_subscription_count()):
            self.ex.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                print("discovery did not complete", file=sys.stderr)
                return False
        return True

    def measured_state(self, stamp, q, qd, raw=True):
        """A callable feeding the node's measured-state callback one sample, each 1 ms after the last
        (the estimator needs increasing stamps): as the node takes it, the CDR bytes hardware_sim
        publishes (raw), or (raw=False) as before, those bytes deserialized and the message callback."""
        out = messages.JointStateOut(CONTROL_NAMES)
        zeros = [0.0] * len(CONTROL_NAMES)
        if self.state_ns is None:  # one time line for every feeder of the rig
            self.state_ns = messages.stamp_to_ns(stamp)
        inp = self.node.input

        def feed():
            self.state_ns += 1_000_000
            inp._on_state_raw(out.fill_ns(self.state_ns, q, qd, zeros))

        def feed_msg():
            self.state_ns += 1_000_000
            inp._on_state(deserialize_message(out.fill_ns(self.state_ns, q, qd, zeros), JointState))

        return feed if raw else feed_msg

    def loopback(self, setpoint):
        """A callable publishing one set-point (a message or its bytes) and spinning until the node has
        computed it."""
        while not self.pub.get_subscription_count():
            self.ex.spin_once(timeout_sec=0.01)

        def loop():
            n = self.node.samples
            self.pub.publish(setpoint)
            while self.node.samples == n:
                self.ex.spin_once(timeout_sec=1.0)
            self.got.clear()

        return loop

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()
        self.sink.destroy_node()
        self.ctx.try_shutdown()
