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


def status(node: Node, name: str, level: int | bytes, message: str,
           values: dict[str, Any] | None = None) -> DiagnosticStatus:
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

    def __init__(self, node: Node, collect: Callable[[], list[DiagnosticStatus]], period: float = 1.0):
        self._node = node
        self._collect = collect
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS)
        self._last: tuple[tuple[str, Any, str], ...] = ()
        self._last_ns = 0
        self._timer = node.create_timer(period, self.publish)
        self._deferred: Any = None  # one-shot timer of a change that came within 100 ms of the last publication

    def publish(self, sts: list[DiagnosticStatus] | None = None) -> None:
        """Publish ``sts``, or the statuses collected now."""
        if not self._node.context.ok():  # a tick racing the shutdown
            return
        if sts is None:
            sts = self._collect()
        self._last = tuple((s.name, s.level, s.message) for s in sts)
        now = self._node.get_clock().now()
        self._last_ns = now.nanoseconds
        self._pub.publish(DiagnosticArray(header=Header(stamp=now.to_msg()), status=sts))

    def changed(self) -> None:
        """Call when something may have changed: publishes if a level or message did,
        at most 10 times a second (a change inside that is published when it ends)."""
        now = self._node.get_clock().now().nanoseconds
        wait = self._last_ns + 100_000_000 - now
        if wait > 0:
            if self._deferred is None:
                self._deferred = self._node.create_timer(wait * 1e-9, self._flush)
            return
        sts = self._collect()  # (costs up to half a millisecond in a data callback: collected once)
        if tuple((s.name, s.level, s.message) for s in sts) != self._last:
            self.publish(sts)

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
