"""The fuzz suite's fuzzing for longer: random messages (test/_fuzz.py) until every node of the suite
(trajectory_generator, hardware_sim, kinematics and inverse_dynamics on both sources,
vibration_monitor, recorder, player, live_view) has been sent ``--messages`` of them (default
100,000), then the same checks as the suite (no node died, nothing non-finite or out of range
published, the player only what its bag holds, normal output again within 1 s), and a report of what
was tried and what each node did with it.

    tools/isolated .venv/bin/python bench/fuzz_nodes.py [--messages 100000] [--seed 0] [--pool 400]

Drawing every message with hypothesis costs milliseconds each (22,301 messages took 342 s), so
hypothesis draws a pool of bursts once (``--pool``) and a seeded numpy generator replays them,
mutated: each message re-stamped (now, slightly or far ahead, behind, raw, zero), values replaced
by NaN, inf, 1e308, subnormals or plausible numbers, arrays cut or lengthened, names shuffled, cut
or repeated. The kinds are weighted so that each node gets about the same share. Service requests
and parameter sets are mixed in (1 in 50). Progress every 10 s on stderr; memory bounded (the
collectors are emptied after each check)."""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

import numpy as np  # noqa: E402
from hypothesis import HealthCheck, Phase, given, seed, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

S = 1_000_000_000
# which nodes each kind of message reaches (live_view, subscribed to every topic, takes them all)
REACHES = {"setpoint": ("/kinematics", "/hardware_sim"), "states": ("/inverse_dynamics", "/vibration_monitor"),
           "command": ("/hardware_sim",), "goal": ("/gen/trajectory_generator",),
           "alt_setpoint": ("/alt/inverse_dynamics",), "alt_states": ("/alt/kinematics",),
           **{f"wrench{d}": ("/inverse_dynamics",) for d in range(1, 6)},
           "/fz/states": ("/recorder",), "/fz/setpoint": ("/recorder",), "/fz/wrench": ("/recorder",),
           "/clock": (), "seek": ("/player",)}
# the draw weights: each node about one share (inverse_dynamics takes states and five wrenches)
WEIGHTS = {"setpoint": 1.0, "states": 1.0, "command": 0.5, "goal": 1.0, "alt_setpoint": 1.0, "alt_states": 1.0,
           **{f"wrench{d}": 0.1 for d in range(1, 6)}, "/fz/states": 0.34, "/fz/setpoint": 0.33,
           "/fz/wrench": 0.33, "/clock": 0.2, "seek": 1.0}
NASTY = np.array([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -0.0, 1e200, 40.0])
OFFSETS = np.array([0, 0, 0, 2 * S, 10**6 * S, -3600 * S, -S, S // 2])


class Mutator:
    """Seeded mutations of a pooled message, in place (it is serialized at publish, then mutated again)."""

    def __init__(self, rng: np.random.Generator, names: list[str]):
        self.rng = rng
        self.names = names
        self.traits: Counter = Counter()

    def stamp(self, t, now_ns: int) -> None:
        r = self.rng.random()
        if r < 0.55:
            ns = now_ns + int(self.rng.integers(0, S // 100))
        elif r < 0.8:
            ns = now_ns + int(OFFSETS[self.rng.integers(len(OFFSETS))]) + int(self.rng.integers(-S // 10, S // 10))
            self.traits["stamp ahead" if ns > now_ns + S else "stamp behind" if ns < now_ns - S else "stamp near"] += 1
        elif r < 0.9:
            t.sec, t.nanosec = int(self.rng.integers(-(2**31), 2**31)), int(self.rng.integers(0, 2**32))
            self.traits["stamp raw"] += 1
            return
        else:
            t.sec, t.nanosec = 0, 0
            self.traits["stamp zero"] += 1
            return
        ns = max(ns, 0)
        t.sec, t.nanosec = min(ns // S, 2**31 - 1), ns % S

    def values(self, v) -> np.ndarray:
        a = np.array(v, dtype=float)
        rng = self.rng
        r = rng.random()
        if r < 0.1 and len(a):
            a = a[:rng.integers(len(a))]
            self.traits["array cut"] += 1
        elif r < 0.15:
            a = np.concatenate([a, rng.uniform(-3.5, 3.5, rng.integers(1, 4))])
            self.traits["array lengthened"] += 1
        if len(a) and rng.random() < 0.4:
            k = rng.integers(1, 4)
            a[rng.integers(len(a), size=k)] = NASTY[rng.integers(len(NASTY), size=k)]
        if len(a) and rng.random() < 0.3:
            a += rng.normal(0.0, 0.05, len(a))
        if np.isnan(a).any():
            self.traits["NaN"] += 1
        if np.isinf(a).any():
            self.traits["inf"] += 1
        if (np.isfinite(a) & (np.abs(a) >= 1e300)).any():
            self.traits["1e30x"] += 1
        return a

    def name_list(self, nm) -> list[str]:
        nm = list(nm)
        r = self.rng.random()
        if r < 0.05:
            self.rng.shuffle(nm)
            self.traits["names shuffled"] += 1
        elif r < 0.08 and nm:
            del nm[self.rng.integers(len(nm))]
            self.traits["name missing"] += 1
        elif r < 0.11 and nm:
            nm.append(nm[self.rng.integers(len(nm))])
            self.traits["name repeated"] += 1
        elif r < 0.12:
            nm = [str(x) for x in self.rng.choice(self.names, size=len(nm))] if nm else nm
            self.traits["names random"] += 1
        return nm

    def plausible(self, msg) -> None:
        """Thirteen names in order and values inside the ranges, mostly: messages that pass the first
        checks, so that the paths behind them get fuzzed too."""
        import _fuzz

        rng = self.rng
        q = _fuzz.RANGES.mean(axis=1) + (rng.random(13) - 0.5) * 0.9 * (_fuzz.RANGES[:, 1] - _fuzz.RANGES[:, 0])
        if rng.random() < 0.3:
            q[rng.integers(13)] = NASTY[rng.integers(len(NASTY))]
            self.traits["plausible, one bad value"] += 1
        else:
            self.traits["plausible"] += 1
        z = np.zeros(13) if rng.random() < 0.8 else rng.normal(0.0, 1.0, 13)
        if hasattr(msg, "points"):
            msg.joint_names = list(_fuzz.CONTROL_NAMES)
            msg.points = [type(msg.points[0])() if msg.points else _fuzz.JointTrajectoryPoint()]
            p = msg.points[0]
            p.positions, p.velocities, p.accelerations = q, z, np.zeros(13)
        else:
            msg.name = list(_fuzz.CONTROL_NAMES)
            msg.position, msg.velocity, msg.effort = q, z, np.zeros(13)

    def __call__(self, msg, now_ns: int, kind: str = ""):
        from builtin_interfaces.msg import Time

        if kind != "goal" and (hasattr(msg, "points") or hasattr(msg, "position")) and self.rng.random() < 0.35:
            self.plausible(msg)
            self.stamp(msg.header.stamp, now_ns) if self.rng.random() < 0.3 else _now(msg.header.stamp, now_ns)
            return msg
        if isinstance(msg, Time):
            self.stamp(msg, now_ns) if self.rng.random() < 0.5 else None
            return msg
        if hasattr(msg, "clock"):
            self.stamp(msg.clock, now_ns)
            return msg
        self.stamp(msg.header.stamp, now_ns)
        if hasattr(msg, "points"):
            msg.joint_names = self.name_list(msg.joint_names)
            for p in msg.points:
                p.positions = self.values(p.positions)
                if self.rng.random() < 0.3:
                    p.velocities = self.values(p.velocities)
                    p.accelerations = self.values(p.accelerations)
        elif hasattr(msg, "position"):
            msg.name = self.name_list(msg.name)
            msg.position = self.values(msg.position)
            if self.rng.random() < 0.3:
                msg.velocity, msg.effort = self.values(msg.velocity), self.values(msg.effort)
        else:
            w = msg.wrench
            v = self.values([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])
            v = np.resize(v, 6) if len(v) else np.zeros(6)
            w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z = (float(x) for x in v)
        return msg


def _now(t, now_ns: int) -> None:
    t.sec, t.nanosec = now_ns // S, now_ns % S


def draw_pool(n: int, seed_: int, now: int) -> tuple[dict[str, list], list]:
    """``n`` hypothesis examples of each kind of message (by kind) and of service/parameter calls."""
    import _fuzz
    from rosgraph_msgs.msg import Clock
    from test_fuzz_nodes import BAG_SERVICES, burst

    pool: dict[str, list] = {k: [] for k in WEIGHTS}
    calls: list = []
    cfg = settings(max_examples=n, deadline=None, database=None, phases=[Phase.generate],
                   suppress_health_check=list(HealthCheck))

    @cfg
    @given(burst(now), _fuzz.seek_time(now), _fuzz.joint_state(now), _fuzz.setpoint(now), _fuzz.wrench(now),
           st.sampled_from(BAG_SERVICES), st.lists(_fuzz.parameter(), max_size=3), st.lists(_fuzz.bag_parameter(),
                                                                                              max_size=3))
    def one(msgs, t, js, sp, w, service, params, bag_params):
        for kind, msg in msgs:
            pool[kind].append(msg)
        pool["seek"].append(t)
        pool["/clock"].append(Clock(clock=t))
        pool["/fz/states"].append(js)
        pool["/fz/setpoint"].append(sp)
        pool["/fz/wrench"].append(w)
        calls.append(("service", service))
        calls.append(("parameters", params))
        calls.append(("bag_parameters", bag_params))

    seed(seed_)(one)()
    return pool, calls


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=100_000, help="messages sent to each node (default 100000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pool", type=int, default=400, help="hypothesis examples drawn for the pool (default 400)")
    ap.add_argument("--seconds", type=float, default=0.0,
                    help="stop after this long even if --messages is not reached (0 = no limit; the report says)")
    ap.add_argument("--verbose", action="store_true", help="log each refusal (slower: by default only errors are)")
    a = ap.parse_args()
    import _fuzz
    from _ros import Ros
    from rcl_interfaces.srv import SetParameters
    from std_srvs.srv import Trigger

    ros = Ros()
    if not a.verbose:  # the refusals are counted and reported below; an error (a traceback) still shows
        import rclpy.logging

        for name in ("gen.trajectory_generator", "hardware_sim", "kinematics", "inverse_dynamics", "vibration_monitor",
                     "alt.kinematics", "alt.inverse_dynamics", "recorder", "player", "live_view"):
            rclpy.logging.set_logger_level(name, rclpy.logging.LoggingSeverity.ERROR)
    tmp = tempfile.TemporaryDirectory(prefix="fuzz_nodes_")
    suite = _fuzz.Suite(ros)
    bags = _fuzz.BagSuite(ros, Path(tmp.name))
    t0 = time.monotonic()
    pool, calls = draw_pool(a.pool, a.seed, suite.now())
    t_pool = time.monotonic() - t0
    rng = np.random.default_rng(a.seed)
    mutate = Mutator(rng, [*_fuzz.CONTROL_NAMES, "", "ü", "arm_joint_99"])
    kinds = [k for k in WEIGHTS if pool[k]]
    w = np.array([WEIGHTS[k] for k in kinds])
    w /= w.sum()
    nodes = sorted({n for v in REACHES.values() for n in v} | {"/live_view"})
    per_node: Counter = Counter()
    tried: Counter = Counter()
    outcome = "failed"
    t1 = last = time.monotonic()
    try:
        while min(per_node[n] for n in nodes) < a.messages:
            if a.seconds and time.monotonic() - t1 > a.seconds:
                print(f"fuzz_nodes: stopped at --seconds {a.seconds:.0f} before --messages {a.messages}")
                break
            now = suite.now()
            for kind in rng.choice(kinds, size=10, p=w):
                msg = mutate(pool[kind][rng.integers(len(pool[kind]))], now, kind)
                (bags if kind in bags.pubs else suite).pubs[kind].publish(msg)
                tried[kind] += 1
                per_node.update(REACHES[kind])
                if kind != "seek":
                    per_node["/live_view"] += 1
            if rng.random() < 0.02:
                what, arg = calls[rng.integers(len(calls))]
                if what == "service":
                    bags.request("service " + arg, bags.services[arg], Trigger.Request())
                else:
                    targets = suite.params if what == "parameters" else bags.params
                    name = sorted(targets)[rng.integers(len(targets))]
                    (suite if what == "parameters" else bags).request(
                        f"set_parameters {name}", targets[name], SetParameters.Request(parameters=arg))
                    suite.restore()
                    bags.restore()
            suite.drain(40)
            suite.check_outputs()
            bags.check_outputs()
            if time.monotonic() - last > 10:
                last = time.monotonic()
                print(f"fuzz_nodes: {last - t1:.0f} s, {sum(tried.values())} messages, fewest per node "
                      f"{min(per_node[n] for n in nodes)} of {a.messages}", file=sys.stderr, flush=True)
        suite.drain(200)
        suite.check_outputs()
        took = {**suite.alive(), **bags.alive()}
        outcome = ("ok: no node died, nothing non-finite or out of range published, the player only its bag, "
                   "normal output after (s: " + ", ".join(f"{k} {v:.3f}" for k, v in took.items()) + ")")
    finally:
        elapsed = time.monotonic() - t1
        total = sum(tried.values())
        print(f"fuzz_nodes: {total} messages in {elapsed:.0f} s ({total / max(elapsed, 1e-9):.0f}/s; seed {a.seed}, "
              f"pool of {a.pool} hypothesis examples drawn in {t_pool:.0f} s)")
        print("  sent, by topic:        " + ", ".join(f"{k} {v}" for k, v in sorted(tried.items())))
        print("  sent, by node:         " + ", ".join(f"{k} {per_node[k]}" for k in nodes))
        print("  requests:              " + ", ".join(f"{k} {v}" for k, v in sorted({**suite.tried,
                                                                                       **bags.tried}.items())))
        print("  what they carried:     " + ", ".join(f"{k} {v}" for k, v in mutate.traits.most_common()))
        for node in suite.nodes + bags.nodes:
            line = f"  {node.get_fully_qualified_name():26s}"
            if hasattr(node, "refusals"):
                counts = ", ".join(f"{k} {v}" for k, v in sorted(node.refusals.count.items()))
                line += f" refused {node.refusals.total()} ({counts})"
            for attr in ("samples", "applied", "goals_accepted", "count", "dropped", "published", "forwarded"):
                if isinstance(getattr(node, attr, None), int):
                    line += f", {attr} {getattr(node, attr)}"
            print(line)
            if hasattr(node, "refusals"):
                for kind, reason in sorted(node.refusals.last.items()):
                    print(f"      last refused {kind}: {reason[:110]}")
        print(f"fuzz_nodes: {outcome}")
        ros.close()
        tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
