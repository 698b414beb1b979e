"""The fuzz suite's fuzzing for longer: random messages (test/_fuzz.py) until every node of the suite
has been sent ``--messages`` of them (default 100,000), then the same checks as the suite (no node
died, nothing non-finite or out of range published, normal output again within 1 s), and a report of
what was tried and what each node did with it.

    tools/isolated .venv/bin/python bench/fuzz_nodes.py [--messages 100000] [--seed 0]

Progress every 10 s on stderr; memory bounded (the collectors are emptied after each check)."""
from __future__ import annotations

import argparse
import math
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from hypothesis import HealthCheck, Phase, given, seed, settings  # noqa: E402

# which nodes each kind of message reaches
REACHES = {"setpoint": ("kinematics", "hardware_sim"), "states": ("inverse_dynamics", "vibration_monitor"),
           "command": ("hardware_sim",), "goal": ("trajectory_generator",),
           "alt_setpoint": ("/alt/inverse_dynamics",), "alt_states": ("/alt/kinematics",),
           **{f"wrench{d}": ("inverse_dynamics",) for d in range(1, 6)}}


def _traits(msg) -> list[str]:
    """What a message had that a node must survive, for the report."""
    out = []
    values = []
    for f in ("position", "velocity", "effort"):
        values += list(getattr(msg, f, []) or [])
    for p in getattr(msg, "points", []) or []:
        values += list(p.positions) + list(p.velocities) + list(p.accelerations)
    w = getattr(msg, "wrench", None)
    if w is not None:
        values += [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z]
    if any(v != v for v in values):
        out.append("NaN")
    if any(math.isinf(v) for v in values):
        out.append("inf")
    if any(abs(v) >= 1e300 and math.isfinite(v) for v in values):
        out.append("1e30x")
    names = list(getattr(msg, "joint_names", None) or getattr(msg, "name", None) or [])
    if names and len(set(names)) != len(names):
        out.append("repeated names")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=100_000, help="messages sent to each node (default 100000)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    import _fuzz
    from _ros import Ros
    from test_fuzz_nodes import burst

    ros = Ros()
    suite = _fuzz.Suite(ros)
    per_node: Counter = Counter()
    traits: Counter = Counter()
    t0 = last = time.monotonic()
    now = suite.now()

    @settings(max_examples=2000, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(burst(now))
    def run(msgs):
        for kind, msg in msgs:
            suite.send(kind, msg)
            for n in REACHES[kind]:
                per_node[n] += 1
            traits.update(_traits(msg))
        suite.drain()
        suite.check_outputs()

    round_ = 0
    try:
        while min(per_node[n] for n in {x for v in REACHES.values() for x in v}) < a.messages:
            seed(a.seed * 100_003 + round_)(run)()
            round_ += 1
            if time.monotonic() - last > 10:
                last = time.monotonic()
                print(f"fuzz_nodes: {time.monotonic() - t0:.0f} s, sent per node: {dict(per_node)}", file=sys.stderr,
                      flush=True)
        suite.drain(200)
        suite.check_outputs()
        suite.alive()
    finally:
        elapsed = time.monotonic() - t0
        print(f"fuzz_nodes: {sum(suite.tried.values())} messages in {elapsed:.0f} s (seed {a.seed})")
        print("  sent, by topic:        " + ", ".join(f"{k} {v}" for k, v in sorted(suite.tried.items())))
        print("  sent, by node:         " + ", ".join(f"{k} {v}" for k, v in sorted(per_node.items())))
        print("  nasty values carried:  " + ", ".join(f"{k} {v}" for k, v in traits.most_common()))
        for node in suite.nodes:
            taken = getattr(node, "samples", None)
            refused = node.refusals.total() if hasattr(node, "refusals") else "-"
            print(f"  {node.get_fully_qualified_name():24s} refused {refused}"
                  + (f", accepted {taken}" if taken is not None else ""))
            if hasattr(node, "refusals"):
                for kind, reason in sorted(node.refusals.last.items()):
                    print(f"      last refused {kind}: {reason[:110]}")
        ros.close()
    print("fuzz_nodes: ok: no node died, nothing non-finite or out of range published, normal output after")
    return 0


if __name__ == "__main__":
    sys.exit(main())
