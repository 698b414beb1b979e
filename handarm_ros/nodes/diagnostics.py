"""The nodes' /diagnostics: statuses named per node, every one once a second (a few an array) and the
changed ones on change, and the count of refused inputs with their reasons."""
from __future__ import annotations

import weakref
from collections.abc import Callable, Hashable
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


TICK = 0.1  # s: the on-change window (at most 10 arrays a second) and the spacing of a period's slices
SLICES = 10  # a period's statuses are sent in at most this many arrays, one a tick


class Status:
    """One status as a node builds it: its name, level and message, its values kept as a dict, or as a
    function returning the dict, until it is published. A 1 kHz node looks at its statuses for a change
    inside a data callback, up to 20 times a second; rosidl's KeyValue and DiagnosticStatus check every
    field they are given (about 1 us each, a hundred of them for 14 actuators) and a node's values take
    tens of microseconds to gather, so both are made only for the statuses that are sent.

    ``name``, ``level`` (bytes), ``message`` and ``hardware_id`` as DiagnosticStatus holds them;
    ``values`` the KeyValue list of the message (built once, on first use); ``key`` what a change is
    judged by: the level and the message, or the level and the ``key`` the node gave (the words of a
    message that carries a live figure, such as 'load 42.3 %', so that the figure alone is no change)."""

    __slots__ = ("name", "level", "message", "hardware_id", "key", "_items", "_values")

    def __init__(self, name: str, level: bytes, message: str, hardware_id: str,
                 items: dict[str, Any] | Callable[[], dict[str, Any]], key: Hashable = None):
        self.name, self.level, self.message, self.hardware_id = name, level, message, hardware_id
        self.key = (level, message if key is None else key)
        self._items = items
        self._values: list[KeyValue] | None = None

    @property
    def values(self) -> list[KeyValue]:
        if self._values is None:
            items = self._items() if callable(self._items) else self._items
            self._values = [kv(k, v) for k, v in items.items()]
        return self._values

    def to_msg(self) -> DiagnosticStatus:
        return DiagnosticStatus(level=self.level, name=self.name, message=self.message,
                                hardware_id=self.hardware_id, values=self.values)

    def __repr__(self) -> str:
        return f"Status({self.name!r}, {self.level!r}, {self.message!r})"


def status(node: Node, name: str, level: int | bytes, message: str,
           values: dict[str, Any] | Callable[[], dict[str, Any]] | None = None, key: Hashable = None) -> Status:
    """A status named '<node's fully qualified name>: <name>' (``/left/hardware_sim: plant``:
    /diagnostics is global, two namespaced arms must not publish the same names), hardware_id the same.

    ``level``: OK, WARN, ERROR or STALE of this module (bytes, as the message holds them) or 0..3.
    ``values``: the key-value pairs, or a function that gathers them when the status is sent.
    ``key``: what, with the level, a change is judged by (default: the message)."""
    names = _NAMES.get(node)
    if names is None:  # a node's name is fixed at its creation; asking rclpy costs ~2 us a status
        names = _NAMES[node] = {"": node.get_fully_qualified_name()}
    full = names.get(name)
    if full is None:
        full = names[name] = f"{names['']}: {name}"
    return Status(full, level if isinstance(level, bytes) else bytes([level]), message, names[""],
                  {} if values is None else values, key)


_NAMES: weakref.WeakKeyDictionary[Node, dict[str, str]] = weakref.WeakKeyDictionary()  # node: {name: full name}


class Diagnostics:
    """Publishes the statuses that ``collect()`` returns on /diagnostics: every status each ``period``
    seconds, and at once (rate-limited to 10 Hz) the statuses whose level or message (``Status.key``)
    changed when the node says something may have (``changed``). diagnostic_updater's ~1 Hz-and-on-change
    contract, with the arrays cut to what is new: a consumer keeps statuses by name (diagnostic_aggregator,
    rqt_robot_monitor, the bringup monitor).

    A period's statuses go out in slices, one array a tick (``TICK``), at most ``SLICES`` arrays: each is
    collected afresh and carries the next few statuses, so every status is published once a period. In
    one executor with a 1 kHz pipeline, a node's 14 statuses in one array hold every callback behind it
    for their gathering, KeyValues and publication (250-290 us quiet, 0.5-1 ms in the pipeline) and then
    for each subscriber's deserializing (160 us); a tick's two statuses cost about 110 us and 18 us
    (bench/bench_diagnostics.py)."""

    def __init__(self, node: Node, collect: Callable[[], list[Status]], period: float = 1.0):
        self._node = node
        self._collect = collect
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, DIAGNOSTICS)
        self._last: dict[str, Hashable] = {}  # name: key as last published
        self._last_ns = 0  # the last on-change (or whole) publication: the 100 ms window starts there
        self._pending = False  # a change came inside the window: published at the first tick after it
        tick = min(TICK, period)
        self._ticks = max(1, round(period / tick))  # ticks a period
        self._slices = min(SLICES, self._ticks)
        self._k = 0  # ticks since the period began
        self._cursor: int | None = None  # the next status of this period's round, None between rounds
        self._timer = node.create_timer(tick, self._tick)

    def publish(self, sts: list[Status] | None = None) -> None:
        """Publish ``sts``, or every status collected now, in one array."""
        if not self._node.context.ok():  # a tick racing the shutdown
            return
        if sts is None:
            sts = self._collect()
        self._last = {}
        self._last_ns = self._send(sts)
        self._pending = False

    def _send(self, sts: list[Status]) -> int:
        self._last.update((s.name, s.key) for s in sts)
        now = self._node.get_clock().now()
        self._pub.publish(DiagnosticArray(header=Header(stamp=now.to_msg()), status=[s.to_msg() for s in sts]))
        return now.nanoseconds

    def _tick(self) -> None:
        if not self._node.context.ok():
            return
        if self._pending:
            self.changed()
        self._k += 1
        if self._k >= self._ticks:
            self._k = 0
            self._cursor = 0
        if self._cursor is None:
            return
        sts = self._collect()
        size = -(-len(sts) // self._slices)
        part = sts[self._cursor:self._cursor + size]
        self._cursor += size
        if self._cursor >= len(sts):
            self._cursor = None
        if part:
            self._send(part)

    def changed(self) -> None:
        """Call when something may have changed: publishes the statuses whose level or message did, at
        most 10 times a second (a change inside that is published at the first tick after it)."""
        now = self._node.get_clock().now().nanoseconds
        if 0 <= now - self._last_ns < 100_000_000:  # (a clock that jumped back ends the window)
            self._pending = True
            return
        self._pending = False
        last = self._last
        new = [s for s in self._collect() if last.get(s.name) != s.key]
        if new and self._node.context.ok():
            self._last_ns = self._send(new)

    def destroy(self) -> None:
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
