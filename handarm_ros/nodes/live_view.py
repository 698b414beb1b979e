"""live_view node: the suite's topics served to the Foxglove app over its WebSocket protocol, live.

For users without a ROS install on their own computer: open Foxglove, "Open
connection", Foxglove WebSocket, ``ws://HOST:PORT`` (default
``ws://127.0.0.1:8765``). Every topic of ``topics`` is subscribed raw (as
the recorder does) and each message's CDR bytes are forwarded unchanged on a
Foxglove channel with message encoding ``cdr`` and the type's ``ros2msg``
schema (:mod:`handarm_ros.bags.types`), so the app decodes and plots it
(joint states, point clouds, markers, diagnostics) as from a ROS 2 bridge.
The protocol is foxglove-sdk's (its WebSocket server), not written here.
``port`` 0 takes a free port (the log line says which).
"""
from __future__ import annotations

import sys

from rclpy.node import Node

from ..bags.types import type_info
from . import common
from .common import Param
from .recorder import SUITE_TOPICS, TopicDiscovery

PARAMS = (
    Param("topics", list(SUITE_TOPICS), "topics to serve (relative names take the node's namespace)",
          read_only=True),
    Param("host", "127.0.0.1", "address to listen on (0.0.0.0: every interface)", read_only=True),
    Param("port", 8765, "TCP port of the WebSocket server (0 = any free one)", range=(0, 65535), read_only=True),
    Param("discovery_period", 0.5, "look for the topics not yet served this often (s)", range=(0.05, 60.0),
          read_only=True),
)


class LiveView(Node):
    def __init__(self, **kwargs):
        import foxglove

        super().__init__("live_view", **kwargs)
        p = common.declare(self, PARAMS)
        self._fox = foxglove
        self.context_fox = foxglove.Context()
        self.server = foxglove.start_server(name="handarm_ros", host=p["host"], port=p["port"],
                                            context=self.context_fox)
        self.port = self.server.port
        self.channels: dict[str, object] = {}
        self.forwarded = 0
        wanted = sorted({self.resolve_topic_name(t) for t in p["topics"] if t})
        self.discovery = TopicDiscovery(self, wanted, self._new_topic)
        self.create_timer(p["discovery_period"], self.discovery.discover)
        self.get_logger().info(f"serving {len(wanted)} topics to Foxglove at ws://{p['host']}:{self.port}")
        self.discovery.discover()

    def _new_topic(self, topic: str, type_name: str, qos_records):
        info = type_info(type_name)
        ch = self._fox.Channel(topic, message_encoding="cdr", context=self.context_fox,
                               schema=self._fox.Schema(name=type_name, encoding=info.encoding,
                                                       data=info.definition.encode()))
        self.channels[topic] = ch
        clock = self.get_clock()

        def forward(data: bytes) -> None:
            ch.log(data, log_time=clock.now().nanoseconds)
            self.forwarded += 1

        return forward

    def destroy_node(self):
        self.server.stop()
        return super().destroy_node()


def main(args=None) -> int:
    return common.run(LiveView, args)


if __name__ == "__main__":
    sys.exit(main())
