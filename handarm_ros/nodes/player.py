"""player node: publishes a rosbag2 bag (MCAP or sqlite3, also ``ros2 bag record``'s) as it was recorded.

Each message is published raw (its recorded CDR bytes, never deserialized) at
its recorded time on a playback clock: bag time = anchor + (wall - wall at the
anchor) x ``rate``, the anchor moved by every pause, resume, rate change and
seek, so message k goes out at start + (t_k - t_first) / ``rate`` when
nothing intervenes. A message is published from a thread of its own that
sleeps until 1 ms before the due time and then waits actively, so the timing
error is the publication cost (bench/bench_bag.py measures it).

``start_offset`` skips the first seconds of the bag, ``playback_duration``
stops that many bag seconds after the start, ``delay`` waits that long (wall
time) before the first message, ``loop`` starts over at the end, ``topics``
selects (empty = every topic), ``remap`` renames (``"/from:=/to"`` entries).
``clock`` publishes the playback clock on /clock (rosgraph_msgs/Clock) from a
wall timer at ``clock_rate`` Hz, also while paused (the time then stands
still) and between sparse messages, as ``ros2 bag play --clock`` does, for
nodes with ``use_sim_time``; it never runs ahead of the next message. Each
topic is published with the QoS its publishers offered when it was recorded
(reliable unless best effort, transient local when latched).
``wait_for_subscribers`` (N) holds the first message until every topic played
has N subscribers.

Control, named as rosbag2's player services (rosbag2_interfaces is not
installable here: each takes the closest installed type): ``~/pause``,
``~/resume``, ``~/toggle_paused``, ``~/play_next`` (while paused: publish the
next message now; success False when not paused or at the end) are
std_srvs/Trigger, as their rosbag2 requests are empty; ``~/is_paused`` is a
Trigger whose ``success`` is rosbag2's ``paused``; ``~/get_rate`` a Trigger
whose ``message`` is the rate; set_rate is the ``rate`` parameter, settable at
run time (``ros2 param set /player rate 2.0``: the SetParameters reply is
SetRate's success); seek is the topic ``~/seek`` of builtin_interfaces/Time,
the type of rosbag2 Seek's request (the bag time to go on from; before the
start it goes to the start). A pause is not counted in the timing; it can
also start playback (``start_paused``). At the end (without ``loop``) the
console script exits 0; ``done`` is True.
"""
from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterable, Sequence
from typing import Any

from builtin_interfaces.msg import Time
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
from rclpy.parameter import Parameter

from ..bags import open_bag
from . import messages
from .params import Param, declare
from .qos import STREAM
from .runner import StopSignal, run
from .recorder import message_class

PARAMS = (
    Param("bag", "", "bag folder (or .mcap file) to play", read_only=True),
    Param("rate", 1.0, "playback speed factor (settable at run time: rosbag2's set_rate)", range=(0.001, 1000.0)),
    Param("start_offset", 0.0, "skip this many seconds from the bag's first message", range=(0.0, 1e9),
          read_only=True),
    Param("playback_duration", 0.0, "play this many bag seconds from the start (0 = to the end)",
          range=(0.0, 1e9), read_only=True),
    Param("delay", 0.0, "wait this many seconds (wall time) before the first message", range=(0.0, 1e6),
          read_only=True),
    Param("loop", False, "start over at the end", read_only=True),
    Param("topics", [""], "topics to play (empty = all)", read_only=True),
    Param("remap", [""], "topic renames, each '/from:=/to'", read_only=True),
    Param("clock", False, "publish the bag's time on /clock", read_only=True),
    Param("clock_rate", 100.0, "rate of /clock (Hz), from a wall timer", range=(0.1, 10000.0), read_only=True),
    Param("start_paused", False, "wait for ~/resume before the first message", read_only=True),
    Param("wait_for_subscribers", 0, "before the first message, wait until each topic played has this many "
          "subscribers (a recorder started alongside then misses nothing)", range=(0, 1000), read_only=True),
)

SPIN_AHEAD = 1e-3  # s: sleep until this long before a message is due, then wait actively


def qos_of(records: Sequence[dict[str, Any]]) -> QoSProfile:
    """The profile to publish with, from the recorded offered profiles."""
    reliable = all(r.get("reliability") != "best_effort" for r in records)
    latched = bool(records) and all(r.get("durability") == "transient_local" for r in records)
    depth = max([int(r.get("depth", 10)) for r in records] + [10])
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def parse_remaps(entries: Iterable[str]) -> dict[str, str]:
    out = {}
    for e in entries:
        if not e:
            continue
        src, sep, dst = e.partition(":=")
        if not sep or not src or not dst:
            raise ValueError(f"parameter remap: {e!r} is not '/from:=/to'")
        out[src] = dst
    return out


class PlaybackClock:
    """Bag time of the wall clock: ``anchor_ns + (now - anchor_wall) * rate`` while
    playing, ``anchor_ns`` while paused. Every change moves the anchor to now,
    so the bag time is continuous through pauses and rate changes."""

    def __init__(self, start_ns: int, rate: float, paused: bool):
        self.lock = threading.Condition()
        self.anchor_ns, self.anchor_wall = int(start_ns), time.monotonic()
        self.rate, self.paused = float(rate), bool(paused)
        self.held = True  # until playback starts (subscribers, delay): the time stands still
        self.generation = 0  # bumped by a seek: the player starts reading again from anchor_ns

    def start(self) -> None:
        with self.lock:
            self.held, self.anchor_wall = False, time.monotonic()
            self.lock.notify_all()

    def now_ns(self, wall: float | None = None) -> int:
        if self.paused or self.held:
            return self.anchor_ns
        wall = time.monotonic() if wall is None else wall
        return self.anchor_ns + round((wall - self.anchor_wall) * self.rate * 1e9)

    def due(self, t_ns: int) -> float:
        """The wall time at which bag time ``t_ns`` comes (playing)."""
        return self.anchor_wall + (t_ns - self.anchor_ns) * 1e-9 / self.rate

    def _move(self, **kw: float) -> None:
        now = time.monotonic()
        self.anchor_ns, self.anchor_wall = self.now_ns(now), now
        for k, v in kw.items():
            setattr(self, k, v)
        self.lock.notify_all()

    def set_paused(self, paused: bool) -> None:
        with self.lock:
            self._move(paused=bool(paused))

    def set_rate(self, rate: float) -> None:
        with self.lock:
            self._move(rate=float(rate))

    def seek(self, t_ns: int) -> None:
        with self.lock:
            self._move()
            self.anchor_ns = int(t_ns)
            self.generation += 1
            self.lock.notify_all()

    def step_to(self, t_ns: int) -> None:
        """While paused: stand at ``t_ns`` (play_next)."""
        with self.lock:
            self.anchor_ns, self.anchor_wall = max(self.anchor_ns, int(t_ns)), time.monotonic()


class Player(Node):
    def __init__(self, **kwargs: Any):
        super().__init__("player", **kwargs)
        p = declare(self, PARAMS)
        if not p["bag"]:
            raise ValueError("parameter bag: give the bag to play (-p bag:=PATH)")
        self.bag = open_bag(p["bag"])
        for problem in self.bag.problems:
            self.get_logger().warning(problem)
        self.loop, self.clock_on = p["loop"], p["clock"]
        self.delay = p["delay"]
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
        self.clock_pub = self.create_publisher(Clock, "/clock", STREAM) if self.clock_on else None
        first = next(iter(self.bag.messages(topics=list(self.pubs))), None)  # reads one chunk, not the bag
        self.start_ns = (first.t_ns if first else 0) + round(p["start_offset"] * 1e9)
        self.end_ns = self.start_ns + round(p["playback_duration"] * 1e9) if p["playback_duration"] else None
        self.clock = PlaybackClock(self.start_ns, p["rate"], p["start_paused"])
        self.next_ns: int | None = self.start_ns  # the next message's time: /clock never passes it
        self.published = 0
        self.lateness: list[float] = []  # s each message went out after its due time (bounded below)
        self.done = False
        self.error: str | None = None
        self._stop = threading.Event()
        self._play_next = 0  # requests waiting
        self._stepped = threading.Event()
        self._step_ok = False
        self.wait_for = int(p["wait_for_subscribers"])
        self.add_on_set_parameters_callback(self._on_rate)
        self.create_service(Trigger, "~/pause", self._pause)
        self.create_service(Trigger, "~/resume", self._resume_srv)
        self.create_service(Trigger, "~/toggle_paused", self._toggle)
        self.create_service(Trigger, "~/is_paused", self._is_paused)
        self.create_service(Trigger, "~/get_rate", self._get_rate)
        self.create_service(Trigger, "~/play_next", self._play_next_srv)
        self.create_subscription(Time, "~/seek", self._seek, 10)
        if self.clock_pub is not None:
            self._clock_timer = threading.Thread(target=self._clock_loop, args=(1.0 / p["clock_rate"],),
                                                 name="player clock", daemon=True)
            self._clock_timer.start()
        self._thread = threading.Thread(target=self._play, name="player", daemon=True)
        self._thread.start()

    @property
    def paused(self) -> bool:
        return self.clock.paused

    @property
    def rate(self) -> float:
        return self.clock.rate

    # ----------------------------------------------------------------- control

    def _pause(self, request: Any, response: Any) -> Any:
        response.success, response.message = not self.paused, "paused" if not self.paused else "already paused"
        self.clock.set_paused(True)
        return response

    def _resume_srv(self, request: Any, response: Any) -> Any:
        response.success, response.message = self.paused, "resumed" if self.paused else "not paused"
        self.clock.set_paused(False)
        return response

    def _toggle(self, request: Any, response: Any) -> Any:
        self.clock.set_paused(not self.paused)
        response.success, response.message = True, "paused" if self.paused else "resumed"
        return response

    def _is_paused(self, request: Any, response: Any) -> Any:
        response.success, response.message = self.paused, "paused" if self.paused else "playing"
        return response

    def _get_rate(self, request: Any, response: Any) -> Any:
        response.success, response.message = True, repr(self.rate)
        return response

    def _on_rate(self, changes: list[Parameter]) -> SetParametersResult:
        for c in changes:
            if c.name == "rate":
                if not (isinstance(c.value, float) and c.value > 0):
                    return SetParametersResult(successful=False, reason=f"rate must be > 0, got {c.value!r}")
                self.clock.set_rate(c.value)
        return SetParametersResult(successful=True)

    def _seek(self, msg: Time) -> None:
        t_ns = max(self.start_ns, messages.stamp_to_ns(msg))
        self.get_logger().info(f"seek to {t_ns * 1e-9:.9f} s")
        self.clock.seek(t_ns)

    def _play_next_srv(self, request: Any, response: Any) -> Any:
        if not self.paused or self.done:
            response.success, response.message = False, "not paused" if not self.paused else "at the end"
            return response
        self._stepped.clear()
        with self.clock.lock:
            self._play_next += 1
            self.clock.lock.notify_all()
        # the play thread publishes it at once; a bag read that takes long answers False
        response.success = self._stepped.wait(5.0) and self._step_ok
        response.message = "published the next message" if response.success else "no next message"
        return response

    # ----------------------------------------------------------------- clock

    def _clock_loop(self, period: float) -> None:
        pub = self.clock_pub
        if pub is None:
            return
        nxt = time.monotonic()
        while not self._stop.is_set() and not self.done:
            t = self.clock.now_ns()
            if self.next_ns is not None:
                t = min(t, self.next_ns)
            pub.publish(Clock(clock=messages.ns_to_stamp(t)))
            nxt += period
            self._stop.wait(max(0.0, nxt - time.monotonic()))

    # ----------------------------------------------------------------- playback

    def _play(self) -> None:
        try:
            if self.wait_for:
                waiting = [n for n, pub in self.pubs.items() if pub.get_subscription_count() < self.wait_for]
                if waiting:
                    self.get_logger().info(f"waiting for {self.wait_for} subscriber(s) on {', '.join(waiting)}")
                while any(pub.get_subscription_count() < self.wait_for for pub in self.pubs.values()):
                    if self._stop.wait(0.02):
                        return
            if self.delay and self._stop.wait(self.delay):
                return
            self.clock.start()
            while not self._stop.is_set():
                self._play_once()
                if not self.loop or self._stop.is_set():
                    break
                self.clock.seek(self.start_ns)
        except Exception as exc:  # noqa: BLE001 -- a bag that turns out damaged midway: say so, keep the node alive
            self.error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            self.get_logger().error(f"playback stopped: {self.error}")
        self.done = True
        self._stepped.set()
        self.get_logger().info(f"played {self.published} messages")

    def _play_once(self) -> None:
        """One pass from the clock's anchor to the end; a seek starts the pass again from the new time."""
        topics = list(self.pubs)
        clock = self.clock
        while True:
            generation = clock.generation
            for rec in self.bag.messages(topics=topics, start_ns=clock.anchor_ns):
                if self.end_ns is not None and rec.t_ns > self.end_ns:
                    break
                self.next_ns = rec.t_ns
                outcome = self._wait_due(rec.t_ns, generation)
                if outcome == "stop":
                    return
                if outcome == "seek":
                    break
                self.pubs[rec.topic].publish(rec.data)
                if outcome == "step":
                    clock.step_to(rec.t_ns)
                    self._step_ok = True
                    self._stepped.set()
                elif len(self.lateness) < 1_000_000:
                    self.lateness.append(time.monotonic() - clock.due(rec.t_ns))
                self.published += 1
            else:
                self.next_ns = None
                self._step_ok = False
                self._stepped.set()
                return
            if clock.generation == generation:  # the duration reached
                self.next_ns = None
                return

    def _wait_due(self, t_ns: int, generation: int) -> str:
        """Wait until bag time ``t_ns`` comes: 'due', 'step' (play_next), 'seek' or 'stop'."""
        clock = self.clock
        while True:
            with clock.lock:
                if self._stop.is_set():
                    return "stop"
                if clock.generation != generation:
                    return "seek"
                if clock.paused:
                    if self._play_next:
                        self._play_next -= 1
                        return "step"
                    clock.lock.wait(0.1)
                    continue
                left = clock.due(t_ns) - time.monotonic()
                if left > SPIN_AHEAD:
                    clock.lock.wait(left - SPIN_AHEAD)  # woken early by a pause, a rate change or a seek
                    continue
            if left <= 0:
                return "due"
            while time.monotonic() < clock.due(t_ns):  # the last millisecond, actively
                if clock.paused or clock.generation != generation:
                    break
            else:
                return "due"

    def destroy_node(self) -> None:
        self._stop.set()
        with self.clock.lock:
            self.clock.lock.notify_all()
        self._thread.join(timeout=5.0)
        return super().destroy_node()


def _serve(executor: Executor, node: Player, stop: StopSignal) -> int:
    """Spin until the bag has been played (or a signal); exit 1 if it could not be."""
    import rclpy

    while not stop.stop and rclpy.ok() and not node.done:
        executor.spin_once(timeout_sec=0.1)
    if node.error:
        print(f"player: error: {node.error}", file=sys.stderr)
        return 1
    return 0


def main(args: list[str] | None = None) -> int:
    from rclpy.executors import SingleThreadedExecutor

    return run(Player, args, SingleThreadedExecutor, serve=_serve)


if __name__ == "__main__":
    sys.exit(main())
