"""The console scripts of the nodes: SIGINT and SIGTERM handlers first, the heavy imports after.

Importing a node module takes rclpy, numpy and the compiled kernels: a while, far longer when numba
compiles. A signal in that time must stop the script cleanly (exit 0, no traceback), also when
the script was started in the background by a non-interactive shell, which starts it with SIGINT
ignored (Python then installs no handler of its own). So this module imports only ``signal`` and
``sys``, installs its handlers for both signals whatever they were, and only then imports the node.
:class:`handarm_ros.nodes.runner.StopSignal` takes over from it once rclpy is up.
"""
from __future__ import annotations

import signal
import sys

TYPE_CHECKING = False  # typing itself is not imported: the names below are for the type checker only
if TYPE_CHECKING:
    from collections.abc import Sequence
    from types import FrameType
    from typing import NoReturn


class Interrupted(BaseException):
    """SIGINT or SIGTERM before the node spins: unwinds whatever is being imported or built.
    A BaseException, so that no ``except Exception`` on the way swallows it."""


signalled = False  # a SIGINT or SIGTERM came: whatever error the unwinding causes is that stop, not a fault


def _interrupt(signum: int, frame: FrameType | None) -> NoReturn:
    global signalled  # noqa: PLW0603 -- a module flag, also set by nodes.runner.StopSignal
    signalled = True
    raise Interrupted(signum)


def install() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _interrupt)


def _run(module: str, argv: Sequence[str] | None = None) -> int:
    install()
    try:
        import importlib

        return int(importlib.import_module(module).main(argv) or 0)
    except Interrupted:
        return 0
    except BaseException:
        # an Interrupted raised inside a C extension's import comes out as that module's ImportError
        if signalled:
            return 0
        raise


def trajectory_generator(argv: Sequence[str] | None = None) -> int:
    return _run("handarm_ros.nodes.trajectory_generator", argv)


def hardware_sim(argv: Sequence[str] | None = None) -> int:
    return _run("handarm_ros.nodes.hardware_sim", argv)


def kinematics(argv: Sequence[str] | None = None) -> int:
    return _run("handarm_ros.nodes.kinematics", argv)


def inverse_dynamics(argv: Sequence[str] | None = None) -> int:
    return _run("handarm_ros.nodes.inverse_dynamics", argv)


def bringup(argv: Sequence[str] | None = None) -> int:
    return _run("handarm_ros.nodes.bringup", argv)


def vibration_monitor(argv: Sequence[str] | None = None) -> int:
    return _run("handarm_ros.nodes.vibration_monitor", argv)


def recorder(argv: Sequence[str] | None = None) -> int:
    return _run("handarm_ros.nodes.recorder", argv)


def player(argv: Sequence[str] | None = None) -> int:
    return _run("handarm_ros.nodes.player", argv)


def live_view(argv: Sequence[str] | None = None) -> int:
    return _run("handarm_ros.nodes.live_view", argv)


if __name__ == "__main__":
    sys.exit(_run(f"handarm_ros.nodes.{sys.argv.pop(1)}"))
