"""player node: publishes a rosbag2 bag (MCAP or sqlite3, also ``ros2 bag record``'s) as it was recorded.

Each message is published raw (its recorded CDR bytes, never deserialized) at
its recorded time relative to the first message played: wall time =
start + (t - t_first) / ``rate``. A message is published from a thread of its
own that sleeps until 1 ms before the due time and then waits actively, so the
timing error is the publication cost (bench/bench_bag.py measures it).

``start_offset`` skips the first seconds of the bag, ``loop`` starts over at
the end, ``topics`` selects (empty = every topic), ``remap`` renames
(``"/from:=/to"`` entries), ``clock`` publishes the bag's time on /clock
(rosgraph_msgs/Clock, at most ``clock_rate`` times a second and before each
message) for nodes with ``use_sim_time``. Each topic is published with the QoS
its publishers offered when it was recorded (reliable unless best effort,
transient local when latched). ``~/pause`` and ``~/resume`` (std_srvs/Trigger)
hold and continue playback: the pause is not counted in the timing; a pause
can also start it (``start_paused``), or ``wait_for_subscribers`` (N) holds the
first message until every topic played has N subscribers. At the end (without ``loop``) the
console script exits 0; ``done`` is True.
"""
from __future__ import annotations

import sys
import threading
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from ..bags import open_bag
from . import common, messages
from .common import Param
from .recorder import message_class

PARAMS = (
    Param("bag", "", "bag folder (or .mcap file) to play", read_only=True),
    Param("rate", 1.0, "playback speed factor", range=(0.001, 1000.0), read_only=True),
    Param("start_offset", 0.0, "skip this many seconds from the bag's first message", range=(0.0, 1e9),
          read_only=True),
    Param("loop", False, "start over at the end", read_only=True),
    Param("topics", [""], "topics to play (empty = all)", read_only=True),
    Param("remap", [""], "topic renames, each '/from:=/to'", read_only=True),
    Param("clock", False, "publish the bag's time on /clock", read_only=True),
    Param("clock_rate", 100.0, "largest /clock rate (Hz)", range=(1.0, 10000.0), read_only=True),
    Param("start_paused", False, "wait for ~/resume before the first message", read_only=True),
    Param("wait_for_subscribers", 0, "before the first message, wait until each topic played has this many "
          "subscribers (a recorder started alongside then misses nothing)", range=(0, 1000), read_only=True),
)

SPIN_AHEAD = 1e-3  # s: sleep until this long before a message is due, then wait actively


def qos_of(records) -> QoSProfile:
    """The profile to publish with, from the recorded offered profiles."""
    reliable = all(r.get("reliability") != "best_effort" for r in records)
    latched = bool(records) and all(r.get("durability") == "transient_local" for r in records)
    depth = max([int(r.get("depth", 10)) for r in records] + [10])
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def parse_remaps(entries) -> dict[str, str]:
    out = {}
    for e in entries:
        if not e:
            continue
        src, sep, dst = e.partition(":=")
        if not sep or not src or not dst:
            raise ValueError(f"parameter remap: {e!r} is not '/from:=/to'")
        out[src] = dst
    return out


class Player(Node):
    def __init__(self, **kwargs):
        super().__init__("player", **kwargs)
        p = common.declare(self, PARAMS)
        if not p["bag"]:
            raise ValueError("parameter bag: give the bag to play (-p bag:=PATH)")
        self.bag = open_bag(p["bag"])
        for problem in self.bag.problems:
            self.get_logger().warning(problem)
        self.rate, self.loop, self.clock_on = p["rate"], p["loop"], p["clock"]
        self.clock_period = 1.0 / p["clock_rate"]
        remaps = parse_remaps(p["remap"])
        selected = [t for t in p["topics"] if t]
        unknown = [t for t in selected if t not in self.bag.topic_types]
        if unknown:
            raise ValueError(f"parameter topics: {', '.join(unknown)} not in the bag "
                             f"(it has {', '.join(sorted(self.bag.topic_types))})")
        self.pubs = {}
        for t in self.bag.meta.topics:
            if selected and t.name not in selected:
                continue
            cls = message_class(t.type)
            if cls is None:
                self.get_logger().warning(f"not playing {t.name}: its type {t.type} is not installed")
                continue
            self.pubs[t.name] = self.create_publisher(cls, remaps.get(t.name, t.name), qos_of(t.qos))
        self.clock_pub = self.create_publisher(Clock, "/clock", common.STREAM) if self.clock_on else None
        first = next(iter(self.bag.messages(topics=list(self.pubs))), None)  # reads one chunk, not the bag
        self.start_ns = (first.t_ns if first else 0) + round(p["start_offset"] * 1e9)
        self.published = 0
        self.lateness: list[float] = []  # s each message went out after its due time (bounded below)
        self.done = False
        self.error: str | None = None
        self._resume = threading.Event()
        if not p["start_paused"]:
            self._resume.set()
        self._stop = threading.Event()
        self.wait_for = int(p["wait_for_subscribers"])
        self.create_service(Trigger, "~/pause", self._pause)
        self.create_service(Trigger, "~/resume", self._resume_srv)
        self._thread = threading.Thread(target=self._play, name="player", daemon=True)
        self._thread.start()

    @property
    def paused(self) -> bool:
        return not self._resume.is_set()

    def _pause(self, request, response):
        response.success, response.message = not self.paused, "paused" if not self.paused else "already paused"
        self._resume.clear()
        return response

    def _resume_srv(self, request, response):
        response.success, response.message = self.paused, "resumed" if self.paused else "not paused"
        self._resume.set()
        return response

    def _play(self) -> None:
        try:
            if self.wait_for:
                waiting = [n for n, pub in self.pubs.items() if pub.get_subscription_count() < self.wait_for]
                if waiting:
                    self.get_logger().info(f"waiting for {self.wait_for} subscriber(s) on {', '.join(waiting)}")
                while any(pub.get_subscription_count() < self.wait_for for pub in self.pubs.values()):
                    if self._stop.wait(0.02):
                        return
            while not self._stop.is_set():
                self._play_once()
                if not self.loop:
                    break
        except Exception as exc:  # noqa: BLE001 -- a bag that turns out damaged midway: say so, keep the node alive
            self.error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self.get_logger().error(f"playback stopped: {self.error}")
        self.done = True
        self.get_logger().info(f"played {self.published} messages")

    def _play_once(self) -> None:
        topics = list(self.pubs)
        t0_wall = None
        last_clock = -1.0
        for rec in self.bag.messages(topics=topics, start_ns=self.start_ns):
            if self._stop.is_set():
                return
            if not self._resume.is_set():
                paused_at = time.monotonic()
                while not self._resume.wait(0.1):
                    if self._stop.is_set():
                        return
                if t0_wall is not None:
                    t0_wall += time.monotonic() - paused_at
            if t0_wall is None:
                t0_wall = time.monotonic()
            due = t0_wall + (rec.t_ns - self.start_ns) * 1e-9 / self.rate
            while True:
                left = due - time.monotonic()
                if left <= 0:
                    break
                if left > SPIN_AHEAD and self._stop.wait(left - SPIN_AHEAD):
                    return
            now = time.monotonic()
            if self.clock_pub is not None and now - last_clock >= self.clock_period:
                self.clock_pub.publish(Clock(clock=messages.ns_to_stamp(rec.t_ns)))
                last_clock = now
            self.pubs[rec.topic].publish(rec.data)
            if len(self.lateness) < 1_000_000:
                self.lateness.append(time.monotonic() - due)
            self.published += 1

    def destroy_node(self):
        self._stop.set()
        self._resume.set()
        self._thread.join(timeout=5.0)
        return super().destroy_node()


def _serve(executor, node: "Player", stop) -> int:
    """Spin until the bag has been played (or a signal); exit 1 if it could not be."""
    import rclpy

    while not stop.stop and rclpy.ok() and not node.done:
        executor.spin_once(timeout_sec=0.1)
    if node.error:
        print(f"player: error: {node.error}", file=sys.stderr)
        return 1
    return 0


def main(args=None) -> int:
    from rclpy.executors import SingleThreadedExecutor

    return common.run(Player, args, SingleThreadedExecutor, serve=_serve)


if __name__ == "__main__":
    sys.exit(main())
