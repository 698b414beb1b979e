"""The motion input of the nodes that follow the robot's motion (kinematics, inverse_dynamics).

Parameter ``source`` picks it:

* ``setpoint``: ``handarm/setpoint`` (trajectory_msgs/JointTrajectory): q, qd, qdd as commanded (empty
  velocities or accelerations are zeros); an equal stamp is accepted (a repeated command);
* ``measured``: ``handarm/actuator_states`` (sensor_msgs/JointState, position and velocity of the 13):
  qdd from :class:`handarm_ros.core.estimation.AccelerationEstimator` (filtered backward difference of
  the velocities, cut-off ``accel_cutoff_hz``); each stamp must be later than the previous one.

Stamps follow :class:`handarm_ros.core.admission.StampGate`: more than ``max_lead`` s ahead of the
node's clock is refused; earlier than the previous accepted one is refused until 3 consecutive
in-order stamps re-anchor the stream (a restarted publisher), with a log line and a diagnostics note.
Positions outside the model's admissible ranges, widened by ``range_tolerance`` of each span, are
refused (hardware_sim clamps its commands to the same ranges), and so are velocities over
``max_speed_factor`` x an actuator's no-load speed and accelerations (set, or estimated from the
measured velocities) over ``max_acceleration``.

Both sources are raw subscriptions: the callback gets the message's CDR bytes. A message of the layout
the project's own publishers write (the generator's SetpointOut, hardware_sim's JointStateOut, for the
names list last taken) is read from its bytes (messages.RawReader: some 1 us, where rclpy builds a
message object in about 20); any other message is deserialized and read as a message, by the same
checks and with the same reasons (bytes that are no message are refused as such).

A change of source, and a backward jump of the ROS clock (a simulator restarted /clock), start a new
time line: no order to keep with the old stamps, no velocity to difference. The estimator advances
only when the node accepts the sample, so a refused sample never enters it.
"""
from __future__ import annotations

import array
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
from builtin_interfaces.msg import Time
from rclpy.clock import JumpThreshold
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..core.admission import ADMITTED, MAX_ACCELERATION, RANGE_TOLERANCE, SPEED_FACTOR, SampleLimits, StampGate
from ..core.estimation import AccelerationEstimator
from ..core.model import CONTROL_NAMES, N_CONTROL
from ..layouts import name_order
from ..core.playback import no_load_speeds
from . import messages
from .diagnostics import OK, WARN, Refusals, status
from .params import Param
from .qos import ACTUATOR_STATES, SETPOINT, STREAM
from .cost import CallbackCost

SOURCES = {"setpoint": SETPOINT, "measured": ACTUATOR_STATES}
ACCEL_MAX_GAP = 0.5  # s: a gap this long is a new motion, not a slow sample (the estimator restarts)
REFUSAL_HOLD_NS = 2_000_000_000  # the input status says WARN this long after the last refusal

PARAMS = (
    Param("source", "setpoint", "input: the set-points (handarm/setpoint) or the measured actuator states "
          "(handarm/actuator_states, accelerations estimated)", choices=tuple(SOURCES)),
    Param("accel_cutoff_hz", 50.0, "cut-off of the low-pass filter on the backward difference of the measured "
          "velocities (Hz); the estimate lags about 1 / (2 pi f_c); far above the sample rate it is the raw "
          "difference", range=(0.1, 1.0e5)),
    Param("max_lead", 1.0, "an input stamped further ahead of this node's clock is refused (s)",
          range=(0.0, 3600.0)),
    Param("range_tolerance", RANGE_TOLERANCE, "positions outside the admissible ranges widened by this "
          "fraction of each span are refused", range=(0.0, 1.0)),
    Param("max_speed_factor", SPEED_FACTOR, "velocities over this many times each actuator's no-load speed "
          "(at its nominal voltage) are refused", range=(1.0, 1.0e6)),
    Param("max_acceleration", MAX_ACCELERATION, "accelerations (set or estimated) over this are refused "
          "(rad/s^2, m/s^2)", range=(1.0, 1.0e12)),
)

# compute(stamp, q, qd, qdd) publishes the node's outputs and returns None, or returns the reason it refuses
Vector = npt.NDArray[np.float64]
Compute = Callable[[messages.StampLike, Vector, Vector, Vector], "str | None"]

_perf_ns = time.perf_counter_ns  # read twice a callback: one global lookup instead of an attribute chain


def _snapshot(estimator: AccelerationEstimator) -> AccelerationEstimator:
    """A shallow copy (what copy.copy gives for this plain object, without its reduce protocol: a fifth of
    the cost). update() replaces the estimator's arrays, never writes into them, so it is a snapshot."""
    trial = object.__new__(type(estimator))
    trial.__dict__.update(estimator.__dict__)
    return trial


class MotionInput:
    """Subscribes ``node`` to its source and calls ``compute`` once per good sample."""

    def __init__(self, node: Any, source: str, cutoff_hz: float, compute: Compute,
                 on_restart: Callable[[], None] | None = None):
        self.node = node
        self._compute = compute
        self._on_restart = on_restart
        self.refusals = Refusals(node)
        self.estimator = AccelerationEstimator(N_CONTROL, cutoff_hz, ACCEL_MAX_GAP)
        self.samples = 0  # accepted since start
        self.compute_ns = 0  # callback time of the last accepted sample
        self.cost = CallbackCost()  # the callbacks' median and worst over the last second
        self.last_reason = ""
        self._stamp: messages.StampLike | None = None  # header stamp of the last accepted sample
        self._max_ns = 0
        self._refused_at_ns = -REFUSAL_HOLD_NS
        self._last_ns: int | None = None
        self._origin_ns = 0  # estimator time origin: float seconds from here keep ns resolution
        self._rate = 0.0
        self._rate_count = 0
        self._rate_t0 = time.monotonic()
        self.source = ""
        self._sub: Any = None
        self._ranges = node.model.admissible_ranges
        self._no_load = no_load_speeds(node.model)
        self._limit = {"range_tolerance": RANGE_TOLERANCE, "max_speed_factor": SPEED_FACTOR,
                       "max_acceleration": MAX_ACCELERATION}
        self.gate = StampGate("set-point")
        if node.has_parameter("max_lead"):
            self.gate.max_lead = float(node.get_parameter("max_lead").value)
        for name in self._limit:
            if node.has_parameter(name):
                self._limit[name] = float(node.get_parameter(name).value)
        self._set_limits()
        node.add_post_set_parameters_callback(self._on_params)
        self.subscribe(source)
        # The input's arrays, allocated once, and the order of the last names list seen (set-points, states).
        self._sample = np.zeros((3, N_CONTROL))  # gather's output: q, qd, qdd as its rows
        self._q, self._qd, self._qdd = self._sample
        self._no_qdd = np.zeros(N_CONTROL)  # a state's "accelerations" for gather: zeros pass any limit
        self._names: list[str] = list(CONTROL_NAMES)
        self._order = name_order(self._names)
        self._state_names: list[str] = list(CONTROL_NAMES)
        self._state_order = self._order
        # The byte readers of the usual layouts (see _on_setpoint_raw), for the names lists above.
        self._readers: dict[tuple[bool, tuple[str, ...]], messages.RawReader] = {}
        self._sp_reader, self._sp_for = self._reader(self._names, True), self._names
        self._st_reader, self._st_for = self._reader(self._state_names, False), self._state_names
        # The gather of both paths compiled (or loaded from numba's cache) now, not at the first sample.
        zeros = array.array("d", bytes(8 * N_CONTROL))
        self.limits.gather(zeros, zeros, zeros, self._order, self._sample)
        self.limits.gather(zeros, zeros, self._no_qdd, self._order, self._sample)
        p, v, a = self._sp_reader.views  # the readers' aligned float64 views (both readers': one signature)
        self.limits.gather(p, v, a, self._order, self._sample)
        self._clock = node.get_clock()
        self._clock_handle = self._clock.handle
        self._system_time = False  # see _time_source
        self._time_source()
        self._jump: Any = self._clock.create_jump_callback(
            JumpThreshold(min_forward=None, min_backward=Duration(nanoseconds=-1), on_clock_change=True),
            post_callback=self._on_jump)

    def _set_limits(self) -> None:
        lim = self._limit
        self.limits = SampleLimits(self._ranges, self._no_load, lim["range_tolerance"], lim["max_speed_factor"],
                                   lim["max_acceleration"])

    def _on_params(self, changes: list[Parameter]) -> None:
        for c in changes:
            if c.name == "max_lead":
                self.gate.max_lead = float(c.value)
            elif c.name in self._limit:
                self._limit[c.name] = float(c.value)
                self._set_limits()

    def subscribe(self, source: str) -> None:
        if self._sub is not None:
            self.node.destroy_subscription(self._sub)
        self.source = source
        self.gate.what = "state" if source == "measured" else "set-point"
        self.gate.strict = source == "measured"
        # raw: the callbacks get the CDR bytes, read by a RawReader when of the usual layout (see
        # messages.RawReader: rclpy's message objects cost more than the rest of the callback)
        if source == "measured":
            self._sub = self.node.create_subscription(JointState, SOURCES[source], self._on_state_raw, STREAM,
                                                      raw=True)
        else:
            self._sub = self.node.create_subscription(JointTrajectory, SOURCES[source], self._on_setpoint_raw,
                                                      STREAM, raw=True)
        self.restart()

    def restart(self) -> None:
        self._last_ns = None
        self.gate.reset()
        self.estimator.reset()
        if self._on_restart is not None:
            self._on_restart()

    @property
    def stamp(self) -> Time | None:
        """The header stamp of the last accepted sample (a Time built when asked: the fast paths keep a
        messages.Stamp)."""
        return None if self._stamp is None else messages.to_time(self._stamp)

    @property
    def from_bytes(self) -> int:
        """Messages read from their bytes (a RawReader took them), of the readers kept now."""
        return sum(r.taken for r in self._readers.values())

    def set_cutoff(self, hz: float) -> None:
        self.estimator.cutoff_hz = float(hz)

    @property
    def topic(self) -> str:
        return self.node.resolve_topic_name(SOURCES[self.source])

    def refuse(self, kind: str, reason: str) -> None:
        self.refusals(kind, reason)
        self.last_reason = f"{kind}: {reason}"
        self._refused_at_ns = time.monotonic_ns()
        self.node.diagnostics.changed()

    def _on_jump(self, jump: Any) -> None:
        self._time_source()
        self.restart()

    def _time_source(self) -> None:
        # A ROS-time clock that /clock does not drive (use_sim_time false) is the system time, rcl's
        # clock_gettime(CLOCK_REALTIME), which time.time_ns() reads for a twentieth of the call through
        # rclpy. rcl calls the jump callback (on_clock_change) after it switches /clock on or off.
        handle = self._clock_handle
        with handle:
            self._system_time = (self._clock.clock_type == ClockType.ROS_TIME
                                 and not handle.get_ros_time_override_is_enabled())

    def _now_ns(self) -> int:
        if self._system_time:
            return time.time_ns()
        # the clock's value as an int: rclpy's Clock.now() wraps it in a Time object first
        handle = self._clock_handle
        with handle:  # held while read, as Clock.now() does
            return int(handle.get_now().nanoseconds)

    def _on_setpoint_raw(self, blob: bytes) -> None:
        t0 = _perf_ns()
        # The usual set-point (SetpointOut's layout, the names of the last one) read from its bytes and
        # gathered in one compiled pass; anything else, and a sample gather refuses (for the reason), is
        # deserialized and taken as a message (_on_setpoint).
        if self._sp_for is not self._names:  # the checked path took a new names list: its layout
            self._sp_reader, self._sp_for = self._reader(self._names, True), self._names
        reader = self._sp_reader
        if reader.take(blob):
            p, v, a = reader.views
            if self.limits.gather(p, v, a, self._order, self._sample) == ADMITTED:
                stamp = reader.stamp(blob)
                ns = self._stamp_admitted(stamp, "setpoint")
                if ns is not None:
                    self._accept(stamp, ns, self._q, self._qd, self._qdd, None, t0)
                return
        msg, why = messages.deserialize(blob, JointTrajectory)
        if msg is None:
            return self.refuse("setpoint", why)
        self._on_setpoint(msg, t0)

    def _reader(self, names: list[str], setpoint: bool) -> messages.RawReader:
        """The RawReader of the set-points (or states) of these names, kept for a few names lists (a stream
        that alternates between two orders does not rebuild one per message)."""
        key = (setpoint, tuple(names))
        reader = self._readers.get(key)
        if reader is None:
            if len(self._readers) >= 8:
                self._readers.clear()
            reader = self._readers[key] = (messages.setpoint_reader(names) if setpoint
                                           else messages.joint_state_reader(names))
        return reader

    def _on_setpoint(self, msg: JointTrajectory, t0: int | None = None) -> None:
        if t0 is None:
            t0 = _perf_ns()
        # The usual set-point (one point, q, qd and qdd given, the names of the last one) in one compiled
        # pass over its arrays (SampleLimits.gather); anything else, and any refusal of its values, by the
        # readers and checks below, which give the reasons.
        points = msg.points
        if len(points) == 1:
            pt = points[0]
            p, v, a = pt.positions, pt.velocities, pt.accelerations
            names = msg.joint_names
            if (names == self._names and len(p) == len(v) == len(a) == N_CONTROL
                    and type(p) is type(v) is type(a) is array.array and p.typecode == v.typecode
                    == a.typecode == "d"):
                code = self.limits.gather(p, v, a, self._order, self._sample)
                if code == ADMITTED:
                    stamp = msg.header.stamp
                    ns = self._stamp_admitted(stamp, "setpoint")
                    if ns is not None:
                        self._accept(stamp, ns, self._q, self._qd, self._qdd, None, t0)
                    return
        self._on_setpoint_checked(msg, t0)

    def _stamp_admitted(self, stamp: messages.StampLike, kind: str) -> int | None:
        """The stamp in ns if the stamp rule admits it; else the sample is refused with the rule's reason."""
        ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        why = self.gate.check(ns, self._now_ns())
        if why:
            self.refuse(kind, why)
            return None
        return ns

    def _on_setpoint_checked(self, msg: JointTrajectory, t0: int) -> None:
        """The set-point read and checked in full, each refusal with its reason."""
        try:
            ns, q, qd, qdd = messages.read_setpoint(msg)
        except messages.BadMessage as exc:
            return self.refuse("setpoint", str(exc))
        names = list(msg.joint_names)
        if names != self._names:  # a new names list, valid (read_setpoint took it): its order
            self._names, self._order = names, name_order(names)
        why = self._admit(ns, q) or self._rates(qd, qdd)
        if why:
            return self.refuse("setpoint", why)
        self._accept(msg.header.stamp, ns, q, qd, qdd, None, t0)

    def _admit(self, ns: int, q: Vector) -> str | None:
        """Why a sample stamped ns at positions q is refused before any computation, or None."""
        why = self.gate.check(ns, self._now_ns())
        if why is None:
            why = self.limits.positions(q)
        return why

    def _rates(self, qd: Vector, qdd: Vector) -> str | None:
        return self.limits.rates(qd, qdd)

    def _on_state_raw(self, blob: bytes) -> None:
        t0 = _perf_ns()
        # The usual state (JointStateOut's layout of position, velocity and effort, the names of the last
        # one) read from its bytes, as _on_setpoint_raw reads a set-point; anything else as a message.
        if self._st_for is not self._state_names:
            self._st_reader, self._st_for = self._reader(self._state_names, False), self._state_names
        reader = self._st_reader
        if reader.take(blob):
            views = reader.views
            if self.limits.gather(views[0], views[1], self._no_qdd, self._state_order, self._sample) == ADMITTED:
                stamp = reader.stamp(blob)
                ns = self._stamp_admitted(stamp, "measured")
                if ns is not None:
                    self._estimate(stamp, ns, self._q, self._qd, True, t0)
                return
        msg, why = messages.deserialize(blob, JointState)
        if msg is None:
            return self.refuse("measured", why)
        self._on_state(msg, t0)

    def _on_state(self, msg: JointState, t0: int | None = None) -> None:
        if t0 is None:
            t0 = _perf_ns()
        # The usual state (the names of the last one, 13 positions and velocities) in one compiled pass
        # (SampleLimits.gather, zeros for the accelerations, which come from the estimator); anything
        # else, and any refusal of its values, by the reader and checks of _on_state_checked, which give
        # the reasons, in the same order.
        p, v = msg.position, msg.velocity
        if (msg.name == self._state_names and len(p) == len(v) == N_CONTROL
                and type(p) is type(v) is array.array and p.typecode == v.typecode == "d"):
            code = self.limits.gather(p, v, self._no_qdd, self._state_order, self._sample)
            if code == ADMITTED:
                stamp = msg.header.stamp
                ns = self._stamp_admitted(stamp, "measured")
                if ns is not None:
                    self._estimate(stamp, ns, self._q, self._qd, True, t0)
                return
        self._on_state_checked(msg, t0)

    def _on_state_checked(self, msg: JointState, t0: int) -> None:
        """The state read and checked in full, each refusal with its reason."""
        try:
            ns, _, f = messages.read_joint_state(msg, CONTROL_NAMES, ("position", "velocity"))
        except messages.BadMessage as exc:
            return self.refuse("measured", str(exc))
        names = list(msg.name)
        if names != self._state_names:  # a new names list, valid (read_joint_state took it): its order
            self._state_names, self._state_order = names, name_order(names)
        why = self._admit(ns, f["position"])
        if why:
            return self.refuse("measured", why)
        self._estimate(msg.header.stamp, ns, f["position"], f["velocity"], False, t0)

    def _estimate(self, stamp: messages.StampLike, ns: int, q: Vector, qd: Vector, speeds_checked: bool,
                  t0: int) -> None:
        """The accelerations of an admitted state, then their check; ``speeds_checked``: gather has
        compared the velocities already."""
        trial = _snapshot(self.estimator)
        last = self.gate.last_ns
        if last is None or ns < last:
            # a new time line: the first sample, or a stream re-anchored behind the last one
            self._origin_ns = ns
            trial.reset()
        try:
            qdd = trial.update((ns - self._origin_ns) * 1e-9, qd)
        except ValueError as exc:  # two stamps closer than the float seconds resolve
            return self.refuse("measured", str(exc))
        why = self.limits.accelerations(qd, qdd) if speeds_checked else self._rates(qd, qdd)
        if why:  # the estimator keeps its state: a refused sample never enters it
            return self.refuse("measured", why)
        self._accept(stamp, ns, q, qd, qdd, trial, t0)

    def _accept(self, stamp: messages.StampLike, ns: int, q: Vector, qd: Vector, qdd: Vector,
                estimator: AccelerationEstimator | None, t0: int) -> None:
        reason = self._compute(stamp, q, qd, qdd)
        if reason is not None:
            return self.refuse(self.source, reason)
        if estimator is not None:
            self.estimator = estimator
        if self.gate.accept(ns):
            self.node.get_logger().warning(self.gate.last_reanchor)
            self.node.diagnostics.changed()
        self._last_ns = ns
        self._stamp = stamp
        self.samples = samples = self.samples + 1
        self._rate_count += 1
        self.compute_ns = cost = _perf_ns() - t0
        self.cost.add(cost)
        if cost > self._max_ns:
            self._max_ns = cost
        if samples == 1:
            self.node.diagnostics.changed()

    def status(self, name: str, extra: dict[str, Any] | Callable[[], dict[str, Any]] | None = None) -> Any:
        """The node's input status: WARN for a while after a refusal, rates and compute times (gathered
        when the status is sent; ``extra``: the node's own values, or a function returning them)."""
        now = time.monotonic()
        if now - self._rate_t0 >= 1.0:
            self._rate = self._rate_count / (now - self._rate_t0)
            self._rate_count = 0
            self._rate_t0 = now
            compute_max, self._max_ns = self._max_ns, 0
        else:
            compute_max = self._max_ns
        topic = self.topic
        key = None
        if time.monotonic_ns() - self._refused_at_ns < REFUSAL_HOLD_NS:
            level, message = WARN, f"refused {self.last_reason}"
        elif self.samples == 0:
            level, message = OK, f"waiting for {topic}"
        else:  # the rate in the message is no change: the array each period brings it
            level, message, key = OK, f"{self._rate:.0f} Hz from {topic}", f"from {topic}"
        rate, samples, compute_ns = self._rate, self.samples, self.compute_ns

        def values() -> dict[str, Any]:
            own = (extra() if callable(extra) else extra) or {}
            out = {"source": self.source, "input topic": topic, "input rate (Hz)": rate,
                   "samples": samples, "refused": self.refusals.total(), **own,
                   "last compute time (us)": compute_ns * 1e-3, "max compute time (us)": compute_max * 1e-3,
                   **self.cost.values()}
            out.update(self.refusals.values())
            out["stamp re-anchors"] = self.gate.reanchors
            if self.gate.last_reanchor:
                out["last stamp re-anchor"] = self.gate.last_reanchor
            return out

        return status(self.node, name, level, message, values, key)

    def destroy(self) -> None:
        if self._jump is not None:
            self._jump.unregister()
            self._jump = None
