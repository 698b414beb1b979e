"""The body of every node's main(): rclpy up without its signal handlers, the node built, spun until a
signal or a shutdown, torn down; a user's error one line and exit 2, never a traceback."""
from __future__ import annotations

import contextlib
import os
import re
import signal
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..entry import Interrupted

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

    def _set(self, signum: int, frame: FrameType | None) -> None:
        self.stop = True
        if self.raising:
            self.raising = False
            from .. import entry

            entry.signalled = True
            raise Interrupted(signum)

    def restore(self) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


SCHED_FIFO_ENV = "HANDARM_SCHED_FIFO"


def realtime_from_env(prog: str) -> bool:
    """Real-time scheduling on request, as ros2_control's controller manager does for its loop:
    ``HANDARM_SCHED_FIFO=PRIORITY`` (1-98) puts every thread of this process under SCHED_FIFO at that
    priority, and with them every thread started afterwards (Linux threads inherit their creator's
    policy): called before rclpy.init, the executor's and the middleware's threads. A loop on a busy
    machine then waits for no other process's time slice (several ms under the default scheduler:
    bench/bench_pipeline.py --sched-fifo shows what it changes). True when it took effect; a bad value
    raises ValueError; a system that refuses (no CAP_SYS_NICE, an rtprio limit of 0, not Linux) is one
    warning line, and the process runs at normal priority."""
    text = os.environ.get(SCHED_FIFO_ENV, "").strip()
    if not text:
        return False
    try:
        priority = int(text)
    except ValueError:
        priority = 0
    if not 1 <= priority <= 98:  # 99 is the kernel's own (watchdogs, migration)
        raise ValueError(f"{SCHED_FIFO_ENV} must be a real-time priority from 1 to 98, got {text!r}")
    try:
        param = os.sched_param(priority)
        os.sched_setscheduler(0, os.SCHED_FIFO, param)
        # and the threads started before (numpy's and numba's pools, idle in a node's loop), so that the
        # whole process is under one policy
        for tid in os.listdir("/proc/self/task") if os.path.isdir("/proc/self/task") else ():
            with contextlib.suppress(OSError):  # a thread that ended meanwhile
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, param)
    except (OSError, AttributeError) as exc:  # PermissionError; AttributeError: no sched_setscheduler here
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else "not supported on this system"
        print(f"{prog}: warning: {SCHED_FIFO_ENV}={priority}: real-time scheduling refused ({why}); running at "
              "normal priority (it needs CAP_SYS_NICE or an rtprio limit, see the README)", file=sys.stderr,
              flush=True)
        return False
    return True


def init(args: list[str] | None = None, **kwargs: Any) -> None:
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


def warn_unknown_parameters(node: Node) -> None:
    """A warning line naming each ``-p`` / params-file name that ``node`` did not declare (rclpy drops
    those silently: a typo would never be noticed)."""
    for name in getattr(node, "_parameter_overrides", {}):
        if not node.has_parameter(name):
            node.get_logger().warning(f"parameter {name!r} is not a parameter of this node: ignored")


def spin(executor: Executor, stop: StopSignal, duration: float | None = None) -> None:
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


def default_executor() -> type[Executor]:
    """The executor class of the console scripts: rclpy's EventsExecutor (lower latency and
    higher throughput than the SingleThreadedExecutor, which rebuilds its wait set per callback: see what
    bench/bench_pipeline.py measures), or the SingleThreadedExecutor with HANDARM_EXECUTOR=single."""
    choice = os.environ.get("HANDARM_EXECUTOR", "events")
    if choice == "single":
        return SingleThreadedExecutor
    if choice != "events":
        raise ValueError(f"HANDARM_EXECUTOR must be 'events' or 'single', got {choice!r}")
    from rclpy.experimental import EventsExecutor

    return EventsExecutor  # type: ignore[return-value]  # rclpy types the class as its constructor function


def exit_code(prog: str, exc: Exception, stop: StopSignal) -> int:
    """The exit code of a process whose start or spin raised ``exc``, its one-line message printed: 0 for a
    stop (the signal's Interrupted, turned into another error by the code it unwound; or Ctrl-C's shutdown
    racing the executor, ros2/ros2cli#854), 2 for bad input (a parameter, a file), else an internal error."""
    from ..core.errors import HandarmError

    if stop.stop:
        return 0
    if isinstance(exc, (HandarmError, ValueError, OSError, ParameterException)):
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    if rclpy.ok():
        return internal_error(prog, exc)
    return 0


def run(make_node: Callable[..., Any], args: list[str] | None = None,
        executor_cls: type[Executor] | None = None, *,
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
    stop = StopSignal(raising=True)
    node = None
    code = 0
    try:
        realtime_from_env(_prog(make_node))  # before init: the middleware's threads inherit it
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
        code = exit_code(_prog(make_node), exc, stop)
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


def _prog(make_node: Callable[..., Any]) -> str:
    return Path(sys.argv[0]).name if sys.argv and sys.argv[0] else getattr(make_node, "__name__", "node")


def internal_error(prog: str, exc: BaseException) -> int:
    """A bug, not a user error: one line (the traceback with HANDARM_DEBUG=1), exit 1."""
    if os.environ.get("HANDARM_DEBUG") == "1":
        traceback.print_exception(exc)
    print(f"{prog}: internal error: {type(exc).__name__}: {exc} (HANDARM_DEBUG=1 shows the traceback)",
          file=sys.stderr)
    return 1
