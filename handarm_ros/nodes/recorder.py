"""recorder node: the suite's topics into a rosbag2 bag (MCAP by default), as ``ros2 bag record`` would.

Subscriptions are raw: the CDR bytes go from the middleware into the bag as
they came, never deserialized (bench/bench_bag.py). Each topic is recorded
with its type, the QoS its publishers offer and its message definition
(:mod:`handarm_ros.bags`). Topics of ``topics`` that are not there yet are
picked up when they appear (checked every ``discovery_period`` s), with the
QoS their publishers offer: reliable unless one of them is best effort,
transient local when all of them are (a latched /robot_description is then
recorded even when it was published before the recorder started).

The selection is rosbag2's (RecordOptions): ``topics`` by name, ``regex``
(re.search on the full name), ``all_topics`` (hidden ones, a name part
starting with '_', only with ``include_hidden_topics``), less
``exclude_regex`` and ``exclude_topics``; with ``all_topics`` or ``regex`` the
default suite list is not added. Services, each std_srvs/Trigger where
rosbag2_interfaces (not installable here) has its own empty request:
``~/pause``, ``~/resume`` (messages received while paused are dropped, as
rosbag2 does; ``start_paused`` starts so), ``~/is_paused`` (success = paused)
and ``~/split_bagfile`` (a new MCAP file now).

SIGINT and SIGTERM stop it cleanly: the spin ends between callbacks, the
messages that are already waiting in the subscriptions' queues are taken
too, and the bag is closed (every message received is in it; the last line
says how many). A bag cut short by SIGKILL keeps every message received
before the last flush (every ``flush_period`` s: the MCAP chunk in progress is
written out, the sqlite3 transaction committed), ``handarm info`` says it was
cut short and ``handarm reindex`` makes it whole.
"""
from __future__ import annotations

import importlib
import re
import sys
import time
from datetime import datetime
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_endpoint_info import TopicEndpointInfo
from std_srvs.srv import Trigger

from ..bags import COMPRESSIONS, STORAGES, BagError, BagWriter
from ..bags.types import qos_record
from .params import Param, declare
from .qos import (ACTUATOR_EFFORTS, ACTUATOR_STATES, DIAGNOSTICS_TOPIC, JOINT_REACTIONS, JOINT_STATES, MARKERS,
                  POINT_STATES, ROBOT_DESCRIPTION, ROBOT_JOINT_COMMAND, ROBOT_JOINT_STATES, SETPOINT, TIP_WRENCH,
                  WRENCH_MARKERS)
from .runner import StopSignal, run, spin

SUITE_TOPICS = (
    SETPOINT, ACTUATOR_STATES, ACTUATOR_EFFORTS, JOINT_STATES,
    POINT_STATES, POINT_STATES + "/names", JOINT_REACTIONS, JOINT_REACTIONS + "/names",
    MARKERS, WRENCH_MARKERS, *(TIP_WRENCH.format(d) for d in range(1, 6)),
    ROBOT_DESCRIPTION, ROBOT_JOINT_COMMAND, ROBOT_JOINT_STATES, DIAGNOSTICS_TOPIC,
    "/clock", "trajectory_generator/goal",
)

PARAMS = (
    Param("topics", list(SUITE_TOPICS), "topics to record (relative names take the node's namespace)",
          read_only=True),
    Param("all_topics", False, "record every topic there is (rosbag2's --all)", read_only=True),
    Param("include_hidden_topics", False, "with all_topics or regex, also topics with a name part starting "
          "with '_'", read_only=True),
    Param("regex", "", "record the topics whose full name matches this regular expression (re.search)",
          read_only=True),
    Param("exclude_regex", "", "do not record the topics whose full name matches this regular expression",
          read_only=True),
    Param("exclude_topics", [""], "do not record these topics", read_only=True),
    Param("start_paused", False, "start paused: nothing is written until ~/resume", read_only=True),
    Param("output", "", "bag folder to create ('' = handarm_YYYY_MM_DD-HH_MM_SS in the working directory)",
          read_only=True),
    Param("storage", "mcap", "storage of the bag", choices=STORAGES, read_only=True),
    Param("compression", "none", "chunk compression (mcap: zstd or lz4; sqlite3: zstd per message)",
          choices=COMPRESSIONS, read_only=True),
    Param("max_bag_size", 0, "start a new file once the file holds this many bytes (0 = never; mcap only)",
          range=(0, 2**62), read_only=True),
    Param("max_bag_duration", 0.0, "start a new file after this many seconds (0 = never; mcap only)",
          range=(0.0, 1e9), read_only=True),
    Param("flush_period", 1.0, "write out the chunk in progress (mcap) or commit (sqlite3) this often (s): "
          "what a crash may lose",
          range=(0.01, 3600.0), read_only=True),
    Param("discovery_period", 0.5, "look for the topics not yet recorded this often (s)",
          range=(0.05, 60.0), read_only=True),
)


def message_class(type_name: str) -> Any:
    """The rclpy message class of 'pkg/msg/Name' (None if its package is not installed)."""
    pkg, _, name = type_name.split("/") if type_name.count("/") == 2 else ("", "", "")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError, ValueError):
        return None


def offered_qos(infos: Sequence[TopicEndpointInfo]) -> tuple[QoSProfile, list[dict[str, Any]]]:
    """The QoS to subscribe with, and the offered profiles as bag records, from
    the publishers' endpoint infos (rosbag2's adaptation: reliable unless one is
    best effort, transient local only when all are)."""
    records = []
    reliable, latched = True, bool(infos)
    for i in infos:
        q = i.qos_profile
        reliable &= q.reliability == ReliabilityPolicy.RELIABLE
        latched &= q.durability == DurabilityPolicy.TRANSIENT_LOCAL
        records.append(qos_record(
            history=q.history.name.lower(), depth=q.depth, reliability=q.reliability.name.lower(),
            durability=q.durability.name.lower(), deadline_ns=q.deadline.nanoseconds,
            lifespan_ns=q.lifespan.nanoseconds, liveliness=q.liveliness.name.lower(),
            lease_ns=q.liveliness_lease_duration.nanoseconds,
            avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions))
    # Keep-all: a reliable publisher then waits for the recorder rather than the
    # reader's queue dropping the oldest message of a burst.
    profile = QoSProfile(history=HistoryPolicy.KEEP_ALL if reliable else HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
    return profile, records


def default_output() -> str:
    return datetime.now().strftime("handarm_%Y_%m_%d-%H_%M_%S")


def is_hidden(topic: str) -> bool:
    """A hidden topic, as rclpy's topic_or_service_is_hidden: a name part starting with '_'."""
    return any(part.startswith("_") for part in topic.split("/"))


class TopicSelection:
    """Which topics to take, as rosbag2's RecordOptions choose them: the names of
    ``topics``, or every topic (``all_topics``), or those matching ``regex``;
    hidden ones only with ``include_hidden``; less ``exclude_regex`` and
    ``exclude_topics``. A bad regular expression raises ValueError naming it."""

    def __init__(self, topics: Iterable[str] = (), *, all_topics: bool = False, regex: str = "",
                 exclude_regex: str = "", exclude_topics: Iterable[str] = (), include_hidden: bool = False):
        self.names = set(topics)
        self.all, self.include_hidden = bool(all_topics), bool(include_hidden)
        self.excluded = set(exclude_topics)
        try:
            self.regex = re.compile(regex) if regex else None
            self.exclude = re.compile(exclude_regex) if exclude_regex else None
        except re.error as exc:
            raise ValueError(f"parameter regex / exclude_regex: {exc}") from None

    @property
    def open_ended(self) -> bool:
        """Whether topics beyond a fixed list can match (the discovery then never ends)."""
        return self.all or self.regex is not None

    def __call__(self, topic: str) -> bool:
        if topic in self.excluded or (self.exclude is not None and self.exclude.search(topic)):
            return False
        if topic in self.names:
            return True
        if is_hidden(topic) and not self.include_hidden:
            return False
        return self.all or (self.regex is not None and self.regex.search(topic) is not None)


class TopicDiscovery:
    """Raw subscriptions to the ``wanted`` topics of ``node`` (a list of names, or a
    :class:`TopicSelection`) as their publishers appear: ``on_new(topic,
    type_name, offered_qos_records)`` returns the callback of the CDR bytes (the
    recorder writes them into the bag, live_view forwards them to Foxglove), or
    None to leave the topic out."""

    def __init__(self, node: Node, wanted: TopicSelection | Iterable[str],
                 on_new: Callable[[str, str, list[dict[str, Any]]], Callable[[bytes], None] | None]):
        self.node, self.on_new = node, on_new
        self.select = wanted if isinstance(wanted, TopicSelection) else TopicSelection(wanted)
        self.wanted = sorted(self.select.names)
        self.subs: dict[str, object] = {}
        self.skipped: set[str] = set()

    def discover(self) -> None:
        """Subscribe to the wanted topics that now have publishers."""
        if not self.select.open_ended and len(self.subs) + len(self.skipped) >= len(self.wanted):
            return
        node = self.node
        for topic, type_names in node.get_topic_names_and_types():
            if topic in self.subs or topic in self.skipped or not self.select(topic):
                continue
            infos = node.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            type_name = type_names[0]
            cls = message_class(type_name)
            if cls is None:
                self.skipped.add(topic)
                node.get_logger().warning(f"not taking {topic}: its type {type_name} is not installed")
                continue
            profile, records = offered_qos(infos)
            callback = self.on_new(topic, type_name, records)
            if callback is None:
                self.skipped.add(topic)
                continue
            self.subs[topic] = node.create_subscription(cls, topic, callback, profile, raw=True)
            node.get_logger().info(f"subscribed to {topic} ({type_name})")


class Recorder(Node):
    """Raw subscriptions on the selected topics into one bag at ``output``."""

    def __init__(self, **kwargs: Any):
        super().__init__("recorder", **kwargs)
        p = declare(self, PARAMS)
        self.output = Path(p["output"] or default_output()).absolute()
        open_ended = p["all_topics"] or p["regex"]
        names = [] if open_ended and list(p["topics"]) == list(SUITE_TOPICS) else p["topics"]
        self.select = TopicSelection(
            {self.resolve_topic_name(t) for t in names if t}, all_topics=p["all_topics"], regex=p["regex"],
            exclude_regex=p["exclude_regex"], exclude_topics={self.resolve_topic_name(t) for t in p["exclude_topics"]
                                                              if t},
            include_hidden=p["include_hidden_topics"])
        self.wanted = sorted(self.select.names)
        self.writer = BagWriter(self.output, storage=p["storage"], compression=p["compression"],
                                split_size=int(p["max_bag_size"]),
                                split_duration_ns=int(p["max_bag_duration"] * 1e9))
        self.count = 0
        self.dropped = 0  # received while paused
        self.paused = bool(p["start_paused"])
        self.discovery = TopicDiscovery(self, self.select, self._new_topic)
        self.subs = self.discovery.subs
        self._flush_timer = self.create_timer(p["flush_period"], self.writer.flush)
        self._discover_timer = self.create_timer(p["discovery_period"], self.discovery.discover)
        self.create_service(Trigger, "~/pause", self._pause)
        self.create_service(Trigger, "~/resume", self._resume)
        self.create_service(Trigger, "~/is_paused", self._is_paused)
        self.create_service(Trigger, "~/split_bagfile", self._split)
        what = ("every topic" if p["all_topics"] else
                f"the topics matching {p['regex']!r}" + (f" and {len(self.wanted)} more" if self.wanted else "")
                if p["regex"] else f"{len(self.wanted)} topics")
        self.get_logger().info(f"recording {what} into {self.output}" + (" (paused)" if self.paused else ""))
        self.discovery.discover()

    def _new_topic(self, topic: str, type_name: str, records: list[dict[str, Any]]) -> Callable[[bytes], None] | None:
        try:
            tid = self.writer.add_topic(topic, type_name, records)
        except BagError as exc:  # a type the storage cannot take: the other topics are recorded all the same
            self.get_logger().warning(f"not recording {topic}: {exc}")
            return None
        writer, clock = self.writer, self.get_clock()

        def on_message(data: bytes) -> None:
            if self.paused:
                self.dropped += 1
                return
            writer.write(tid, clock.now().nanoseconds, data)
            self.count += 1

        return on_message

    def _pause(self, request: Any, response: Any) -> Any:
        response.success, response.message = not self.paused, "paused" if not self.paused else "already paused"
        self.paused = True
        return response

    def _resume(self, request: Any, response: Any) -> Any:
        response.success, response.message = self.paused, "resumed" if self.paused else "not paused"
        self.paused = False
        return response

    def _is_paused(self, request: Any, response: Any) -> Any:
        response.success, response.message = self.paused, "paused" if self.paused else "recording"
        return response

    def _split(self, request: Any, response: Any) -> Any:
        try:
            name = self.writer.split()
        except BagError as exc:
            response.success, response.message = False, str(exc)
        else:
            response.success, response.message = True, f"now writing {name}"
        return response

    def close(self) -> Path:
        return self.writer.close()

    def destroy_node(self) -> None:
        self.close()
        return super().destroy_node()


def drain(executor: Executor, node: Recorder, idle: float = 0.1, most: float = 10.0) -> None:
    """Take what is already waiting in the subscriptions: spin until ``idle`` s
    pass without a message (at most ``most`` s). One spin_once runs one callback,
    which may be a timer: only a quiet ``idle`` span ends the drain."""
    now = time.monotonic()
    end, quiet_since, seen = now + most, now, node.count
    while time.monotonic() < end and time.monotonic() - quiet_since < idle:
        executor.spin_once(timeout_sec=idle / 4)
        if node.count != seen:
            seen, quiet_since = node.count, time.monotonic()


def _serve(executor: Executor, node: Recorder, stop: StopSignal) -> None:
    spin(executor, stop)
    drain(executor, node)


def _finish(node: Recorder) -> None:
    path = node.close()
    print(f"recorder: closed {path}: {node.count} messages", flush=True)


def main(args: list[str] | None = None) -> int:
    # One thread and no EventsExecutor: the drain needs spin_once to return after a wait with nothing to do.
    from rclpy.executors import SingleThreadedExecutor

    return run(Recorder, args, SingleThreadedExecutor, serve=_serve, finish=_finish)


if __name__ == "__main__":
    sys.exit(main())
