#!/usr/bin/env python3
"""Per-tick cost of the trajectory_generator node's timer callback, and what it is made of.

Builds a TrajectoryGeneratorNode (scenario looping, so every tick samples a moving motion) on a
private rclpy context with one subscriber on handarm/setpoint (so publishing serializes and
delivers, as in use) and prints the best of several repetitions (the least disturbed by the
machine) of the whole tick and of its parts: the ROS clock, the playback sample, filling the
serialized set-point, publishing it.

    tools/isolated .venv/bin/python bench/bench_generator_node.py [--repeat N]
"""
from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rclpy.parameter import Parameter  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from _node_rig import NodeRig, require_isolation  # noqa: E402
from _timing import best_time  # noqa: E402
from handarm_ros.core.playback import PLAYING  # noqa: E402
from handarm_ros.nodes.qos import SETPOINT  # noqa: E402
from handarm_ros.nodes.trajectory_generator import TrajectoryGeneratorNode  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    if not require_isolation():
        return 2
    # rate 1 Hz: the node's own timer stays out of the way; the benchmark calls the tick itself
    rig = NodeRig(lambda ctx: TrajectoryGeneratorNode(context=ctx, parameter_overrides=[
        Parameter("rate", value=1.0), Parameter("loop", value="repeat")]), ((JointTrajectory, SETPOINT),))
    node = rig.node
    if not rig.discover((node._pub,)):
        return 1
    r = args.repeat
    node._tick()  # the first tick starts the scenario
    ns = node.get_clock().now().nanoseconds
    assert node.playback.state(ns) == PLAYING
    now = node.get_clock().now()
    q, qd, qdd = node.playback.sample(ns)
    out = node._setpoint_out
    blob = out.fill(now.to_msg(), q, qd, qdd)

    def drained(fn):
        def run():
            fn()
            rig.got.clear()
        return run

    rows = [
        ("tick, whole (playing)", best_time(drained(node._tick), r)),
        ("  clock.now() + to_msg()", best_time(lambda: node.get_clock().now().to_msg(), r)),
        ("  playback.sample (13 laws)", best_time(lambda: node.playback.sample(ns), r)),
        ("  fill the set-point (serialized)", best_time(lambda: out.fill(now.to_msg(), q, qd, qdd), r)),
        ("  publish (bytes)", best_time(drained(lambda: node._pub.publish(blob)), r)),
    ]
    load = os.getloadavg()[0]
    print(f"trajectory_generator node, per tick, best of {r} (us); python {sys.version.split()[0]}, "
          f"{os.cpu_count()} cores, load average {load:.2f}")
    for name, t in rows:
        print(f"  {name:<56s} {t * 1e6:8.1f}")
    rig.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
