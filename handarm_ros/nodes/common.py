"""What every node of the suite shares: QoS, parameters, diagnostics, main().

The QoS of each topic is chosen here once:

* ``STREAM``: reliable, keep last 10, volatile: the per-sample streams
  (set-points, states, efforts, clouds). Reliable because a controller or a
  recorder must not lose samples on a loopback; depth 10 absorbs a burst
  of 10 ms at 1 kHz without unbounded queues. A best-effort subscriber
  (RViz's default for some displays) still matches.
* ``LATCHED``: reliable, keep last 1, transient local: /robot_description and
  the cloud name lists, as robot_state_publisher does, so a late joiner
  gets them.
* ``DIAGNOSTICS``: reliable, keep last 10, as diagnostic_updater publishes.
"""
from __future__ import annotations

import os
import re
import signal
import sys
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from collections.abc import Callable, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from ..entry import Interrupted

STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

# Topic names, relative so that a namespace (`__ns:=left`) and remapping apply.
SETPOINT = "handarm/setpoint"
ACTUATOR_STATES = "handarm/actuator_states"
ACTUATOR_EFFORTS = "handarm/actuator_efforts"
JOINT_STATES = "joint_states"
POINT_STATES = "handarm/point_states"
JOINT_REACTIONS = "handarm/joint_reactions"
MARKERS = "handarm/markers"
WRENCH_MARKERS = "handarm/wrench_markers"
TIP_WRENCH = "handarm/tip_wrench/finger_{}"  # .format(1..5)
ROBOT_DESCRIPTION = "robot_description"
ROBOT_JOINT_COMMAND = "robot_joint_command"  # ros2_control topic_based hardware interface convention
ROBOT_JOINT_STATES = "robot_joint_states"
DIAGNOSTICS_TOPIC = "/diagnostics"  # absolute, as diagnostic_aggregator expects

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)


# --------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class Param:
    """One declared parameter: its default, what it means, and its admissible values."""

    name: str
    default: Any
    description: str
    range: tuple[float, float] | None = None  # inclusive, numbers only
    choices: Sequence[str] | None = None  # strings only
    read_only: bool = False


def _descriptor(p: Param) -> ParameterDescriptor:
    text = p.description + (f" (one of: {', '.join(p.choices)})" if p.choices else "")
    d = ParameterDescriptor(name=p.name, description=text, read_only=p.read_only)
    if p.range is not None:
        lo, hi = p.range
        if isinstance(p.default, bool) or not isinstance(p.default, (int, float)):
            raise TypeError(f"parameter {p.name}: a range needs a numeric default")
        if isinstance(p.default, int):
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


def declare(node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare ``params`` with descriptors and install a check that refuses, with
    the reason, any run-time value outside its choices (ranges rclpy checks
    itself). Returns the current values by name.

    A start value (override or parameter file) outside its range or choices,
    or of the wrong type, raises ValueError naming the parameter: run() makes
    that one line and exit 2. An integer given for a double is taken as one."""
    by_name = {p.name: p for p in params}
    overrides = getattr(node, "_parameter_overrides", {})  # rclpy keeps the --ros-args / overrides here
    for p in params:
        ov = overrides.get(p.name)
        if ov is not None and _is_double(p.default):
            # `-p rate:=500` is an integer to rclpy; a double parameter takes it as 500.0
            overrides[p.name] = _as_double(ov)
        try:
            node.declare_parameter(p.name, p.default, _descriptor(p))
        except ParameterException as exc:  # an override out of range or of the wrong type
            raise ValueError(f"parameter {p.name}: {exc}") from None
        value = node.get_parameter(p.name).value
        if p.choices is not None and value not in p.choices:
            raise ValueError(f"parameter {p.name} must be one of {', '.join(p.choices)}, got {value!r}")

    def check(changes) -> SetParametersResult:
        for c in changes:
            p = by_name.get(c.name)
            if p is None:
                continue
            if p.choices is not None and c.value not in p.choices:
                return SetParametersResult(
                    successful=False, reason=f"{c.name} must be one of {', '.join(p.choices)}, got {c.value!r}")
            if c.type_ == ParameterType.PARAMETER_DOUBLE and c.value != c.value:
                return SetParametersResult(successful=False, reason=f"{c.name} must be a number, got NaN")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)
    if not getattr(node, "_handarm_typed_sets", False):
        node._handarm_typed_sets = True
        node.add_pre_set_parameters_callback(lambda changes: _typed_sets(node, changes))
    return {p.name: node.get_parameter(p.name).value for p in params}


def _is_double(default) -> bool:
    return (isinstance(default, float)
            or (isinstance(default, (list, tuple)) and len(default) > 0 and isinstance(default[0], float)))


def _as_double(prm: Parameter) -> Parameter:
    """An integer (array) value given for a double (array) parameter, as the double (array) it means."""
    if prm.type_ == Parameter.Type.INTEGER:
        return Parameter(prm.name, value=float(prm.value))
    if prm.type_ == Parameter.Type.INTEGER_ARRAY:
        return Parameter(prm.name, value=[float(x) for x in prm.value])
    return prm


def _typed_sets(node, changes: list) -> list:
    """Run-time sets as at start: an integer for a double parameter is that double (`ros2 param set
    /node rate 500`); a name the node does not have is refused naming it (rclpy's own refusal loses
    the names)."""
    from rclpy.exceptions import ParameterNotDeclaredException

    unknown = [c.name for c in changes if not node.has_parameter(c.name)]
    if unknown:
        raise ParameterNotDeclaredException(unknown)
    out = []
    for c in changes:
        kind = node.get_parameter(c.name).type_
        if kind in (Parameter.Type.DOUBLE, Parameter.Type.DOUBLE_ARRAY):
            c = _as_double(c)
        out.append(c)
    return out


# --------------------------------------------------------------------------- diagnostics


def kv(key: str, value) -> KeyValue:
    return KeyValue(key=key, value=value if isinstance(value, str) else f"{value:.6g}"
                    if isinstance(value, float) else str(value))


def status(node, name: str, level: int, message: str, values: dict | None = None) -> DiagnosticStatus:
    """A DiagnosticStatus named '<node's fully qualified name>: <name>' (``/left/hardware_sim: plant``:
    /diagnostics is global, two namespaced arms must not publish the same names), hardware_id the same.

    ``level``: OK, WARN, ERROR or STALE of this module (bytes, as the message holds them) or 0..3."""
    return DiagnosticStatus(level=level if isinstance(level, bytes) else bytes([level]),
                            name=f"{node.get_fully_qualified_name()}: {name}", message=message,
                            hardware_id=node.get_fully_qualified_name(),
                            values=[kv(k, v) for k, v in (values or {}).items()])


class Diagnostics:
    """Publishes the statuses that ``collect()`` returns on /diagnostics every
    ``period`` seconds, and at once (rate-limited to 10 Hz) when a level or
    message changes: the ~1 Hz-and-on-change contract of diagnostic_updater."""

    def __init__(self, node, collect: Callable[[], list[DiagnosticStatus]], period: float = 1.0):
        self._node = node
        self._collect = collect
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS)
        self._last: tuple = ()
        self._last_ns = 0
        self._timer = node.create_timer(period, self.publish)
        self._deferred = None  # one-shot timer of a change that came within 100 ms of the last publication

    def publish(self) -> None:
        if not self._node.context.ok():  # a tick racing the shutdown
            return
        sts = self._collect()
        self._last = tuple((s.name, s.level, s.message) for s in sts)
        self._last_ns = self._node.get_clock().now().nanoseconds
        self._pub.publish(DiagnosticArray(header=Header(stamp=self._node.get_clock().now().to_msg()), status=sts))

    def changed(self) -> None:
        """Call when something may have changed: publishes if a level or message did,
        at most 10 times a second (a change inside that is published when it ends)."""
        now = self._node.get_clock().now().nanoseconds
        wait = self._last_ns + 100_000_000 - now
        if wait > 0:
            if self._deferred is None:
                self._deferred = self._node.create_timer(wait * 1e-9, self._flush)
            return
        sts = self._collect()
        if tuple((s.name, s.level, s.message) for s in sts) != self._last:
            self.publish()

    def _flush(self) -> None:
        self._node.destroy_timer(self._deferred)
        self._deferred = None
        self.changed()

    def destroy(self) -> None:
        if self._deferred is not None:
            self._node.destroy_timer(self._deferred)
        self._node.destroy_timer(self._timer)
        self._node.destroy_publisher(self._pub)


class Refusals:
    """Counts refused inputs per kind, logs each reason throttled (1 per s per
    kind), and remembers the last one for /diagnostics."""

    def __init__(self, node):
        self._node = node
        self.count: dict[str, int] = {}
        self.last: dict[str, str] = {}

    def __call__(self, kind: str, reason: str) -> None:
        self.count[kind] = self.count.get(kind, 0) + 1
        self.last[kind] = reason
        self._node.get_logger().warning(f"refused {kind}: {reason}", throttle_duration_sec=1.0)

    def total(self) -> int:
        return sum(self.count.values())

    def values(self) -> dict:
        out = {f"refused {k}": v for k, v in self.count.items()}
        out.update({f"last refused {k}": r for k, r in self.last.items()})
        return out


# --------------------------------------------------------------------------- model


def load_model_param(path: str):
    """The model of parameter ``model`` ('' = the default config/handarm.yaml)."""
    from ..core import load_model

    return load_model(path or None)


def load_motion_param(path: str):
    """The motion of parameter ``scenario`` ('' = the thesis scenario)."""
    from ..core import load_motion

    return load_motion(path or None)


# --------------------------------------------------------------------------- main


class StopSignal:
    """SIGINT and SIGTERM as a flag that the spin loop checks between callbacks.

    rclpy's own handlers shut the context down at once, while a callback may be
    publishing: that callback then fails on an invalid context and the executor
    prints its stack (and Ctrl-C can race the wait set, ros2/ros2cli#854). Here
    the loop ends between callbacks, the nodes are destroyed, then rclpy shuts
    down: every stop is clean, every message taken is handled.

    While ``raising`` is true (the nodes are being built: loading a model, compiling kernels) a signal
    also raises :class:`handarm_ros.entry.Interrupted`, so that a stop does not wait for the build."""

    def __init__(self, raising: bool = False):
        self.stop = False
        self.raising = raising
        self._old = {sig: signal.signal(sig, self._set) for sig in (signal.SIGINT, signal.SIGTERM)}

    def _set(self, signum, frame) -> None:
        self.stop = True
        if self.raising:
            self.raising = False
            from .. import entry

            entry.signalled = True
            raise Interrupted(signum)

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def init(args=None, **kwargs) -> None:
    """rclpy.init without rclpy's signal handlers (see StopSignal).

    Malformed ROS arguments (an unknown flag, a rule that does not parse, a parameters file that does
    not open or parse) raise ValueError with rcl's reason in one line; rcl's own log line about it is
    held back (stderr is captured while rcl parses) so that the user reads one line, not three."""
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    failed = True
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO, **kwargs)
            failed = False
        except Exception as exc:  # noqa: BLE001 - RCLError, UnknownROSArgsError: rclpy's own classes
            raise ValueError(ros_args_error(exc)) from None
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            held.seek(0)
            text = held.read()
            if text and not failed:  # what rcl said about arguments it took goes out as it was
                sys.stderr.buffer.write(text)
                sys.stderr.flush()


def ros_args_error(exc: BaseException) -> str:
    """One line from rclpy's exception about the ROS arguments: rcl's reason, without its source paths."""
    if type(exc).__name__ == "UnknownROSArgsError":
        bad = exc.args[0] if exc.args else str(exc)
        if isinstance(bad, str):  # rclpy gives the list's repr
            bad = re.findall(r"'((?:[^'\\]|\\.)*)'", bad) or [bad]
        return f"unknown ROS argument(s) after --ros-args: {' '.join(bad)}"
    text = " ".join(str(exc).split())
    text = text.replace("failed to initialize rcl: ", "")
    text = re.sub(r", at /\S+:\d+", "", text)
    return f"bad ROS arguments: {text}"


def warn_unknown_parameters(node) -> None:
    """A warning line naming each ``-p`` / params-file name that ``node`` did not declare (rclpy drops
    those silently: a typo would never be noticed)."""
    for name in getattr(node, "_parameter_overrides", {}):
        if not node.has_parameter(name):
            node.get_logger().warning(f"parameter {name!r} is not a parameter of this node: ignored")


def spin(executor, stop: StopSignal, duration: float | None = None) -> None:
    """Spin until a signal, a shutdown of the context, or ``duration`` seconds."""
    end = None if duration is None else time.monotonic() + duration
    while not stop.stop and rclpy.ok():
        if end is None:
            executor.spin_once(timeout_sec=0.1)
        else:
            left = end - time.monotonic()
            if left <= 0:
                break
            executor.spin_once(timeout_sec=min(0.1, left))


def default_executor():
    """The executor class of the console scripts: rclpy's EventsExecutor (a fifth of the
    SingleThreadedExecutor's latency and twice its throughput across processes, bench/bench_pipeline.py),
    or the SingleThreadedExecutor with HANDARM_EXECUTOR=single."""
    choice = os.environ.get("HANDARM_EXECUTOR", "events")
    if choice == "single":
        return SingleThreadedExecutor
    if choice != "events":
        raise ValueError(f"HANDARM_EXECUTOR must be 'events' or 'single', got {choice!r}")
    from rclpy.experimental import EventsExecutor

    return EventsExecutor


def run(make_node: Callable[..., Any], args=None, executor_cls=None, *,
        serve: Callable[[Any, Any, StopSignal], int | None] | None = None,
        finish: Callable[[Any], int | None] | None = None, compiles: bool = False) -> int:
    """The body of a node's main(): init, build, spin until Ctrl-C, SIGTERM or shutdown,
    tear down. A HandarmError or ValueError while building the node (a model
    file that does not load, a bad parameter) is one line on stderr and exit 2,
    never a traceback.

    ``serve(executor, node, stop)`` replaces the plain spin (a node that ends by itself, or drains
    before it stops) and may return an exit code; ``finish(node)`` runs before the node is destroyed,
    whatever happened (a recorder closes its bag there), and may return an exit code. ``compiles``: the
    node calls compiled kernels, so a first start (numba's cache cold) says that it compiles them."""
    from ..core.errors import HandarmError

    stop = StopSignal(raising=True)
    node = None
    code = 0
    try:
        init(args)
        if compiles:
            from ..core.warmup import announce_if_cold

            announce_if_cold(_prog(make_node))
        node = make_node()
        stop.raising = False
        warn_unknown_parameters(node)
        if stop.stop:
            return 0
        executor = (executor_cls or default_executor())()
        executor.add_node(node)
        if serve is None:
            spin(executor, stop)
        else:
            code = serve(executor, node, stop) or 0
    except (KeyboardInterrupt, ExternalShutdownException, Interrupted):
        code = 0
    except Exception as exc:  # noqa: BLE001
        if stop.stop:  # the signal's Interrupted, turned into another error by the code it unwound
            code = 0
        elif isinstance(exc, (HandarmError, ValueError, OSError, ParameterException)):
            print(f"{_prog(make_node)}: error: {exc}", file=sys.stderr)
            code = 2
        elif rclpy.ok():
            code = internal_error(_prog(make_node), exc)
    finally:
        stop.raising = False
        if node is not None:
            if finish is not None:
                try:
                    code = finish(node) or code
                except Exception as exc:  # noqa: BLE001 - the node is torn down whatever finish() does
                    print(f"{_prog(make_node)}: error: {exc}", file=sys.stderr)
                    code = code or 1
            node.destroy_node()
        rclpy.try_shutdown()
        stop.restore()
    return code


def _prog(make_node) -> str:
    return Path(sys.argv[0]).name if sys.argv and sys.argv[0] else getattr(make_node, "__name__", "node")


def internal_error(prog: str, exc: BaseException) -> int:
    """A bug, not a user error: one line (the traceback with HANDARM_DEBUG=1), exit 1."""
    if os.environ.get("HANDARM_DEBUG") == "1":
        traceback.print_exception(exc)
    print(f"{prog}: internal error: {type(exc).__name__}: {exc} (HANDARM_DEBUG=1 shows the traceback)",
          file=sys.stderr)
    return 1
