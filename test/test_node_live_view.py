"""live_view with a real WebSocket client (the websockets package) speaking Foxglove's protocol:
the channels it advertises carry the ros2msg schemas, and the binary message frames carry the
very CDR bytes the topic had, which rclpy decodes back to what was published."""
import json
import struct
import time

from _ros import params
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from websockets.sync.client import connect

from handarm_ros.nodes import messages
from handarm_ros.nodes.qos import ACTUATOR_STATES, STREAM
from handarm_ros.nodes.live_view import LiveView

SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk 0.30 speaks (the app offers it)


def numbered(i):
    return messages.joint_state_msg(messages.ns_to_stamp(10**9 + i), ["a", "b"], position=[float(i), -1.0])


def test_live_view_serves_topics_to_a_foxglove_websocket_client(ros):
    live = ros.add(LiveView(context=ros.context, parameter_overrides=params(port=0, discovery_period=0.05)))
    pub = ros.helper.create_publisher(JointState, ACTUATOR_STATES, STREAM)
    ros.spin_until(lambda: "/handarm/actuator_states" in live.channels, 20, "live_view to subscribe")
    with connect(f"ws://127.0.0.1:{live.port}", subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        channel = None
        deadline = time.monotonic() + 20
        while channel is None:
            assert time.monotonic() < deadline, "no advertise of /handarm/actuator_states"
            msg = json.loads(ws.recv(timeout=10))
            if msg["op"] == "advertise":
                for ch in msg["channels"]:
                    if ch["topic"] == "/handarm/actuator_states":
                        channel = ch
        assert channel["encoding"] == "cdr" and channel["schemaName"] == "sensor_msgs/msg/JointState"
        assert channel["schemaEncoding"] == "ros2msg" and "float64[] position" in channel["schema"]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]}))
        got = []
        i = 0
        deadline = time.monotonic() + 30
        while len(got) < 20:
            assert time.monotonic() < deadline, f"only {len(got)} messages came over the WebSocket"
            pub.publish(numbered(i))
            i += 1
            ros.executor.spin_once(timeout_sec=0.01)
            try:
                frame = ws.recv(timeout=0.01)
            except TimeoutError:
                continue
            if isinstance(frame, bytes) and frame[0] == 0x01:  # MessageData
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                assert sub_id == 7 and log_time > 0
                got.append(deserialize_message(frame[13:], JointState))
    seqs = [int(m.position[0]) for m in got]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    for m in got:  # the payload decodes to exactly the message published with that number
        assert m == numbered(int(m.position[0]))


def test_a_clock_before_1970_is_ignored_with_a_warning_and_live_view_goes_on(ros, capfd):
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock

    live = ros.add(LiveView(context=ros.context, parameter_overrides=params(port=0, discovery_period=0.05)))
    pub = ros.helper.create_publisher(Clock, "/clock", 10)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 20, "live_view on /clock")
    pub.publish(Clock(clock=Time(sec=-1)))  # Foxglove's time is unsigned: this raised OverflowError in the callback
    ros.spin_until(lambda: "ignoring /clock at -1.000000000 s: before 1970" in capfd.readouterr().err, 10,
                   "the warning")
    assert live.last_clock is None
    pub.publish(Clock(clock=Time(sec=5)))
    ros.spin_until(lambda: live.last_clock is not None, 10, "a valid /clock taken")
    with connect(f"ws://127.0.0.1:{live.port}", subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
        assert json.loads(ws.recv(timeout=10))["op"] == "serverInfo"
