#!/usr/bin/env python3
"""What /diagnostics costs inside a 1 kHz node: inverse_dynamics (14 statuses, after a set-point) and
hardware_sim (14, active), each with a subscriber to /diagnostics in the same process.

    tools/isolated .venv/bin/python bench/bench_diagnostics.py

Per node, the best time per call of:
* headlines (hardware_sim): its look for a change, 20 times a second inside a tick: the statuses'
  levels and messages alone;
* collect: the statuses collected and compared with the last publication, nothing changed (what
  Diagnostics.changed() does: inverse_dynamics' look, when an actuator's exceedances change;
  hardware_sim's when its headlines moved);
* eager build: every status built as DiagnosticStatus with its KeyValues (what a look cost when the
  statuses were built as messages);
* publish all: every status in one array (build, serialize, publish), as the periodic array was sent;
* a tick's slice: what each of the period's ticks sends now (Diagnostics._tick: the statuses collected,
  the next ceil(14 / 10) of them built and published);
* publish one: an on-change array of one status;
* receive all / receive one: deserializing those arrays, what each subscriber pays.
"""
from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _node_rig import require_isolation  # noqa: E402
from _timing import best_time  # noqa: E402


def main() -> int:
    if not require_isolation():
        return 2
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.parameter import Parameter
    from rclpy.serialization import deserialize_message, serialize_message

    from handarm_ros.core import load_motion
    from handarm_ros.nodes.hardware_sim import HardwareSimNode
    from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode
    from handarm_ros.nodes.messages import ns_to_stamp
    from handarm_ros.nodes.qos import DIAGNOSTICS, DIAGNOSTICS_TOPIC

    print(f"diagnostics benchmark: load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    idyn = InverseDynamicsNode(context=ctx)
    hw = HardwareSimNode(context=ctx, parameter_overrides=[Parameter("rate", value=1000.0)])
    sink = rclpy.create_node("bench_diag_sink", context=ctx)
    sink.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, lambda m: None, DIAGNOSTICS)
    try:
        # a sample through inverse_dynamics' own path, so that its statuses carry loads, not "no input yet"
        now = idyn.get_clock().now().nanoseconds
        motion = load_motion()
        q, qd, qdd = (np.ascontiguousarray(x[0]) for x in motion.evaluate(np.array([0.598])))  # servo 2 over
        idyn.input._accept(ns_to_stamp(now), now, q, qd, qdd, None, 0)
        assert idyn.samples == 1
        for name, node in (("inverse_dynamics", idyn), ("hardware_sim", hw)):
            d = node.diagnostics
            sts = d._collect()
            d.publish(sts)
            last = d._last

            def look(d=d, last=last):
                return [s for s in d._collect() if last.get(s.name) != s.key]

            def eager(d=d):
                return [s.to_msg() for s in d._collect()]

            one = [sts[1]]
            blob_all = serialize_message(DiagnosticArray(status=[s.to_msg() for s in sts]))
            blob_one = serialize_message(DiagnosticArray(status=[s.to_msg() for s in one]))
            rows = {"headlines": best_time(node._headlines, 7)} if name == "hardware_sim" else {}
            rows.update({
                "collect": best_time(look, 7),
                "eager build": best_time(eager, 7),
                "publish all": best_time(lambda d=d: d.publish(), 7),
                "a tick's slice": best_time(lambda d=d: (setattr(d, "_cursor", 0), d._tick()), 7),
                "publish one": best_time(lambda d=d, one=one: d._send(one), 7),
                "receive all": best_time(lambda b=blob_all: deserialize_message(b, DiagnosticArray), 7),
                "receive one": best_time(lambda b=blob_one: deserialize_message(b, DiagnosticArray), 7),
            })
            print(f"{name} ({len(sts)} statuses): " + "  ".join(f"{k} {v * 1e6:.0f} us" for k, v in rows.items()))
    finally:
        for n in (sink, hw, idyn):
            n.destroy_node()
        ctx.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
