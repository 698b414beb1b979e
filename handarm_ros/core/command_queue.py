"""Commands waiting for their stamps, in front of a plant (no rclpy).

A hardware loop takes commands from several sources (the set-points, ros2_control's joint
commands), each with a header stamp. :class:`CommandQueue` admits a command by its stamp (one
:class:`handarm_ros.core.admission.StampGate` per source, against the simulated time), holds it until
the simulated time reaches its stamp, and applies every due command to the plant in stamp order: the
command stamped latest wins and, for equal stamps, the later arrival. A zero stamp means "now" (the
ros2_control topic interface stamps ``now()``), so it is applied at the next step and outside each
source's order.

The queue is bounded (``max_size`` commands): a publisher stamping far ahead cannot grow it without
end, its surplus is refused with the reason.
"""
from __future__ import annotations

import heapq
from typing import NamedTuple, Protocol

import numpy as np
import numpy.typing as npt

from .admission import StampGate
from .plant import EFFORT, POSITION, VELOCITY

MAX_QUEUE = 10_000
# a Command from its fields without NamedTuple's keyword-capable __new__ (a set-point each ms)
_new_command = tuple.__new__


class Commandable(Protocol):
    """What the queue drives: the command methods of :class:`handarm_ros.core.plant.Plant`."""

    def command_position(self, q: npt.NDArray[np.float64], mask: npt.NDArray[np.bool_] | None = None,
                         qdd: npt.NDArray[np.float64] | None = None) -> npt.NDArray[np.float64]: ...

    def command_velocity(self, v: npt.NDArray[np.float64], mask: npt.NDArray[np.bool_] | None = None) -> None: ...

    def command_effort(self, e: npt.NDArray[np.float64], mask: npt.NDArray[np.bool_] | None = None) -> None: ...


class Command(NamedTuple):
    """One queued command; ordered by (stamp, arrival), the heap's order."""

    stamp_ns: int
    arrival: int
    mode: int
    values: npt.NDArray[np.float64]
    mask: npt.NDArray[np.bool_]
    qdd: npt.NDArray[np.float64] | None


class CommandQueue:
    """Stamp admission per source, a bounded heap by stamp, and the application of the due commands.

    ``late_ns``: a command applied more than this after its stamp counts as late (the loop fell behind
    and applied it at a later step than its own)."""

    def __init__(self, sources: dict[str, str], max_lead: float = 1.0, max_size: int = MAX_QUEUE,
                 late_ns: int = 1_500_000):
        if max_size < 1:
            raise ValueError(f"max_size must be >= 1, got {max_size}")
        # source key -> its gate; the value of ``sources`` names one message in refusals
        self.gates = {key: StampGate(what, max_lead, zero_is_now=True) for key, what in sources.items()}
        self.max_size = int(max_size)
        self.late_ns = int(late_ns)
        self._heap: list[Command] = []
        self._arrivals = 0
        self.applied = 0  # commands applied
        self.applied_late = 0  # of which more than late_ns after their stamp
        self.last_applied_stamp_ns = 0

    def __len__(self) -> int:
        return len(self._heap)

    def set_max_lead(self, max_lead: float) -> None:
        for gate in self.gates.values():
            gate.max_lead = float(max_lead)

    def admit(self, source: str, ns: int, sim_ns: int) -> str | None:
        """Why a command of ``source`` stamped ``ns`` cannot be queued at simulated time ``sim_ns``, or None."""
        why = self.gates[source].check(ns, sim_ns)
        if why:
            return why + (" (the simulated time; use_sim_time with publish_clock, or rate_factor 1)"
                          if "ahead" in why else "")
        if len(self._heap) >= self.max_size:
            return f"{self.max_size} commands are already waiting for their stamps"
        return None

    def push(self, source: str, ns: int, mode: int, values: npt.NDArray[np.float64],
             mask: npt.NDArray[np.bool_], qdd: npt.NDArray[np.float64] | None = None) -> str:
        """Queue a command just admitted; returns the gate's re-anchoring note if it re-anchored the
        source's stream ('' otherwise)."""
        if mode not in (POSITION, VELOCITY, EFFORT):
            raise ValueError(f"unknown command mode {mode}")
        gate = self.gates[source]
        note = gate.last_reanchor if gate.accept(ns) else ""
        self._arrivals += 1
        heapq.heappush(self._heap, _new_command(Command, (ns, self._arrivals, mode, values, mask, qdd)))
        return note

    def next_stamp_ns(self) -> int | None:
        return self._heap[0].stamp_ns if self._heap else None

    def apply_due(self, plant: Commandable, now_ns: int) -> int:
        """Apply every queued command stamped at or before ``now_ns`` to ``plant``, in stamp order;
        returns how many."""
        heap = self._heap
        n = 0
        while heap and heap[0][0] <= now_ns:  # (stamp_ns, arrival, ...)
            stamp_ns, _, mode, values, mask, qdd = heapq.heappop(heap)
            if mode == POSITION:
                plant.command_position(values, mask, qdd)
            elif mode == VELOCITY:
                plant.command_velocity(values, mask)
            else:
                plant.command_effort(values, mask)
            n += 1
            self.last_applied_stamp_ns = stamp_ns
            if stamp_ns and now_ns - stamp_ns > self.late_ns:
                self.applied_late += 1
        self.applied += n
        return n

    def clear(self) -> None:
        """Drop the waiting commands (deactivation, cleanup); the counters and stream orders stay."""
        self._heap.clear()

