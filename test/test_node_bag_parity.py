"""recorder and player as rosbag2's: topic selection, pause/resume/split, the player's controls and
/clock, any installed type, and a recorder killed at random moments, with real rclpy.

Bags are read back with rclpy's deserializer and rosbags' reader (not the code under test)."""
import random
import subprocess
import time
from pathlib import Path

import pytest
from _ros import params, stop_process
from builtin_interfaces.msg import Time
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from handarm_ros.bags import BagWriter, open_bag
from handarm_ros.bags.reindex import reindex
from handarm_ros.nodes import messages
from handarm_ros.nodes.qos import ACTUATOR_STATES, STREAM
from handarm_ros.nodes.player import Player
from handarm_ros.nodes.recorder import Recorder

VENV_BIN = Path(__file__).resolve().parents[1] / ".venv" / "bin"


def numbered(i):
    return messages.joint_state_msg(messages.ns_to_stamp(10**9 + i * 1_000_000), ["a"], position=[float(i)])


def seqs(path, topic):
    return [int(deserialize_message(m.data, JointState).position[0]) for m in open_bag(path).messages(topics=[topic])]


def trigger(ros, name):
    return ros.call(ros.helper.create_client(Trigger, name), Trigger.Request())


# --------------------------------------------------------------------- recorder

def test_recorder_all_regex_exclude_and_hidden_topics(ros, tmp_path):
    pubs = {t: ros.helper.create_publisher(String, t, STREAM)
            for t in ("/x/one", "/x/two", "/y/three", "/x/_hidden")}
    recs = {
        "all": Recorder(context=ros.context, parameter_overrides=params(
            output=str(tmp_path / "all"), all_topics=True, exclude_regex="^/(rosout|parameter_events)$",
            discovery_period=0.05)),
        "hidden": Recorder(context=ros.context, parameter_overrides=params(
            output=str(tmp_path / "hidden"), all_topics=True, include_hidden_topics=True,
            exclude_topics=["/y/three"], discovery_period=0.05)),
        "regex": Recorder(context=ros.context, parameter_overrides=params(
            output=str(tmp_path / "regex"), regex="^/x/", exclude_regex="two", discovery_period=0.05)),
    }
    for r in recs.values():
        ros.add(r)
    expect = {"all": {"/x/one", "/x/two", "/y/three"}, "hidden": {"/x/one", "/x/two", "/x/_hidden"},
              "regex": {"/x/one"}}
    ros.spin_until(lambda: all(expect[k] <= set(r.subs) for k, r in recs.items()), 30, "subscriptions")
    ros.spin_until(lambda: all(p.get_subscription_count() >= sum(t in e for e in expect.values())
                               for t, p in pubs.items()), 30, "matched")
    for t, p in pubs.items():
        p.publish(String(data=t))
    def recorded(r, topic):
        return topic in r.writer._by_name and r.writer.topics[r.writer.topic_id(topic)].meta.count > 0

    ros.spin_until(lambda: all(recorded(r, t) for k, r in recs.items() for t in expect[k]), 30, "messages")
    for k, r in recs.items():
        r.close()
        got = {m.topic for m in open_bag(tmp_path / k).messages()}
        assert got - {"/rosout", "/parameter_events"} == expect[k], k
    assert "/rosout" not in {m.topic for m in open_bag(tmp_path / "all").messages()}


def test_recorder_start_paused_pause_resume_split(ros, tmp_path):
    out = tmp_path / "bag"
    rec = ros.add(Recorder(context=ros.context, parameter_overrides=params(
        output=str(out), topics=[ACTUATOR_STATES], start_paused=True, discovery_period=0.05)))
    pub = ros.helper.create_publisher(JointState, ACTUATOR_STATES, 100)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 20, "the recorder to subscribe")
    assert trigger(ros, "recorder/is_paused").success
    for i in range(10):
        pub.publish(numbered(i))
    ros.spin_until(lambda: rec.dropped == 10, 20, "the messages dropped while paused")
    assert trigger(ros, "recorder/resume").success and not trigger(ros, "recorder/is_paused").success
    for i in range(10, 20):
        pub.publish(numbered(i))
    ros.spin_until(lambda: rec.count == 10, 20, "recorded")
    r = trigger(ros, "recorder/split_bagfile")
    assert r.success and "bag_1.mcap" in r.message
    for i in range(20, 30):
        pub.publish(numbered(i))
    ros.spin_until(lambda: rec.count == 20, 20, "recorded after the split")
    assert trigger(ros, "recorder/pause").success and not trigger(ros, "recorder/pause").success
    for i in range(30, 35):
        pub.publish(numbered(i))
    ros.spin_until(lambda: rec.dropped == 15, 20, "dropped again")
    rec.close()
    assert seqs(out, "/handarm/actuator_states") == list(range(10, 30))
    meta = open_bag(out).meta
    assert [f.path for f in meta.files] == ["bag_0.mcap", "bag_1.mcap"] and [f.count for f in meta.files] == [10, 10]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_recorder_takes_a_type_outside_rosbags_list(ros, tmp_path, storage):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Goals
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    assert "nav_msgs/msg/Goals" not in get_typestore(Stores.ROS2_JAZZY).types
    out = tmp_path / "bag"
    rec = ros.add(Recorder(context=ros.context, parameter_overrides=params(
        output=str(out), topics=["/goals"], storage=storage, discovery_period=0.05)))
    pub = ros.helper.create_publisher(Goals, "/goals", STREAM)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 20, "the recorder to subscribe")
    sent = []
    for i in range(5):
        g = Goals()
        g.header.frame_id = "map"
        p = PoseStamped()
        p.pose.position.x = float(i)
        g.goals = [p]
        sent.append(g)
        pub.publish(g)
    ros.spin_until(lambda: rec.count == 5, 20, "recorded")
    rec.close()
    with Reader(out) as r:
        (conn,) = r.connections
        assert conn.msgtype == "nav_msgs/msg/Goals" and "PoseStamped[] goals" in conn.msgdef.data
        got = [deserialize_message(bytes(d), Goals) for _, _, d in r.messages()]
    assert got == sent


# --------------------------------------------------------------------- a recorder killed at random moments

def _recorded_any(out, topic) -> bool:
    try:
        return bool(seqs(out, topic))
    except Exception:  # noqa: BLE001 -- a bag being written may not read yet: not recorded yet
        return False


def _publish_and_kill(ros, out, topic, storage, flush_period, rng):
    """A 1 kHz stream into a recorder console script, SIGKILLed at a random moment once the bag is
    seen to hold a message of the stream (the recorder's reader has matched: DDS discovery can
    take seconds on a loaded machine, and messages before it are not the recorder's to lose);
    returns (the publish times, the kill time, how many were published when the bag first held
    one). A topic of its own each time: a killed recorder stays in the graph as a subscriber
    until its lease expires."""
    p = subprocess.Popen([str(VENV_BIN / "recorder"), "--ros-args", "-p", f"output:={out}",
                          "-p", f"topics:=['{topic}']", "-p", f"storage:={storage}",
                          "-p", f"flush_period:={flush_period}", "-p", "discovery_period:=0.05"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True)
    try:
        pub = ros.helper.create_publisher(JointState, topic, 1000)
        ros.spin_until(lambda: pub.get_subscription_count() > 0, 30, "the recorder to subscribe")
        times = []
        run_for = rng.uniform(1.2, 2.5)
        t0 = time.monotonic()
        matched_at = None
        i = 0
        while matched_at is None or time.monotonic() - matched_at < run_for:
            due = t0 + i * 1e-3
            while time.monotonic() < due:
                pass
            pub.publish(numbered(i))
            times.append(time.monotonic())
            i += 1
            if matched_at is None and i % 100 == 0 and _recorded_any(out, topic):
                matched_at, first_seen = time.monotonic(), i
            assert matched_at is not None or time.monotonic() - t0 < 60, "the recorder recorded nothing in 60 s"
        p.kill()
        killed_at = time.monotonic()
    finally:
        stop_process(p, 10)
    return times, killed_at, first_seen


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_recorder_killed_at_random_moments_loses_at_most_its_last_flush_period(ros, tmp_path, storage):
    flush_period = 0.2
    # the delivery of a message to the recorder on a loaded 2-core machine: allowed on top of the flush period
    latency = 0.5
    rng = random.Random(18)
    for k in range(2):
        out = tmp_path / f"bag{k}"
        topic = f"/stream_{k}"
        times, killed_at, first_seen = _publish_and_kill(ros, out, topic, storage, flush_period, rng)
        reindex(out)
        got = seqs(out, topic)
        # Nothing reordered, repeated or invented; while the reader was still matching (before the bag was
        # seen to hold a message) DDS may have delivered some messages and not others, which is not the
        # recorder's to lose. From then on the bag is an unbroken run of what was published, and it reaches
        # every message published before the last flush period (and the delivery) before the kill.
        must = sum(1 for t in times if t < killed_at - flush_period - latency)
        assert got and got == sorted(set(got)) and got[-1] < len(times), (storage, got[:5], got[-5:])
        after = [i for i in got if i >= first_seen]
        assert got[0] < first_seen and after == list(range(first_seen, first_seen + len(after)))
        assert got[-1] + 1 >= must, (storage, got[0], got[-1], must, first_seen, len(times))
        from rosbags.rosbag2 import Reader

        with Reader(out) as r:
            assert r.message_count == len(got) == sum(1 for _ in r.messages())


# --------------------------------------------------------------------- player

def _bag(path, n=100, step_ns=10_000_000):
    with BagWriter(path) as w:
        tid = w.add_topic("/handarm/actuator_states", "sensor_msgs/msg/JointState")
        for i in range(n):
            w.write(tid, 10**9 + i * step_ns, serialize_message(numbered(i)))
    return path


def test_player_clock_from_a_wall_timer_also_while_paused(ros, tmp_path):
    bag = _bag(tmp_path / "bag", n=3, step_ns=2_000_000_000)  # sparse: a message every 2 s
    clock = ros.collect(Clock, "/clock")
    player = ros.add(Player(context=ros.context, parameter_overrides=params(
        bag=str(bag), clock=True, clock_rate=50.0, start_paused=True)))
    ros.spin_until(lambda: len(clock) >= 10, 20, "/clock while paused")
    assert {messages.stamp_to_ns(c.clock) for c in clock} == {10**9}  # paused: the time stands still
    assert trigger(ros, "player/is_paused").success
    assert trigger(ros, "player/toggle_paused").success and not player.paused
    n = len(clock)
    ros.spin_until(lambda: len(clock) >= n + 20, 20, "/clock between sparse messages")
    ts = [messages.stamp_to_ns(c.clock) for c in clock[n:]]
    assert ts == sorted(ts) and ts[-1] > ts[0]  # it runs, with no message in between
    assert ts[-1] <= 10**9 + 2_000_000_000  # never ahead of the next message
    assert player.published <= 2


def test_player_controls_rate_play_next_seek_duration_delay(ros, tmp_path):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    bag = _bag(tmp_path / "bag")
    got = ros.collect(JointState, "/handarm/actuator_states", 100)
    player = ros.add(Player(context=ros.context, parameter_overrides=params(
        bag=str(bag), start_paused=True, playback_duration=0.5)))
    ros.spin_until(lambda: player.pubs["/handarm/actuator_states"].get_subscription_count() > 0, 20, "subscriber")
    r = trigger(ros, "player/get_rate")
    assert r.success and float(r.message) == 1.0
    set_params = ros.helper.create_client(SetParameters, "player/set_parameters")
    res = ros.call(set_params, SetParameters.Request(parameters=[Parameter(
        name="rate", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.5))]))
    assert res.results[0].successful and float(trigger(ros, "player/get_rate").message) == 0.5
    res = ros.call(set_params, SetParameters.Request(parameters=[Parameter(
        name="rate", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0))]))
    assert not res.results[0].successful
    # paused: play_next publishes one message at a time, at once
    for k in range(3):
        assert trigger(ros, "player/play_next").success
        ros.spin_until(lambda k=k: len(got) == k + 1, 10, "the next message")
    assert [int(m.position[0]) for m in got] == [0, 1, 2]
    # seek to message 40's time, then play to the end of the duration (0.5 s from the start: message 50)
    seek = ros.helper.create_publisher(Time, "player/seek", 10)
    ros.spin_until(lambda: seek.get_subscription_count() > 0, 10, "the seek subscription")
    seek.publish(messages.ns_to_stamp(10**9 + 40 * 10_000_000))
    ros.spin_until(lambda: player.clock.generation >= 1, 10, "the seek")
    got.clear()
    trigger(ros, "player/resume")
    ros.spin_until(lambda: player.done, 30, "the end of the duration")
    ros.spin_until(lambda: len(got) >= 10, 10, "the messages")
    assert [int(m.position[0]) for m in got] == list(range(40, 51))
    assert not trigger(ros, "player/play_next").success  # at the end


def test_player_delay_holds_the_first_message(ros, tmp_path):
    bag = _bag(tmp_path / "bag", n=5)
    got = ros.collect(JointState, "/handarm/actuator_states", 100)
    arrived = []
    ros.helper.create_subscription(JointState, "/handarm/actuator_states", lambda m: arrived.append(time.monotonic()),
                                   100)
    started = time.monotonic()
    player = ros.add(Player(context=ros.context, parameter_overrides=params(
        bag=str(bag), delay=1.0, wait_for_subscribers=2)))
    ros.spin_until(lambda: player.done and len(got) == 5, 30, "playback")
    assert arrived[0] - started >= 1.0  # a lower bound only: the delay, whatever the load
