"""The nodes' /diagnostics publisher (nodes/diagnostics.py), on a real node in a private context: every
status each period; on a change, at most 10 times a second, only the statuses whose level or message
changed; a change inside the 100 ms is published when they end; statuses cheap until sent."""
from __future__ import annotations

import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from handarm_ros.nodes.diagnostics import OK, WARN, Diagnostics, Status, kv, status
from handarm_ros.nodes.qos import DIAGNOSTICS, DIAGNOSTICS_TOPIC


class Source:
    """Three statuses whose levels and messages a test sets; counts the collections."""

    def __init__(self, node):
        self.node = node
        self.state = {"a": (OK, "fine"), "b": (OK, "fine"), "c": (OK, "fine")}
        self.collected = 0

    def __call__(self) -> list[Status]:
        self.collected += 1
        return [status(self.node, k, lvl, msg, {"value": 1.5, "count": 3, "text": "x"})
                for k, (lvl, msg) in self.state.items()]


def rig(ros, period=30.0):
    node = ros.add(rclpy.create_node("diag_test", context=ros.context))
    src = Source(node)
    diag = Diagnostics(node, src, period=period)
    got: list[DiagnosticArray] = []
    ros.helper.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, got.append, DIAGNOSTICS)
    ros.spin_until(lambda: diag._pub.get_subscription_count() > 0, 10, "the test's subscription")
    return node, src, diag, got


def past_window(node, diag) -> bool:
    return node.get_clock().now().nanoseconds - diag._last_ns > 100_000_000


def names(arr: DiagnosticArray) -> list[str]:
    return [s.name.rpartition(": ")[2] for s in arr.status]


def test_status_is_named_after_the_node_and_sent_as_diagnostic_status(ros):
    node = ros.add(rclpy.create_node("diag_named", namespace="left", context=ros.context))
    s = status(node, "plant", 1, "slow", {"margin": 0.25, "steps": 7, "mode": "coupled", "tiny": 1.23456789e-7})
    assert (s.name, s.hardware_id, s.level, s.message) == ("/left/diag_named: plant", "/left/diag_named", WARN, "slow")
    m = s.to_msg()
    assert isinstance(m, DiagnosticStatus) and (m.name, m.level, m.message) == (s.name, WARN, "slow")
    # floats to 6 significant digits, the rest as str: what the KeyValues said before they were deferred
    assert [(v.key, v.value) for v in m.values] == [("margin", "0.25"), ("steps", "7"), ("mode", "coupled"),
                                                      ("tiny", "1.23457e-07")]
    assert kv("x", 2.0) == KeyValue(key="x", value="2")
    assert s.values is s.values  # built once


def round_names(got, start):
    """The names of the arrays from ``start`` on, in order, as one list."""
    return [n for a in got[start:] for n in names(a)]


def test_on_change_only_the_changed_statuses_then_every_status_each_period(ros):
    node, src, diag, got = rig(ros, period=0.5)
    ros.spin_until(lambda: sorted(round_names(got, 0)) == ["a", "b", "c"], 5, "the first period's statuses")
    # a period's statuses come in slices: the five ticks of 0.5 s carry at most one of the three each
    assert [len(a.status) for a in got] == [1, 1, 1]
    n = len(got)
    # nothing changed: a look publishes nothing
    ros.spin_until(lambda: past_window(node, diag), 5, "the end of the 100 ms window")
    diag.changed()
    assert src.collected >= 2
    ros.spin_for(0.05)
    assert len(got) == n
    # one status changes: an array of that one alone
    src.state["b"] = (WARN, "hot")
    diag.changed()
    ros.spin_until(lambda: len(got) > n, 5, "the on-change array")
    assert names(got[n]) == ["b"] and got[n].status[0].level == WARN and got[n].status[0].message == "hot"
    # the next period brings all three again, b as it is now
    ros.spin_until(lambda: sorted(round_names(got, n + 1)) == ["a", "b", "c"], 5, "the next period's statuses")
    last = {s.name.rpartition(": ")[2]: s.message for a in got[n + 1:] for s in a.status}
    assert last == {"a": "fine", "b": "hot", "c": "fine"}


def test_a_period_of_many_statuses_goes_out_in_ten_slices_each_status_once(ros):
    node = ros.add(rclpy.create_node("diag_slices", context=ros.context))
    src = Source(node)
    src.state = {f"s{k:02d}": (OK, "fine") for k in range(25)}
    diag = Diagnostics(node, src, period=1.0)
    got: list[DiagnosticArray] = []
    ros.helper.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, got.append, DIAGNOSTICS)
    ros.spin_until(lambda: diag._pub.get_subscription_count() > 0, 10, "the test's subscription")
    ros.spin_until(lambda: len(round_names(got, 0)) >= 25, 5, "a period's statuses")
    first = round_names(got, 0)[:25]
    assert first == sorted(src.state)  # each once, in the node's order
    sizes = [len(a.status) for a in got]
    assert max(sizes) == 3 and sum(sizes[:9]) == 25  # ceil(25 / 10) a slice: nine arrays, 100 ms apart
    stamps = [a.header.stamp.sec + a.header.stamp.nanosec * 1e-9 for a in got[:9]]
    assert all(0.05 < b - a < 0.3 for a, b in zip(stamps, stamps[1:], strict=False))


def test_a_change_key_makes_a_live_figure_in_the_message_no_change(ros):
    node, src, diag, got = rig(ros)
    keyed = {"load": 10}

    def collect():
        return [status(node, "actuator", OK, f"load {keyed['load']} %", {"load": keyed["load"]}, key="ok")]

    diag._collect = collect
    diag.publish()
    ros.spin_until(lambda: len(got) == 1, 5, "the first array")
    ros.spin_until(lambda: past_window(node, diag), 5, "the end of the 100 ms window")
    keyed["load"] = 55
    diag.changed()  # the figure alone moved: nothing is sent
    ros.spin_for(0.15)
    assert len(got) == 1
    diag.publish()  # the whole array carries the figure as it is now
    ros.spin_until(lambda: len(got) == 2, 5, "the second array")
    assert got[1].status[0].message == "load 55 %"


def test_values_given_as_a_function_are_gathered_only_for_a_status_sent():
    calls = []

    def gather():
        calls.append(1)
        return {"x": 1.0}

    s = Status("n: a", WARN, "m", "n", gather)
    assert calls == [] and s.key == (WARN, "m")
    assert [(v.key, v.value) for v in s.to_msg().values] == [("x", "1")] and calls == [1]
    s.to_msg()
    assert calls == [1]


def test_a_change_inside_100_ms_is_published_once_when_they_end(ros):
    node, src, diag, got = rig(ros)
    diag.publish()  # every status, and the start of a 100 ms window
    ros.spin_until(lambda: len(got) == 1, 5, "the first array")
    t_first = time.monotonic()
    src.state["a"] = (WARN, "one")
    diag.changed()
    src.state["c"] = (WARN, "two")
    diag.changed()  # still inside: one deferred publication for both
    ros.spin_until(lambda: len(got) >= 2, 5, "the deferred array")
    assert time.monotonic() - t_first > 0.05  # not at once
    assert sorted(names(got[1])) == ["a", "c"]
    ros.spin_for(0.25)
    assert len(got) == 2  # one publication for the two changes


def test_at_most_ten_on_change_arrays_a_second(ros):
    node, src, diag, got = rig(ros)
    diag.publish()
    t0 = time.monotonic()
    k = 0
    while time.monotonic() - t0 < 1.0:  # a status changing at every look, as fast as the node looks
        k += 1
        src.state["a"] = (WARN, f"change {k}")
        diag.changed()
        ros.executor.spin_once(timeout_sec=0.001)
    assert k > 100
    assert 1 + 5 <= len(got) <= 1 + 11  # the first array, then ~10 a second
