"""live_view's topic selection and its time: every topic by default (the suite's and any other), a
regex, and the `time` capability carrying /clock, seen by a WebSocket client speaking Foxglove's
protocol (foxglove.sdk.v1)."""
import json
import struct
import time

from _ros import params
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from websockets.sync.client import connect

from handarm_ros.nodes.qos import LATCHED
from handarm_ros.nodes.live_view import LiveView

SUBPROTOCOL = "foxglove.sdk.v1"


def _session(ros, live, until, timeout=30.0):
    """Frames from a client until ``until(server_info, advertised, times)`` holds; returns them."""
    info, advertised, times = None, {}, []
    with connect(f"ws://127.0.0.1:{live.port}", subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
        deadline = time.monotonic() + timeout
        while not (info is not None and until(info, advertised, times)):
            assert time.monotonic() < deadline, f"timed out: {sorted(advertised)}, {times[-3:]}"
            ros.executor.spin_once(timeout_sec=0.01)
            try:
                frame = ws.recv(timeout=0.02)
            except TimeoutError:
                continue
            if isinstance(frame, bytes):
                if frame[0] == 0x02:  # Time
                    times.append(struct.unpack_from("<Q", frame, 1)[0])
                continue
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                info = msg
            elif msg["op"] == "advertise":
                advertised.update({c["topic"]: c for c in msg["channels"]})
    return info, advertised, times


def test_every_topic_by_default_and_the_time_of_clock(ros):
    live = ros.add(LiveView(context=ros.context, parameter_overrides=params(port=0, discovery_period=0.05)))
    other = ros.helper.create_publisher(String, "/not/of/the/suite", LATCHED)
    other.publish(String(data="x"))
    clock = ros.helper.create_publisher(Clock, "/clock", 10)
    ros.spin_until(lambda: "/not/of/the/suite" in live.channels, 20, "live_view to take any topic")

    def until(info, advertised, times):
        clock.publish(Clock(clock=Time(sec=42, nanosec=5)))
        return "/not/of/the/suite" in advertised and 42_000_000_005 in times

    info, advertised, times = _session(ros, live, until)
    assert "time" in info["capabilities"]
    ch = advertised["/not/of/the/suite"]
    assert ch["schemaName"] == "std_msgs/msg/String" and ch["schemaEncoding"] == "ros2msg"
    assert "string data" in ch["schema"]


def test_regex_selects_and_without_clock_the_node_time_is_broadcast(ros):
    live = ros.add(LiveView(context=ros.context, parameter_overrides=params(
        port=0, discovery_period=0.05, regex="^/keep/")))
    keep = ros.helper.create_publisher(String, "/keep/this", LATCHED)
    drop = ros.helper.create_publisher(String, "/drop/that", LATCHED)
    keep.publish(String(data="a"))
    drop.publish(String(data="b"))
    ros.spin_until(lambda: "/keep/this" in live.channels, 20, "the regex topic")
    ros.spin_until(lambda: drop.get_subscription_count() == 0 and keep.get_subscription_count() == 1, 5,
                   "matching settled")
    before = time.time_ns()
    info, advertised, times = _session(ros, live, lambda i, a, t: "/keep/this" in a and len(t) >= 2)
    assert set(advertised) == {"/keep/this"} and set(live.channels) == {"/keep/this"}
    assert all(t >= before - 1_000_000_000 for t in times)  # the node's (wall) clock: no /clock here
