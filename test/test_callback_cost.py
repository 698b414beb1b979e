"""The nodes' callback-cost figures (nodes.cost.CallbackCost) and the outgoing messages built once
(nodes.messages.JointStateOut, CloudOut, SetpointOut): equal to the messages the layouts build."""
from __future__ import annotations

import numpy as np
import pytest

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
    rng = np.random.default_rng(1)
    stamp = messages.ns_to_stamp(1_234_567_890_123)
    js = messages.JointStateOut(CONTROL_NAMES)
    sp = messages.SetpointOut()
    fields = messages.cloud_fields(messages.POINT_FIELDS)
    cl = messages.CloudOut("world", fields, 115)
    for _ in range(3):  # refilled: each fill is the message of that sample alone
        q, qd, qdd = rng.normal(size=(3, 13))
        data = rng.normal(size=(115, 9))
        assert js.fill(stamp, q, qd, qdd) == messages.joint_state_msg(stamp, CONTROL_NAMES, q, qd, qdd)
        assert js.fill(stamp, q) == messages.joint_state_msg(stamp, CONTROL_NAMES, q)
        assert sp.fill(stamp, q, qd, qdd) == messages.setpoint_msg(stamp, q, qd, qdd)
        assert cl.fill(stamp, data, "world") == messages.cloud_msg(stamp, "world", fields, data)
        names, back = messages.read_cloud(cl.fill(stamp, data, "base"))
        assert cl.msg.header.frame_id == "base" and np.array_equal(back, data)
    with pytest.raises(ValueError, match="shape"):
        cl.fill(stamp, np.zeros((114, 9)))
