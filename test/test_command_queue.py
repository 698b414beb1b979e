"""The command queue of the hardware loop, without rclpy: admission by stamp, order of application,
the bound, lateness."""
from __future__ import annotations

import numpy as np
import pytest

from handarm_ros.core.command_queue import CommandQueue
from handarm_ros.core.plant import EFFORT, POSITION, VELOCITY

SOURCES = {"setpoint": "set-point", "command": "command"}
MS = 1_000_000


class Recorder:
    """A plant stand-in that records the commands it is given, in order."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, float]] = []

    def command_position(self, q, mask=None, qdd=None):
        self.calls.append(("position", float(q[0])))
        return q

    def command_velocity(self, v, mask=None):
        self.calls.append(("velocity", float(v[0])))

    def command_effort(self, e, mask=None):
        self.calls.append(("effort", float(e[0])))


def _push(queue: CommandQueue, source: str, ns: int, mode: int, value: float, sim_ns: int = 0) -> str | None:
    why = queue.admit(source, ns, sim_ns)
    if why is None:
        queue.push(source, ns, mode, np.full(13, value), np.ones(13, bool))
    return why


def test_applied_in_stamp_order_then_arrival_order_at_their_stamps():
    q = CommandQueue(SOURCES)
    plant = Recorder()
    assert _push(q, "setpoint", 30 * MS, POSITION, 3.0) is None
    assert _push(q, "command", 10 * MS, VELOCITY, 1.0) is None  # each source keeps its own order
    assert _push(q, "command", 30 * MS, EFFORT, 4.0) is None  # same stamp, later arrival: applied after
    assert _push(q, "setpoint", 40 * MS, POSITION, 5.0) is None
    assert q.apply_due(plant, 9 * MS) == 0 and len(q) == 4
    assert q.apply_due(plant, 20 * MS) == 1
    assert plant.calls == [("velocity", 1.0)]
    assert q.apply_due(plant, 30 * MS) == 2
    assert plant.calls[1:] == [("position", 3.0), ("effort", 4.0)]
    assert q.apply_due(plant, 40 * MS) == 1
    assert q.applied == 4 and len(q) == 0 and q.last_applied_stamp_ns == 40 * MS


def test_a_zero_stamp_is_now_and_outside_the_order():
    q = CommandQueue(SOURCES)
    assert _push(q, "command", 50 * MS, POSITION, 1.0) is None
    assert _push(q, "command", 0, POSITION, 2.0) is None  # earlier than 50 ms, but "now"
    plant = Recorder()
    assert q.apply_due(plant, 1 * MS) == 1 and plant.calls == [("position", 2.0)]
    assert q.applied_late == 0  # a zero stamp is never late


def test_stamps_refused_as_the_gate_refuses_them():
    q = CommandQueue(SOURCES, max_lead=0.5)
    why = _push(q, "setpoint", 2_000 * MS, POSITION, 1.0, sim_ns=1_000 * MS)
    assert why is not None and "ahead" in why and "simulated time" in why
    assert _push(q, "setpoint", 1_100 * MS, POSITION, 1.0, sim_ns=1_000 * MS) is None
    why = _push(q, "setpoint", 1_050 * MS, POSITION, 1.0, sim_ns=1_000 * MS)
    assert why is not None and "earlier than" in why
    q.set_max_lead(2.0)
    assert _push(q, "setpoint", 2_000 * MS, POSITION, 1.0, sim_ns=1_000 * MS) is None
    assert len(q) == 2


def test_three_in_order_stamps_behind_reanchor_the_source():
    q = CommandQueue(SOURCES)
    assert _push(q, "setpoint", 900 * MS, POSITION, 0.0) is None
    assert _push(q, "setpoint", 100 * MS, POSITION, 0.0) is not None
    assert _push(q, "setpoint", 101 * MS, POSITION, 0.0) is not None
    assert q.admit("setpoint", 102 * MS, 0) is None
    note = q.push("setpoint", 102 * MS, POSITION, np.zeros(13), np.ones(13, bool))
    assert "re-anchored" in note
    assert q.push("setpoint", 103 * MS, POSITION, np.zeros(13), np.ones(13, bool)) == ""


def test_bounded():
    q = CommandQueue(SOURCES, max_size=3)
    for k in range(3):
        assert _push(q, "command", (k + 1) * MS, POSITION, 0.0) is None
    why = q.admit("command", 10 * MS, 0)
    assert why is not None and "3 commands are already waiting" in why
    q.clear()
    assert len(q) == 0 and q.admit("command", 10 * MS, 0) is None
    with pytest.raises(ValueError, match="max_size"):
        CommandQueue(SOURCES, max_size=0)


def test_late_commands_counted():
    q = CommandQueue(SOURCES, late_ns=MS)
    assert _push(q, "command", 10 * MS, POSITION, 0.0) is None
    assert _push(q, "command", 20 * MS, POSITION, 0.0) is None
    q.apply_due(Recorder(), 11 * MS)  # 1 ms after: not late
    q.apply_due(Recorder(), 22 * MS)  # 2 ms after: late
    assert (q.applied, q.applied_late) == (2, 1)

