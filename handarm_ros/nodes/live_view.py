"""live_view node: the suite's topics served to the Foxglove app over its WebSocket protocol, live.

For users without a ROS install on their own computer: open Foxglove, "Open
connection", Foxglove WebSocket, ``ws://HOST:PORT`` (default
``ws://127.0.0.1:8765``). Every topic there is (hidden ones aside), or those
of ``topics`` and those matching ``regex``, less ``exclude_regex``, is
subscribed raw as it appears (as the recorder does), and each message's CDR bytes are forwarded unchanged on a
Foxglove channel with message encoding ``cdr`` and the type's ``ros2msg``
schema (:mod:`handarm_ros.bags.types`: the installed definition; a type
without one gets no schema), so the app decodes and plots it (joint states,
point clouds, markers, diagnostics) as from a ROS 2 bridge. The server offers
the ``time`` capability: the time it broadcasts is /clock's where /clock is
published (a player with ``clock``, a simulation), else the node's clock, ten
times a second. The protocol is foxglove-sdk's (its WebSocket server), not
written here; it speaks the subprotocol ``foxglove.sdk.v1`` only, as
foxglove_bridge 3.x does (a client offering only ``foxglove.websocket.v1``
is refused with HTTP 400).
``port`` 0 takes a free port (the log line says which).
"""
from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ..bags.types import type_info
from .params import Param, declare
from .runner import run
from .messages import stamp_to_ns
from .recorder import TopicDiscovery, TopicSelection

PARAMS = (
    Param("topics", [""], "topics to serve (relative names take the node's namespace); with regex also "
          "empty: every topic", read_only=True),
    Param("regex", "", "serve the topics whose full name matches this regular expression", read_only=True),
    Param("exclude_regex", "", "do not serve the topics whose full name matches this regular expression",
          read_only=True),
    Param("host", "127.0.0.1", "address to listen on (0.0.0.0: every interface)", read_only=True),
    Param("port", 8765, "TCP port of the WebSocket server (0 = any free one)", range=(0, 65535), read_only=True),
    Param("discovery_period", 0.5, "look for the topics not yet served this often (s)", range=(0.05, 60.0),
          read_only=True),
)


class LiveView(Node):
    def __init__(self, **kwargs: Any):
        import foxglove

        super().__init__("live_view", **kwargs)
        p = declare(self, PARAMS)
        self._fox = foxglove
        self.context_fox = foxglove.Context()
        from foxglove.websocket import Capability

        self.server = foxglove.start_server(name="handarm_ros", host=p["host"], port=p["port"],
                                            context=self.context_fox, capabilities=[Capability.Time])
        self.port = self.server.port
        self.channels: dict[str, object] = {}
        self.forwarded = 0
        names = {self.resolve_topic_name(t) for t in p["topics"] if t}
        select = TopicSelection(names, all_topics=not names and not p["regex"], regex=p["regex"],
                                exclude_regex=p["exclude_regex"])
        self.discovery = TopicDiscovery(self, select, self._new_topic)
        self.create_timer(p["discovery_period"], self.discovery.discover)
        self.last_clock: float | None = None  # monotonic time of the last /clock message
        self.create_subscription(Clock, "/clock", self._on_clock, 10)
        self.create_timer(0.1, self._broadcast_node_time)
        what = ("every topic" if select.all else ", ".join(sorted(names) + ([f"/{p['regex']}/"] if p["regex"]
                                                                              else [])))
        self.get_logger().info(f"serving {what} to Foxglove at ws://{p['host']}:{self.port}")
        self.discovery.discover()

    def _new_topic(self, topic: str, type_name: str, qos_records: list[dict[str, Any]]) -> Callable[[bytes], None]:
        info = type_info(type_name)
        schema = (self._fox.Schema(name=type_name, encoding=info.encoding, data=info.definition.encode())
                  if info.definition else None)
        ch = self._fox.Channel(topic, message_encoding="cdr", context=self.context_fox, schema=schema)
        self.channels[topic] = ch
        clock = self.get_clock()

        def forward(data: bytes) -> None:
            ch.log(data, log_time=clock.now().nanoseconds)
            self.forwarded += 1

        return forward

    def _on_clock(self, msg: Clock) -> None:
        import time

        t_ns = stamp_to_ns(msg.clock)
        if t_ns < 0:  # Foxglove's time is unsigned: such a clock cannot be shown, and the node's own time goes on
            self.get_logger().warning(f"ignoring /clock at {t_ns * 1e-9:.9f} s: before 1970, not a time Foxglove "
                                      "can show", throttle_duration_sec=5.0)
            return
        self.last_clock = time.monotonic()
        self.server.broadcast_time(t_ns)

    def _broadcast_node_time(self) -> None:
        import time

        if self.last_clock is None or time.monotonic() - self.last_clock > 1.0:
            self.server.broadcast_time(self.get_clock().now().nanoseconds)

    def destroy_node(self) -> None:
        self.server.stop()
        return super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run(LiveView, args)


if __name__ == "__main__":
    sys.exit(main())
