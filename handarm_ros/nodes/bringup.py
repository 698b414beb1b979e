"""``bringup``: the whole suite in one process, one executor.

    bringup [--duration SECONDS] [--executor events|single] [--quiet] [--verbose] [--params-file YAML]
            [--ros-args ...]

Starts trajectory_generator (the thesis scenario forth and back in a loop),
hardware_sim, kinematics and inverse_dynamics with the parameters of
``config/nodes.yaml`` (the installed copy; more ``--ros-args`` after it
override it, e.g. ``-p trajectory_generator:rate:=500.0`` or a second
``--params-file``), plus a small monitor node that prints one status line a
second, at most 160 columns:

    t=3.0s Hz: setpoint 100 states 100 joints 100 efforts 100 | set-point to efforts p50 0.40 p99 0.90 ms |
    peak load arm_joint_2 735% | not ok: 5 (arm_joint_2 torque-limited, ...)

* Hz: messages received in the last second on each stream;
* set-point to efforts: the time from a set-point's stamp to the reception of its efforts
  (inverse_dynamics follows the set-points, so its output carries their stamp), over the last second;
* peak load: the largest |effort| / rating over the last second among the
  13 actuators (the ratings of the sizing report: stall torque, nominal force);
* not ok: the actuators whose hardware_sim status on /diagnostics was not ok at any time in the last
  second, with every status word seen in it (so a status alternating between two words reads
  ``torque/speed-limited``, not a different word each second); the whole list on a second line with
  ``--verbose``, else as much as fits.

It runs until Ctrl-C (or SIGTERM), or for ``--duration`` seconds, then stops
every node cleanly and exits 0. A bad configuration is one line on stderr and
exit 2. Nothing here computes mechanics: the monitor only counts and divides.
With ``HANDARM_SCHED_FIFO=PRIORITY`` in the environment the process runs under
real-time scheduling, as every node's console script does (runner.realtime_from_env).
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # rclpy and the model are imported when the nodes start, not for --help
    from rclpy.context import Context
    from rclpy.node import Node

    from ..core.model import Model

USAGE_ERROR = 2


def default_params_file() -> Path:
    from ..core.model import default_config_dir

    return default_config_dir() / "nodes.yaml"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="bringup", description=__doc__.split("\n\n")[0].replace("``", ""),
                                epilog="ROS arguments go after --ros-args, as for any node.")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                   help="stop after this many seconds (default: run until Ctrl-C)")
    p.add_argument("--executor", choices=("events", "single"), default="events",
                   help="rclpy executor: the EventsExecutor (default: the lower latency, see bench/"
                        "bench_pipeline.py) or the SingleThreadedExecutor")
    p.add_argument("--quiet", action="store_true", help="no status line")
    p.add_argument("--verbose", action="store_true", help="a second line with every actuator not ok")
    p.add_argument("--params-file", default=None, metavar="YAML",
                   help="parameters of the nodes (default: the installed config/nodes.yaml)")
    return p


class _Window:
    """Values received in the last ``span`` seconds (monotonic clock)."""

    def __init__(self, span: float = 1.0):
        self.span = span
        self._t: deque[float] = deque()
        self._v: deque[float] = deque()

    def add(self, value: float = 0.0) -> None:
        now = time.monotonic()
        self._t.append(now)
        self._v.append(value)
        self._trim(now)

    def _trim(self, now: float) -> None:
        while self._t and now - self._t[0] > self.span:
            self._t.popleft()
            self._v.popleft()

    def count(self) -> int:
        self._trim(time.monotonic())
        return len(self._t)

    def values(self) -> np.ndarray:
        self._trim(time.monotonic())
        return np.fromiter(self._v, float, len(self._v))


LINE_WIDTH = 160


def _merge_words(words: set[str]) -> str:
    """'speed-limited' and 'torque-limited' as 'speed/torque-limited'; other words joined by '/'."""
    limited = sorted(w[:-len("-limited")] for w in words if w.endswith("-limited"))
    rest = sorted(w for w in words if not w.endswith("-limited"))
    return "/".join(rest + (["/".join(limited) + "-limited"] if limited else []))


def _short(name: str) -> str:
    return name.replace("_actuator", "").replace("thumb_rotation_joint", "thumb")


def _grouped(bad: dict[str, str]) -> str:
    """'arm_joint_2, finger_1 torque-limited; finger_2-5 speed/torque-limited': the actuators of each
    status, in CONTROL_NAMES order, consecutive fingers as a range."""
    by_word: dict[str, list[str]] = {}
    for act, word in bad.items():
        by_word.setdefault(word, []).append(_short(act))
    parts = []
    for word, acts in by_word.items():
        out = [a for a in acts if not a.startswith(("arm_joint_", "finger_"))]
        for prefix in ("arm_joint_", "finger_"):
            ks = [int(a[len(prefix):]) for a in acts if a.startswith(prefix)]
            if len(ks) > 2 and ks == list(range(ks[0], ks[-1] + 1)):
                out.append(f"{prefix}{ks[0]}-{ks[-1]}")
            elif ks:
                out.append(prefix + ",".join(map(str, ks)))
        parts.append(f"{' '.join(out)} {word}")
    return "; ".join(parts)


def _fit(text: str, width: int) -> str:
    """``text`` cut at a word to at most ``width`` columns, ' ...' saying so."""
    if len(text) <= width:
        return text
    cut = text.rfind(" ", 0, width - 3)
    return text[:cut if cut > 0 else width - 4] + " ..."


def make_monitor(node_cls: type[Node], context: Context | None = None, model: Model | None = None,
                 hardware: str = "", **kwargs: Any) -> Any:
    """The status-line node (built here so that rclpy is imported lazily).

    Its subscriptions are raw (the CDR bytes, no message object): it only counts messages, and of the
    efforts reads the stamp and the values, from the bytes when they are of inverse_dynamics' layout
    (messages.RawReader), else from the deserialized message. In one process with the nodes, building
    a Python message per input (some 20 us each, four streams at 1 kHz) would cost the executor that
    also runs them several per cent of its time; a blob that is no message is not an effort."""
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from ..core.model import CONTROL_NAMES
    from ..core.rating import load_ratio, rating_arrays, ratings
    from .diagnostics import OK
    from .messages import deserialize, joint_state_reader, stamp_to_ns
    from .qos import ACTUATOR_EFFORTS, ACTUATOR_STATES, DIAGNOSTICS, DIAGNOSTICS_TOPIC, JOINT_STATES, SETPOINT, STREAM

    class Monitor(node_cls):  # type: ignore[misc,valid-type]  # a Node class chosen by the caller
        def __init__(self) -> None:
            super().__init__("bringup_monitor", context=context, **kwargs)
            self.rates = {k: _Window() for k in ("setpoint", "states", "joint_states", "efforts")}
            self.latency = _Window()
            self.worst = ("", 0.0)  # since the last status line
            self.not_ok: dict[str, str] = {}  # the current status word of each actuator not ok
            self._seen: dict[str, set[str]] = {}  # every word not ok seen since the last line
            # the ratings of the sizing report and of inverse_dynamics' diagnostics: stall torque, nominal force
            self.ratings = rating_arrays(ratings(model)).effort if model is not None else None
            self.index = {n: i for i, n in enumerate(CONTROL_NAMES)}
            self._effort_reader = joint_state_reader(CONTROL_NAMES)  # inverse_dynamics' efforts message
            sub = self.create_subscription
            sub(JointTrajectory, SETPOINT, lambda m: self.rates["setpoint"].add(), STREAM, raw=True)
            sub(JointState, ACTUATOR_STATES, lambda m: self.rates["states"].add(), STREAM, raw=True)
            sub(JointState, JOINT_STATES, lambda m: self.rates["joint_states"].add(), STREAM, raw=True)
            sub(JointState, ACTUATOR_EFFORTS, self._efforts_raw, STREAM, raw=True)
            sub(DiagnosticArray, DIAGNOSTICS_TOPIC, self._diagnostics, DIAGNOSTICS)
            self.t0 = time.monotonic()

        def _efforts_raw(self, blob: bytes) -> None:
            reader = self._effort_reader
            if reader.take(blob):  # the 13 names in CONTROL_NAMES order: the efforts as they are
                return self._efforts(reader.stamp(blob), CONTROL_NAMES, reader.views[2])
            msg, _ = deserialize(blob, JointState)
            if msg is not None:
                self._efforts(msg.header.stamp, msg.name, msg.effort)

        def _efforts(self, stamp: Any, names: Any, efforts: Any) -> None:
            self.rates["efforts"].add()
            self.latency.add((self.get_clock().now().nanoseconds - stamp_to_ns(stamp)) * 1e-6)
            if self.ratings is not None and len(efforts) == len(names):
                effort = np.zeros(len(self.ratings))
                for n, e in zip(names, efforts, strict=True):
                    i = self.index.get(n)
                    if i is not None:
                        effort[i] = e
                load = load_ratio(effort, self.ratings)
                k = int(np.argmax(load))
                if load[k] >= self.worst[1]:
                    self.worst = (CONTROL_NAMES[k], float(load[k]))

        def _diagnostics(self, msg: Any) -> None:
            for s in msg.status:
                # hardware_sim names its statuses '<node>: <actuator>', puts the status word in the message and
                # its full name in hardware_id: /diagnostics is global, another hand-arm's are not ours
                _, _, act = s.name.partition(": ")
                if act in self.index and s.hardware_id == hardware:
                    if s.level == OK:
                        self.not_ok.pop(act, None)
                    else:
                        self.not_ok[act] = s.message
                        self._seen.setdefault(act, set()).add(s.message)

        def not_ok_last_second(self) -> dict[str, str]:
            """Each actuator not ok at any time since the last line: its words, merged ('torque/speed-limited')."""
            seen = {k: set(v) for k, v in self._seen.items()}
            for k, v in self.not_ok.items():
                seen.setdefault(k, set()).add(v)
            return {k: _merge_words(v) for k, v in sorted(seen.items(), key=lambda kv: self.index[kv[0]])}

        def lines(self) -> tuple[str, str]:
            """The status line (<= LINE_WIDTH columns) and the detail line (every actuator not ok)."""
            names = {"setpoint": "setpoint", "states": "states", "joint_states": "joints", "efforts": "efforts"}
            rates = " ".join(f"{names[k]} {w.count()}" for k, w in self.rates.items())
            lat = self.latency.values()
            lat_s = (f"set-point to efforts p50 {np.percentile(lat, 50):.2f} p99 {np.percentile(lat, 99):.2f} ms"
                     if lat.size else "set-point to efforts -")
            peak = f"peak load {self.worst[0]} {self.worst[1] * 100:.0f}%" if self.worst[0] else "peak load -"
            bad = self.not_ok_last_second()
            self.worst = ("", 0.0)
            self._seen = {}
            listed = ", ".join(f"{k} {v}" for k, v in bad.items())
            head = f"t={time.monotonic() - self.t0:.1f}s Hz {rates} | {lat_s} | {peak} | not ok"
            tail = f" {len(bad)}: {_grouped(bad)}" if bad else ": none"
            return _fit(head + tail, LINE_WIDTH), ("not ok: " + listed if bad else "")

        def line(self) -> str:
            return self.lines()[0]

    return Monitor()


def main(argv: list[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node

    from ..core.warmup import announce_if_cold
    from ..entry import Interrupted
    from .runner import StopSignal, exit_code, init, realtime_from_env, spin, warn_unknown_parameters

    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    ours, ros_args = argv[:cut], argv[cut + 1:]
    args = _parser().parse_args(ours)
    if args.duration is not None and not (args.duration > 0 and np.isfinite(args.duration)):
        print(f"bringup: error: --duration must be a positive number of seconds, got {args.duration}",
              file=sys.stderr)
        return USAGE_ERROR
    params_file = Path(args.params_file) if args.params_file else default_params_file()
    if not params_file.is_file():
        print(f"bringup: error: parameters file {params_file} not found", file=sys.stderr)
        return USAGE_ERROR
    stop = StopSignal(raising=True)
    nodes = []
    code = 0
    try:
        realtime_from_env("bringup")  # before init: the middleware's threads inherit it
        # The default file first, so that the user's own arguments override it.
        init(["bringup", "--ros-args", "--params-file", str(params_file), *ros_args])
        announce_if_cold("bringup")
        from .hardware_sim import HardwareSimNode
        from .inverse_dynamics import InverseDynamicsNode
        from .kinematics import KinematicsNode
        from .trajectory_generator import TrajectoryGeneratorNode
        from .params import load_model_param

        for cls in (HardwareSimNode, KinematicsNode, InverseDynamicsNode, TrajectoryGeneratorNode):
            nodes.append(cls())
            warn_unknown_parameters(nodes[-1])
        model = load_model_param(nodes[0].get_parameter("model").value)
        monitor = None if args.quiet else make_monitor(Node, model=model,
                                                       hardware=nodes[0].get_fully_qualified_name())
        if args.executor == "events":
            from rclpy.experimental import EventsExecutor
            executor = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        for n in nodes:
            executor.add_node(n)
        if monitor is not None:
            nodes.append(monitor)
            executor.add_node(monitor)
            monitor.create_timer(1.0, lambda: _print(monitor.lines(), args.verbose))
        stop.raising = False
        if not stop.stop:
            spin(executor, stop, args.duration)
    except (KeyboardInterrupt, ExternalShutdownException, Interrupted):
        code = 0
    except Exception as exc:  # noqa: BLE001
        code = exit_code("bringup", exc, stop)
    finally:
        stop.raising = False
        for n in reversed(nodes):
            n.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return code


def _print(lines: tuple[str, str], verbose: bool) -> None:
    print(lines[0], flush=True)
    if verbose and lines[1]:
        print(lines[1], flush=True)


if __name__ == "__main__":
    sys.exit(main())
