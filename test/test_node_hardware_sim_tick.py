"""The pieces of hardware_sim's tick that replaced rclpy calls: the steady clock read as an int (the clock of
the node's timer, rcl's steady time), /clock's bytes refilled (the message rclpy would serialize)."""
from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg

from handarm_ros.nodes import hardware_sim, messages


def test_the_steady_read_is_rcl_steady_time():
    steady = Clock(clock_type=ClockType.STEADY_TIME)  # the clock of the node's timer
    for _ in range(200):
        a = hardware_sim._steady_ns()
        b = steady.now().nanoseconds
        c = hardware_sim._steady_ns()
        assert a <= b <= c and c - a < 50_000_000  # one clock: rcl's reading between two of ours
    assert abs(hardware_sim._steady_ns() - time.monotonic_ns()) < 50_000_000


def test_clock_bytes_are_the_serialized_message():
    m = ClockMsg()
    out = messages.Serialized(m, m.clock, ())
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_766_620_800_123_456_789, 2**31 * 1_000_000_000 - 1):
        assert out.fill_ns(ns) == serialize_message(ClockMsg(clock=messages.ns_to_stamp(ns)))
