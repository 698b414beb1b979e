"""recorder and player with real rclpy: in-process on a private context, and as console scripts.

Checks are independent of the code under test: the bag is read back with
rclpy's own deserializer (not rosbags), and compared with what the test
published, message for message."""
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from _ros import params, stop_process
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from handarm_ros.bags import bag_info, open_bag
from handarm_ros.nodes import messages
from handarm_ros.nodes.qos import (ACTUATOR_EFFORTS, ACTUATOR_STATES, JOINT_STATES, LATCHED, ROBOT_DESCRIPTION,
                                   SETPOINT, STREAM)
from handarm_ros.nodes.player import Player
from handarm_ros.nodes.recorder import Recorder

VENV_BIN = Path(__file__).resolve().parents[1] / ".venv" / "bin"


def numbered(i):
    """A JointState that carries its sequence number in its stamp and its position."""
    return messages.joint_state_msg(messages.ns_to_stamp(10**9 + i * 1_000_000), ["a"], position=[float(i)])


def seq_of(data):
    return int(deserialize_message(data, JointState).position[0])


def bag_seqs(path, topic="/handarm/actuator_states"):
    return [seq_of(m.data) for m in open_bag(path).messages(topics=[topic])]


def wait_subscribed(ros, pub, timeout=20.0):
    ros.spin_until(lambda: pub.get_subscription_count() > 0, timeout, "the recorder to subscribe")


def test_recorder_records_raw_messages_with_types_and_offered_qos(ros, tmp_path):
    out = tmp_path / "bag"
    rec = ros.add(Recorder(context=ros.context, parameter_overrides=params(output=str(out), discovery_period=0.05)))
    pub = ros.helper.create_publisher(JointState, ACTUATOR_STATES, STREAM)
    latched = ros.helper.create_publisher(String, ROBOT_DESCRIPTION, LATCHED)
    latched.publish(String(data="<robot name='handarm'/>"))  # before the recorder subscribes: latched
    wait_subscribed(ros, pub)
    sent = [numbered(i) for i in range(300)]
    for m in sent:
        pub.publish(m)
    ros.spin_until(lambda: rec.count >= 301, 20, "301 messages recorded")
    rec.close()
    bag = open_bag(out)
    got = list(bag.messages(topics=["/handarm/actuator_states"]))
    assert [deserialize_message(m.data, JointState) for m in got] == sent
    desc = list(bag.messages(topics=["/robot_description"]))
    assert deserialize_message(desc[0].data, String).data == "<robot name='handarm'/>"
    topics = {t.name: t for t in bag.meta.topics}
    assert topics["/handarm/actuator_states"].type == "sensor_msgs/msg/JointState"
    assert topics["/handarm/actuator_states"].qos[0]["reliability"] == "reliable"
    assert topics["/robot_description"].qos[0]["durability"] == "transient_local"
    assert "float64[] position" in bag.definition("sensor_msgs/msg/JointState")


def _start_recorder(out, *extra):
    return subprocess.Popen([str(VENV_BIN / "recorder"), "--ros-args", "-p", f"output:={out}",
                             "-p", "topics:=['handarm/actuator_states']", "-p", "discovery_period:=0.05", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_sigterm_mid_run_loses_nothing(ros, tmp_path):
    out = tmp_path / "bag"
    p = _start_recorder(out)
    try:
        # a publisher history as long as the burst: the loss tested is the recorder's, not the publisher's
        pub = ros.helper.create_publisher(JointState, ACTUATOR_STATES, 4000)
        wait_subscribed(ros, pub)
        n = 2000
        for i in range(n):  # as fast as rclpy publishes (~20k/s): the recorder is mid-stream at the signal
            pub.publish(numbered(i))
        p.send_signal(signal.SIGTERM)
    finally:
        stdout, stderr = stop_process(p, 30)
    assert p.returncode == 0, stderr
    assert f"closed {out}: {n} messages" in stdout
    assert bag_seqs(out) == list(range(n))  # every message published before the signal, in order
    assert not bag_info(out).cut_short


def test_sigkill_leaves_a_bag_readable_up_to_its_last_chunk(ros, tmp_path):
    out = tmp_path / "bag"
    p = _start_recorder(out, "-p", "flush_period:=0.05")
    try:
        pub = ros.helper.create_publisher(JointState, ACTUATOR_STATES, STREAM)
        wait_subscribed(ros, pub)
        for i in range(500):
            pub.publish(numbered(i))
        deadline = time.monotonic() + 20
        while len(bag_seqs(out)) < 500:  # flushed chunks are readable while it runs
            assert time.monotonic() < deadline, "the recorder did not flush its chunks"
            time.sleep(0.05)
        for i in range(500, 600):
            pub.publish(numbered(i))
        p.kill()
    finally:
        stop_process(p, 10)
    seqs = bag_seqs(out)
    assert 500 <= len(seqs) <= 600 and seqs == list(range(len(seqs)))
    info = bag_info(out)
    assert info.cut_short and any("no summary" in x or "cut short" in x for x in info.problems)


def _record_suite(ros, out, seconds=1.0):
    """Bag of trajectory_generator (200 Hz) -> kinematics, inverse_dynamics, recorded in-process."""
    from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode
    from handarm_ros.nodes.kinematics import KinematicsNode
    from handarm_ros.nodes.trajectory_generator import TrajectoryGeneratorNode

    rec = ros.add(Recorder(context=ros.context, parameter_overrides=params(
        output=str(out), discovery_period=0.05,
        topics=[SETPOINT, JOINT_STATES, ACTUATOR_EFFORTS])))
    kin = ros.add(KinematicsNode(context=ros.context, parameter_overrides=params(marker_rate=0.0)))
    dyn = ros.add(InverseDynamicsNode(context=ros.context))
    ros.spin_until(lambda: len(rec.subs) == 2, 60, "recorder on the outputs")
    ros.spin_until(lambda: kin.joint_states_pub.get_subscription_count() > 0
                   and dyn.efforts_pub.get_subscription_count() > 0, 30, "the outputs matched with the recorder")
    gen = ros.add(TrajectoryGeneratorNode(context=ros.context, parameter_overrides=params(rate=200.0, autostart=False)))
    ros.spin_until(lambda: len(rec.subs) == 3, 60, "recorder on the set-points")
    start = ros.helper.create_client(Trigger, "trajectory_generator/start")
    ros.call(start, Trigger.Request())
    ros.spin_until(lambda: rec.writer.topics[rec.writer.topic_id("/handarm/setpoint")].meta.count >= 200 * seconds,
                   60, "set-points")
    for n in (gen,):
        ros.executor.remove_node(n)
        ros.nodes.remove(n)
        n.destroy_node()
    # the last set-points' outputs
    ros.spin_until(lambda: all(t.meta.count >= 200 * seconds for t in rec.writer.topics), 30, "outputs")
    n_sp = rec.writer.topics[rec.writer.topic_id("/handarm/setpoint")].meta.count
    ros.spin_until(lambda: all(t.meta.count == n_sp for t in rec.writer.topics), 30, "every output")
    for n in (rec, kin, dyn):
        ros.executor.remove_node(n)
        ros.nodes.remove(n)
        n.destroy_node()
    return n_sp


def _play(ros, bag, out, recorded, **kw):
    """Play ``bag`` (paused until a recorder of ``recorded`` into ``out`` is subscribed)."""
    rec = ros.add(Recorder(context=ros.context, parameter_overrides=params(
        output=str(out), discovery_period=0.05, topics=recorded)))
    player = ros.add(Player(context=ros.context, parameter_overrides=params(bag=str(bag), start_paused=True, **kw)))
    return rec, player


def test_round_trip_record_replay_record_is_identical(ros, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    n = _record_suite(ros, a)
    topics = ["/handarm/setpoint", "/joint_states", "/handarm/actuator_efforts"]
    rec, player = _play(ros, a, b, topics)
    ros.spin_until(lambda: len(rec.subs) == 3, 30, "recorder subscribed to the player")
    ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in player.pubs.values()), 30,
                   "the player's publishers matched")
    ros.call(ros.helper.create_client(Trigger, "player/resume"), Trigger.Request())
    ros.spin_until(lambda: player.done, 60, "playback")
    ros.spin_until(lambda: rec.count == 3 * n, 30, "every replayed message")
    rec.close()
    first = [(m.topic, m.data) for m in open_bag(a).messages()]
    second = [(m.topic, m.data) for m in open_bag(b).messages()]
    assert len(first) == 3 * n
    for topic in topics:  # per topic: the same messages, in the same order, byte for byte
        assert [d for t, d in second if t == topic] == [d for t, d in first if t == topic]
    assert sorted(second) == sorted(first)
    lateness = np.array(player.lateness)
    assert len(lateness) == 3 * n and lateness.min() >= 0.0  # never early


def test_replayed_setpoints_reproduce_kinematics_and_inverse_dynamics(ros, tmp_path):
    """Every output computed from a replayed set-point equals the recorded output of that set-point
    (matched by stamp), value for value. The nodes' set-point queues are the suite's keep-last 10: on a
    machine loaded enough that the one test executor lags 10 samples behind, a node skips set-points (it
    computes from the newest), so at least 95 % of them, not all, are required to come back."""
    from handarm_ros.nodes.inverse_dynamics import InverseDynamicsNode
    from handarm_ros.nodes.kinematics import KinematicsNode

    a, b = tmp_path / "a", tmp_path / "b"
    n = _record_suite(ros, a)
    rec, player = _play(ros, a, b, [SETPOINT, JOINT_STATES, ACTUATOR_EFFORTS],
                        topics=["/handarm/setpoint"])
    kin = ros.add(KinematicsNode(context=ros.context, parameter_overrides=params(marker_rate=0.0)))
    dyn = ros.add(InverseDynamicsNode(context=ros.context))
    ros.spin_until(lambda: len(rec.subs) == 3, 60, "recorder on the set-points and the new outputs")
    ros.spin_until(lambda: kin.joint_states_pub.get_subscription_count() > 0
                   and dyn.efforts_pub.get_subscription_count() > 0, 30, "the outputs matched with the recorder")
    ros.spin_until(lambda: player.pubs["/handarm/setpoint"].get_subscription_count() >= 3, 30, "nodes on the player")
    ros.call(ros.helper.create_client(Trigger, "player/resume"), Trigger.Request())
    ros.spin_until(lambda: player.done, 60, "playback")
    sp = lambda: rec.writer.topics[rec.writer.topic_id("/handarm/setpoint")].meta.count  # noqa: E731
    ros.spin_until(lambda: sp() == n, 30, "every replayed set-point at the recorder")
    ros.spin_until(lambda: kin.samples >= 0.95 * n and dyn.samples >= 0.95 * n, 60, "the nodes' outputs")
    ros.spin_until(lambda: rec.count == n + kin.samples + dyn.samples, 30, "every output recorded")
    rec.close()
    for topic in ("/joint_states", "/handarm/actuator_efforts"):
        before = {messages.stamp_to_ns(m.header.stamp): m for m in (
            deserialize_message(r.data, JointState) for r in open_bag(a).messages(topics=[topic]))}
        after = [deserialize_message(m.data, JointState) for m in open_bag(b).messages(topics=[topic])]
        assert len(before) == n and 0.95 * n <= len(after) <= n
        for y in after:  # the outputs carry their set-point's stamp: matched exactly
            x = before[messages.stamp_to_ns(y.header.stamp)]
            assert list(x.name) == list(y.name)
            for f in ("position", "velocity", "effort"):
                assert np.array_equal(np.asarray(getattr(x, f)), np.asarray(getattr(y, f))), (topic, f)


def test_player_offset_selection_remap_clock(ros, tmp_path):
    from rosgraph_msgs.msg import Clock

    from handarm_ros.bags import BagWriter

    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        tid = w.add_topic("/handarm/actuator_states", "sensor_msgs/msg/JointState")
        other = w.add_topic("/other", "std_msgs/msg/String")
        from rclpy.serialization import serialize_message
        for i in range(100):
            w.write(tid, 10**9 + i * 10_000_000, serialize_message(numbered(i)))
            w.write(other, 10**9 + i * 10_000_000, serialize_message(String(data=str(i))))
    got = ros.collect(JointState, "/renamed", qos=1000)  # all 50 kept while the executor also runs the player
    clock = ros.collect(Clock, "/clock")
    others = ros.collect(String, "/other")
    player = ros.add(Player(context=ros.context, parameter_overrides=params(
        bag=str(bag), start_offset=0.5, topics=["/handarm/actuator_states"],
        remap=["/handarm/actuator_states:=/renamed"], clock=True, rate=5.0, start_paused=True)))
    ros.spin_until(lambda: player.pubs["/handarm/actuator_states"].get_subscription_count() > 0, 20, "subscriber")
    ros.call(ros.helper.create_client(Trigger, "player/resume"), Trigger.Request())
    ros.spin_until(lambda: player.done and len(got) == 50, 30, "playback")
    assert [int(m.position[0]) for m in got] == list(range(50, 100))  # 0.5 s at 100 Hz skipped
    assert others == []
    ros.spin_until(lambda: len(clock) > 0, 10, "/clock")
    ts = [messages.stamp_to_ns(c.clock) for c in clock]
    assert ts == sorted(ts) and ts[0] >= 10**9 + 500_000_000 and ts[-1] <= 10**9 + 990_000_000


def test_player_refuses_a_bad_bag_and_bad_parameters(ros, tmp_path):
    with pytest.raises(ValueError, match="give the bag"):
        Player(context=ros.context)
    (tmp_path / "empty").mkdir()
    from handarm_ros.bags import NotABag
    with pytest.raises(NotABag, match="not a bag"):
        Player(context=ros.context, parameter_overrides=params(bag=str(tmp_path / "empty")))
    p = subprocess.run([str(VENV_BIN / "player"), "--ros-args", "-p", f"bag:={tmp_path / 'empty'}"],
                       check=False, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and p.stderr.strip().startswith("player: error:") and "not a bag" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


def test_file_side_layouts_serialize_as_the_nodes_messages(tmp_path):
    """One layout, two bindings: the bag's messages (rosbags' classes), decoded by rclpy, equal the
    nodes' own messages of the same arrays. (Not compared as bytes: rclpy's CDR leaves its padding
    bytes uninitialised.)"""

    from handarm_ros import layouts as L
    from handarm_ros.bags import serialize
    from handarm_ros.bags.layouts import ROSBAGS
    from handarm_ros.core.model import CONTROL_NAMES

    rng = np.random.default_rng(1)
    q, qd, qdd = rng.normal(size=(3, 13))
    cloud = rng.normal(size=(115, 9))
    ns = 1_234_567_890_123
    pairs = [
        (messages.setpoint_msg(messages.ns_to_stamp(ns), q, qd, qdd),
         L.setpoint_msg(ROSBAGS, L.ns_to_stamp(ROSBAGS, ns), q, qd, qdd)),
        (messages.joint_state_msg(messages.ns_to_stamp(ns), CONTROL_NAMES, q, qd, qdd),
         L.joint_state_msg(ROSBAGS, L.ns_to_stamp(ROSBAGS, ns), CONTROL_NAMES, q, qd, qdd)),
        (messages.joint_state_msg(messages.ns_to_stamp(ns), CONTROL_NAMES, effort=q),
         L.joint_state_msg(ROSBAGS, L.ns_to_stamp(ROSBAGS, ns), CONTROL_NAMES, effort=q)),
        (messages.cloud_msg(messages.ns_to_stamp(ns), "world", messages.cloud_fields(messages.POINT_FIELDS), cloud),
         L.cloud_msg(ROSBAGS, L.ns_to_stamp(ROSBAGS, ns), "world", L.cloud_fields(ROSBAGS, L.POINT_FIELDS), cloud)),
        (messages.names_msg(["a", "b"]), L.names_msg(ROSBAGS, ["a", "b"])),
    ]
    for ours, theirs in pairs:
        assert deserialize_message(serialize(theirs), type(ours)) == ours


def test_player_waits_for_subscribers_so_a_recorder_started_alongside_misses_nothing(ros, tmp_path):
    from rclpy.serialization import serialize_message

    from handarm_ros.bags import BagWriter

    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        tid = w.add_topic("/handarm/actuator_states", "sensor_msgs/msg/JointState")
        for i in range(50):
            w.write(tid, 10**9 + i * 1_000_000, serialize_message(numbered(i)))
    player = ros.add(Player(context=ros.context, parameter_overrides=params(bag=str(bag), wait_for_subscribers=1)))
    ros.spin_for(0.3)  # the player holds: nobody listens yet
    assert player.published == 0
    rec = ros.add(Recorder(context=ros.context, parameter_overrides=params(
        output=str(tmp_path / "out"), discovery_period=0.05, topics=["/handarm/actuator_states"])))
    ros.spin_until(lambda: player.done and rec.count == 50, 30, "playback into the late recorder")
    rec.close()
    assert bag_seqs(tmp_path / "out") == list(range(50))
