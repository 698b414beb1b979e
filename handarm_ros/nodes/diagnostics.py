"""The nodes' /diagnostics: statuses named per node, published ~1 Hz and on change, and the count of
refused inputs with their reasons."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from std_msgs.msg import Header

from .qos import DIAGNOSTICS, DIAGNOSTICS_TOPIC

OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR,
                          DiagnosticStatus.STALE)


def kv(key: str, value: Any) -> KeyValue:
    return KeyValue(key=key, value=value if isinstance(value, str) else f"{value:.6g}"
                    if isinstance(value, float) else str(value))


class Status:
    """One status as a node builds it: its name, level and message, its values kept as a dict until it is
    published. A 1 kHz node looks at its statuses for a change inside a data callback, up to 20 times a
    second; rosidl's KeyValue and DiagnosticStatus check every field they are given (about 1 us each, a
    hundred of them for 14 actuators), so they are built only for the statuses that are sent.

    ``name``, ``level`` (bytes), ``message`` and ``hardware_id`` as DiagnosticStatus holds them;
    ``values`` the KeyValue list of the message (built once, on first use)."""

    __slots__ = ("name", "level", "message", "hardware_id", "_items", "_values")

    def __init__(self, name: str, level: bytes, message: str, hardware_id: str, items: dict[str, Any]):
        self.name, self.level, self.message, self.hardware_id = name, level, message, hardware_id
        self._items = items
        self._values: list[KeyValue] | None = None

    @property
    def values(self) -> list[KeyValue]:
        if self._values is None:
            self._values = [kv(k, v) for k, v in self._items.items()]
        return self._values

    def to_msg(self) -> DiagnosticStatus:
        return DiagnosticStatus(level=self.level, name=self.name, message=self.message,
                                hardware_id=self.hardware_id, values=self.values)

    def __repr__(self) -> str:
        return f"Status({self.name!r}, {self.level!r}, {self.message!r})"


def status(node: Node, name: str, level: int | bytes, message: str,
           values: dict[str, Any] | None = None) -> Status:
    """A status named '<node's fully qualified name>: <name>' (``/left/hardware_sim: plant``:
    /diagnostics is global, two namespaced arms must not publish the same names), hardware_id the same.

    ``level``: OK, WARN, ERROR or STALE of this module (bytes, as the message holds them) or 0..3."""
    fq = node.get_fully_qualified_name()
    return Status(f"{fq}: {name}", level if isinstance(level, bytes) else bytes([level]), message, fq,
                  values or {})


class Diagnostics:
    """Publishes the statuses that ``collect()`` returns on /diagnostics every ``period`` seconds, all of
    them, and at once (rate-limited to 10 Hz) when a level or message changes, then only the statuses
    that changed: diagnostic_updater's ~1 Hz-and-on-change contract, with the on-change array cut to
    what is new. A consumer keeps statuses by name (diagnostic_aggregator, rqt_robot_monitor, the bringup
    monitor); the full array follows within ``period``. Publishing the 14 statuses of inverse_dynamics
    costs ~0.3 ms and each subscriber's deserializing ~0.15 ms, one status under 0.02 ms each
    (bench/bench_diagnostics.py), inside a 1 kHz pipeline's callbacks."""

    def __init__(self, node: Node, collect: Callable[[], list[Status]], period: float = 1.0):
        self._node = node
        self._collect = collect
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS)
        self._last: dict[str, tuple[bytes, str]] = {}  # name: (level, message) as last published
        self._last_ns = 0
        self._timer = node.create_timer(period, self.publish)
        self._deferred: Any = None  # one-shot timer of a change that came within 100 ms of the last publication

    def publish(self, sts: list[Status] | None = None) -> None:
        """Publish ``sts``, or every status collected now."""
        if not self._node.context.ok():  # a tick racing the shutdown
            return
        if sts is None:
            sts = self._collect()
        self._last = {}
        self._send(sts)

    def _send(self, sts: list[Status]) -> None:
        self._last.update((s.name, (s.level, s.message)) for s in sts)
        now = self._node.get_clock().now()
        self._last_ns = now.nanoseconds
        self._pub.publish(DiagnosticArray(header=Header(stamp=now.to_msg()), status=[s.to_msg() for s in sts]))

    def changed(self) -> None:
        """Call when something may have changed: publishes the statuses whose level or message did, at
        most 10 times a second (a change inside that is published when it ends)."""
        now = self._node.get_clock().now().nanoseconds
        wait = self._last_ns + 100_000_000 - now
        if wait > 0:
            if self._deferred is None:
                self._deferred = self._node.create_timer(wait * 1e-9, self._flush)
            return
        last = self._last
        new = [s for s in self._collect() if last.get(s.name) != (s.level, s.message)]
        if new and self._node.context.ok():
            self._send(new)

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

    def __init__(self, node: Node):
        self._node = node
        self.count: dict[str, int] = {}
        self.last: dict[str, str] = {}

    def __call__(self, kind: str, reason: str) -> None:
        self.count[kind] = self.count.get(kind, 0) + 1
        self.last[kind] = reason
        self._node.get_logger().warning(f"refused {kind}: {reason}", throttle_duration_sec=1.0)

    def total(self) -> int:
        return sum(self.count.values())

    def values(self) -> dict[str, Any]:
        out: dict[str, Any] = {f"refused {k}": v for k, v in self.count.items()}
        out.update({f"last refused {k}": r for k, r in self.last.items()})
        return out
