"""The nodes' callback-cost figures (nodes.cost.CallbackCost) and the outgoing messages built once
(nodes.messages.JointStateOut, CloudOut, SetpointOut): equal to the messages the layouts build."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState, PointCloud2
from trajectory_msgs.msg import JointTrajectory

from handarm_ros.core.model import CONTROL_NAMES
from handarm_ros.nodes import messages
from handarm_ros.nodes.cost import CallbackCost


def test_cost_is_the_median_and_worst_of_the_last_second():
    c = CallbackCost(size=8, window=1.0)
    assert np.isnan(c.values()["callback cost median (us, last 1 s)"])
    s = 10**9
    for k, cost in enumerate((5000, 1000, 3000, 2000)):
        c.add(cost, now_ns=100 * s + k)
    v = c.values(now_ns=100 * s + 10)
    assert v["callback cost median (us, last 1 s)"] == pytest.approx(2.5)
    assert v["callback cost worst (us, last 1 s)"] == pytest.approx(5.0)
    assert v["callbacks in the last 1 s"] == 4
    # a second later they are out of the window; the ring holds 8 whatever the count
    for k in range(20):
        c.add(7000, now_ns=102 * s + k)
    v = c.values("tick", now_ns=102 * s + 100)
    assert v["ticks in the last 1 s"] == 8 and v["tick cost worst (us, last 1 s)"] == pytest.approx(7.0)
    assert c.values(now_ns=110 * s)["callbacks in the last 1 s"] == 0


def test_messages_built_once_are_the_layouts():
    """Deserialized by rmw, each serialized message is the one the layouts build (an independent reader
    of the bytes), sample after sample, whatever the stamp."""
    rng = np.random.default_rng(1)
    js = messages.JointStateOut(CONTROL_NAMES)
    jp = messages.JointStateOut(CONTROL_NAMES, ("position",), frame_id="base")
    jv = messages.JointStateOut([f"j{i}" for i in range(45)], ("position", "velocity"))
    sp = messages.SetpointOut()
    fields = messages.cloud_fields(messages.POINT_FIELDS)
    cl = messages.CloudOut("world", fields, 115)
    for ns in (1_234_567_890_123, 0, -1_500_000_001, 2**31 * 10**9 - 1):  # refilled: each the sample alone
        stamp = messages.ns_to_stamp(ns)
        q, qd, qdd = rng.normal(size=(3, 13))
        data = rng.normal(size=(115, 9))
        names45 = [f"j{i}" for i in range(45)]
        p45, v45 = rng.normal(size=(2, 45))
        assert deserialize_message(js.fill(stamp, q, qd, qdd), JointState) == \
            messages.joint_state_msg(stamp, CONTROL_NAMES, q, qd, qdd)
        assert deserialize_message(jp.fill(stamp, q), JointState) == \
            messages.joint_state_msg(stamp, CONTROL_NAMES, q, frame_id="base")
        assert deserialize_message(jv.fill(stamp, p45, v45), JointState) == \
            messages.joint_state_msg(stamp, names45, p45, v45)
        # the two arrays as the rows of one array, one strided copy: the same bytes
        assert jv.fill_rows(stamp, np.stack([p45, v45])) == jv.fill(stamp, p45, v45)
        assert js.fill_rows(stamp, np.stack([q, qd, qdd])) == js.fill(stamp, q, qd, qdd)
        assert jp.fill_rows(stamp, q[None]) == jp.fill(stamp, q)
        with pytest.raises(ValueError):
            jv.fill_rows(stamp, p45)  # one row would broadcast: refused
        assert deserialize_message(sp.fill(stamp, q, qd, qdd), JointTrajectory) == \
            messages.setpoint_msg(stamp, q, qd, qdd)
        # stamped in nanoseconds, the same bytes as from the Time message
        assert sp.fill_ns(ns, q, qd, qdd) == sp.fill(stamp, q, qd, qdd)
        assert js.fill_ns(ns, q, qd, qdd) == js.fill(stamp, q, qd, qdd)
        assert deserialize_message(cl.fill(stamp, data, "world"), PointCloud2) == \
            messages.cloud_msg(stamp, "world", fields, data)
        back = deserialize_message(cl.fill(stamp, data, "base_link"), PointCloud2)
        assert back == messages.cloud_msg(stamp, "base_link", fields, data)
        assert np.array_equal(messages.read_cloud(back)[1], data)
    # A strict reader of the bytes (rosbags: no byte after the message but its padding), as a recorder
    # keeps them: the length is the message's, not rmw's estimate of it. The layouts bound to rosbags'
    # classes serialize the same message to the same bytes.
    from handarm_ros import layouts
    from handarm_ros.bags.layouts import ROSBAGS
    from handarm_ros.bags.types import deserialize, serialize

    raw_sp, raw_js, raw_cl = sp.fill(stamp, q, qd, qdd), js.fill(stamp, q, qd, qdd), cl.fill(stamp, data, "world")
    bag_stamp = ROSBAGS.Time(sec=stamp.sec, nanosec=stamp.nanosec)
    assert len(raw_sp) == len(serialize(layouts.setpoint_msg(ROSBAGS, bag_stamp, q, qd, qdd)))
    assert np.array_equal(deserialize(raw_sp, "trajectory_msgs/msg/JointTrajectory").points[0].positions, q)
    assert np.array_equal(deserialize(raw_js, "sensor_msgs/msg/JointState").effort, qdd)
    assert deserialize(raw_cl, "sensor_msgs/msg/PointCloud2").width == 115
    empty = messages.JointStateOut([], ("position",))  # no names: an empty message, still the layout's
    assert deserialize_message(empty.fill(stamp, np.zeros(0)), JointState) == \
        messages.joint_state_msg(stamp, [], np.zeros(0))
    with pytest.raises(ValueError, match="shape"):
        cl.fill(stamp, np.zeros((114, 9)))
    with pytest.raises(ValueError):
        js.fill(stamp, q, qd, np.zeros(12))
    with pytest.raises(ValueError, match="arrays for the fields"):
        js.fill(stamp, q, qd)
