"""inverse_dynamics node: actuator efforts and joint reactions of the incoming motion, and actuator loads.

Per input sample one compiled call (:class:`handarm_ros.core.stream.SampleDynamics`: the core's compiled
kinematics and inverse-dynamics kernels, chapters 5 and 6 of the thesis) and two messages, each with
the header stamp of that input:

* ``handarm/actuator_efforts`` (sensor_msgs/JointState): the 13 actuators (CONTROL_NAMES), ``effort``
  the motor effort of (6.12) plus the armature term (N m for the servos, N for the linear actuators;
  positive drives the parameter towards increasing values), ``position`` and ``velocity`` the input's
  (rad, rad/s; m, m/s), so one message is self-contained;
* ``handarm/joint_reactions`` (sensor_msgs/PointCloud2, unless ``publish_reactions`` is false): the 61
  joints of ``model.joint_names`` in that order, fields ``x y z fx fy fz mx my mz`` (float64): the
  joint's point (m), the force (N) and moment (N m) the joint exerts on its child body, global frame
  (docs/dynamics.md); the names, one per line, on the latched ``handarm/joint_reactions/names``.

``handarm/wrench_markers`` (visualization_msgs/MarkerArray, off by default, at ``wrench_marker_rate``):
arrows of the tip forces and moments at each fingertip E and of the ``wrench_marker_reactions``
largest joint forces at their joints.

Loads: gravity (parameter), a payload on the hand plate (parameters ``payload.*``, built into the
model by :func:`handarm_ros.core.dynamics.with_payload`), and at each fingertip E the sum of a constant
(parameters ``tip_force.finger_N``, ``tip_moment.finger_N``) and the last wrench received on
``handarm/tip_wrench/finger_N`` (geometry_msgs/WrenchStamped, force and torque in the global frame:
``frame_id`` '' or 'world'), dropped ``tip_wrench_timeout`` seconds after it arrived (0: held until
the next one).

With ``source: measured`` the input is ``handarm/actuator_states`` (positions and velocities); the
accelerations come from :class:`handarm_ros.core.estimation.AccelerationEstimator` (filtered backward
difference, cut-off ``accel_cutoff_hz``; restarted on the first sample, after a gap over 0.5 s, on a
change of source and on a backward jump of the ROS clock).

/diagnostics, ~1 Hz and on change: one status per actuator, WARN while the current sample exceeds
its rating by the rule of handarm_ros.sizing (|effort| over the stall torque or nominal force, speed
over the rated speed, or, for servos, |torque| over the torque-speed line stall x (1 - |w| / w0) at
the current speed; :class:`handarm_ros.core.stream.ActuatorLoad`), and one ``input`` status.

Refused, with a throttled log line and a WARN on the ``input`` status, the node keeping its last good
state: non-finite values, wrong lengths, unknown, missing or duplicated names, a stamp refused by the
stamp rule of :mod:`handarm_ros.nodes.inputs`, a position outside its admissible range, a pose where a
linkage cannot assemble, a sample whose results are not finite (caused by a topic's tip wrench: that
wrench is named and dropped); a wrench with a non-finite value, in another frame, over
``max_tip_force`` / ``max_tip_moment`` or refused by the stamp rule; a parameter value the core refuses
(the reason is the core's message).
"""
from __future__ import annotations

import functools
import sys
from typing import Any

import numpy as np
from geometry_msgs.msg import Point, WrenchStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray
from rclpy.parameter import Parameter
import numpy.typing as npt
from rclpy.timer import Timer

from ..core.admission import StampGate, wrench_too_large
from ..core.dynamics import Loads, check_loads, with_payload
from ..core.errors import HandarmError
from ..core.model import CONTROL_NAMES, N_CONTROL, N_FINGERS, Model
from ..core.stream import ActuatorLoad, SampleDynamics
from ..core.rating import RATIO_TOL
from . import inputs, messages
from .diagnostics import OK, STALE, WARN, Diagnostics, Status, status
from .params import Param, declare, load_model_param
from .qos import ACTUATOR_EFFORTS, JOINT_REACTIONS, LATCHED, STREAM, TIP_WRENCH, WRENCH_MARKERS
from .runner import run

GLOBAL_FRAMES = ("", "world")  # frame ids a tip wrench may be given in: frame 0, the URDF's root link
FINGERS = tuple(range(1, N_FINGERS + 1))
TIP_PARAMS = tuple(f"{kind}.finger_{d}" for kind in ("tip_force", "tip_moment") for d in FINGERS)
PAYLOAD_PARAMS = ("payload.mass", "payload.com", "payload.inertia")
LOAD_PARAMS = ("gravity",) + TIP_PARAMS

MODEL_PARAM = Param("model", "", "model file ('' = the default config/handarm.yaml)", read_only=True)


def params(gravity: npt.ArrayLike) -> tuple[Param, ...]:
    """The parameters after ``model``; gravity's default is the model's."""
    out = [
        *inputs.PARAMS,
        Param("publish_reactions", True, "publish handarm/joint_reactions (the efforts are published always)"),
        Param("gravity", [float(x) for x in np.ravel(gravity)], "gravity, 3 numbers, m/s^2, global frame (default the "
              "model's)"),
        Param("payload.mass", 0.0, "mass of a rigid payload on the hand plate (kg, 0 = none)"),
        Param("payload.com", [0.0, 0.0, 0.0], "centre of mass of the payload, 3 numbers, m, frame 7"),
        Param("payload.inertia", [0.0] * 9, "inertia of the payload about its centre of mass, 9 numbers "
              "(3 x 3 row by row), kg m^2, frame 7; zeros = a point mass"),
    ]
    for d in FINGERS:
        out.append(Param(f"tip_force.finger_{d}", [0.0, 0.0, 0.0], f"constant force at fingertip E of finger {d}, "
                         "3 numbers, N, global frame (added to the handarm/tip_wrench topic's)"))
    for d in FINGERS:
        out.append(Param(f"tip_moment.finger_{d}", [0.0, 0.0, 0.0], f"constant moment at fingertip E of finger "
                         f"{d}, 3 numbers, N m, global frame (added to the handarm/tip_wrench topic's)"))
    out += [
        Param("tip_wrench_timeout", 0.0, "seconds after its arrival that a tip wrench received on "
              "handarm/tip_wrench/finger_N is dropped (0 = held until the next one)", range=(0.0, 3600.0)),
        Param("max_tip_force", 1000.0, "a tip wrench on handarm/tip_wrench/finger_N with a larger |force| is "
              "refused (N; the CLI warns above the same figure)", range=(0.0, 1.0e9)),
        Param("max_tip_moment", 1000.0, "a tip wrench on handarm/tip_wrench/finger_N with a larger |moment| is "
              "refused (N m)", range=(0.0, 1.0e9)),
        Param("frame_id", "world", "frame of the reaction cloud and the markers: the global frame 0, the "
              "URDF's root link"),
        Param("wrench_markers", False, "publish handarm/wrench_markers"),
        Param("wrench_marker_rate", 10.0, "rate of handarm/wrench_markers (Hz)", range=(0.1, 100.0)),
        Param("wrench_marker_scale", 0.01, "arrow length per N (forces) and per N m (moments), m",
              range=(1e-6, 10.0)),
        Param("wrench_marker_reactions", 5, "number of the largest joint forces drawn", range=(0, 61)),
    ]
    return tuple(out)




def _vec(value: Any, n: int, name: str) -> np.ndarray:
    x = np.asarray(list(value), dtype=float)
    if x.shape != (n,):
        raise ValueError(f"{name} must be {n} numbers, got {len(x)}")
    return x


class InverseDynamicsNode(Node):
    """Set-points or measured actuator states in; efforts, joint reactions, loads diagnostics out."""

    def __init__(self, node_name: str = "inverse_dynamics", **kwargs: Any):
        super().__init__(node_name, **kwargs)
        self.base_model = load_model_param(declare(self, [MODEL_PARAM])["model"])
        values = declare(self, params(self.base_model.gravity))
        self._values = dict(values)
        self.add_on_set_parameters_callback(self._check_params)

        # Loads and payload from the parameters; an invalid override stops the node here (runner.run: exit 2).
        self._param_tf, self._param_tm = self._tip_params(values)
        self._gravity = _vec(values["gravity"], 3, "gravity")
        self._wrench_f = np.zeros((N_FINGERS, 3))
        self._wrench_m = np.zeros((N_FINGERS, 3))
        self._wrench_active = np.zeros(N_FINGERS, dtype=bool)
        self._wrench_at_ns = np.zeros(N_FINGERS, dtype=np.int64)
        self._wrench_expiry_ns: int | None = None
        # a zero stamp means "now", as for hardware_sim's commands: no order to keep
        self._wrench_gates = [StampGate("wrench", values["max_lead"], zero_is_now=True) for _ in FINGERS]
        self._timeout_ns = int(values["tip_wrench_timeout"] * 1e9)
        self.model = self._payload_model(values)
        self.dynamics = SampleDynamics(self.model, self._total_loads())
        self.load = ActuatorLoad(self.base_model)
        # The first call of the compiled kernel loads (or compiles) it: pay that now, not on the first sample.
        mid = np.mean(self.model.admissible_ranges, axis=1)
        self.dynamics(mid, np.zeros(N_CONTROL), np.zeros(N_CONTROL))

        self.wrenches = 0  # accepted tip wrenches since start
        self._publish_reactions = bool(values["publish_reactions"])
        self._frame_id: str = values["frame_id"]
        self._reported_mask = 0  # exceedances as Diagnostics.changed last looked at them (ActuatorLoad.exceeds_mask)
        self._markers_ready = False

        # Messages built once (serialized); per sample only the stamp and the arrays change.
        self._efforts_out = messages.JointStateOut(CONTROL_NAMES)
        self._cloud_out = messages.CloudOut(self._frame_id, messages.cloud_fields(messages.REACTION_FIELDS),
                                            len(self.dynamics.cloud))
        self.joint_names = list(self.model.joint_names)

        self.efforts_pub = self.create_publisher(JointState, ACTUATOR_EFFORTS, STREAM)
        self.reactions_pub = self.create_publisher(PointCloud2, JOINT_REACTIONS, STREAM)
        self.names_pub = self.create_publisher(String, JOINT_REACTIONS + "/names", LATCHED)
        self.markers_pub = self.create_publisher(MarkerArray, WRENCH_MARKERS, STREAM)
        self.names_pub.publish(messages.names_msg(self.joint_names))

        self._wrench_subs = [
            self.create_subscription(WrenchStamped, TIP_WRENCH.format(d),
                                     functools.partial(self._on_wrench, d), STREAM)
            for d in FINGERS]
        self._marker_timer: Timer | None = None
        self._set_markers(values["wrench_markers"], values["wrench_marker_rate"])
        # Subscribed last: the first sample finds everything in place.
        self.input = inputs.MotionInput(self, values["source"], values["accel_cutoff_hz"], self._compute,
                                        on_restart=self._on_restart)
        self.refusals = self.input.refusals
        self.add_post_set_parameters_callback(self._apply_params)
        self.diagnostics = Diagnostics(self, self._collect)

    # ------------------------------------------------------------------ loads and payload

    @staticmethod
    def _tip_params(values: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        tf = np.array([_vec(values[f"tip_force.finger_{d}"], 3, f"tip_force.finger_{d}") for d in FINGERS])
        tm = np.array([_vec(values[f"tip_moment.finger_{d}"], 3, f"tip_moment.finger_{d}") for d in FINGERS])
        return tf, tm

    def _payload_model(self, values: dict[str, Any]) -> Model:
        """The base model, or with_payload's (which refuses a bad payload with its reason)."""
        mass = float(values["payload.mass"])
        com = _vec(values["payload.com"], 3, "payload.com")
        inertia = _vec(values["payload.inertia"], 9, "payload.inertia").reshape(3, 3)
        if mass == 0.0:
            with_payload(self.base_model, 1.0, com, inertia)  # still refuse a bad com or inertia
            return self.base_model
        try:
            return with_payload(self.base_model, mass, com, inertia)
        except ValueError as exc:
            raise ValueError(f"{exc} (0 = no payload)" if mass < 0 or mass != mass else str(exc)) from None

    def _total_loads(self, gravity: np.ndarray | None = None, tf: np.ndarray | None = None,
                     tm: np.ndarray | None = None) -> Loads:
        """Gravity and, at each fingertip, the parameter constant plus the topic's wrench while it holds."""
        active = self._wrench_active[:, None]
        return Loads(gravity=self._gravity if gravity is None else gravity,
                     tip_force=(self._param_tf if tf is None else tf) + np.where(active, self._wrench_f, 0.0),
                     tip_moment=(self._param_tm if tm is None else tm) + np.where(active, self._wrench_m, 0.0))

    def _next_expiry(self) -> None:
        if self._timeout_ns > 0 and self._wrench_active.any():
            self._wrench_expiry_ns = int(self._wrench_at_ns[self._wrench_active].min()) + self._timeout_ns
        else:
            self._wrench_expiry_ns = None

    def _expire(self, now_ns: int) -> None:
        old = self._wrench_active & (now_ns - self._wrench_at_ns >= self._timeout_ns)
        if old.any():
            self._wrench_active &= ~old
            self.dynamics.set_loads(self._total_loads())
        self._next_expiry()

    def _on_wrench(self, finger: int, msg: WrenchStamped) -> None:
        try:
            f, t = messages.read_wrench(msg, GLOBAL_FRAMES)
        except messages.BadMessage as exc:
            return self.input.refuse(f"tip_wrench finger_{finger}", str(exc))
        i = finger - 1
        ns = messages.stamp_to_ns(msg.header.stamp)
        gate = self._wrench_gates[i]
        gate.max_lead = float(self._values["max_lead"])
        why = (gate.check(ns, self.get_clock().now().nanoseconds)
               or wrench_too_large(f, t, self._values["max_tip_force"], self._values["max_tip_moment"]))
        if why:
            return self.input.refuse(f"tip_wrench finger_{finger}", why)
        saved = (self._wrench_f[i].copy(), self._wrench_m[i].copy(), bool(self._wrench_active[i]))
        self._wrench_f[i], self._wrench_m[i], self._wrench_active[i] = f, t, True
        try:
            self.dynamics.set_loads(self._total_loads())
        except ValueError as exc:  # finite but its sum with the parameter is not
            self._wrench_f[i], self._wrench_m[i], self._wrench_active[i] = saved
            return self.input.refuse(f"tip_wrench finger_{finger}", str(exc))
        if gate.accept(ns):
            self.get_logger().warning(f"finger_{finger}: {gate.last_reanchor}")
        self._wrench_at_ns[i] = self.get_clock().now().nanoseconds
        self.wrenches += 1
        self._next_expiry()

    # ------------------------------------------------------------------ input

    def _on_restart(self) -> None:
        """A new input time line (a change of source, the ROS clock jumped back): the tip wrenches'
        timeouts count from now."""
        self._wrench_at_ns[self._wrench_active] = self.get_clock().now().nanoseconds
        for gate in self._wrench_gates:
            gate.reset()
        self._next_expiry()

    @property
    def samples(self) -> int:
        return self.input.samples

    def destroy_node(self) -> None:
        self.input.destroy()
        super().destroy_node()

    # ------------------------------------------------------------------ compute and publish

    def _compute(self, stamp: messages.StampLike, q: npt.NDArray[np.float64], qd: npt.NDArray[np.float64],
                 qdd: npt.NDArray[np.float64]) -> str | None:
        if self._wrench_expiry_ns is not None:
            now_ns = self.get_clock().now().nanoseconds
            if now_ns >= self._wrench_expiry_ns:
                self._expire(now_ns)
        dyn = self.dynamics
        try:
            eff = dyn.of_arrays(q, qd, qdd)
        except (HandarmError, ValueError) as exc:  # AssemblyError: a loop cannot close; results too large
            return self._blame_wrenches(q, qd, qdd, exc)
        first = self.input.samples == 0

        self.efforts_pub.publish(self._efforts_out.fill(stamp, q, qd, eff))
        if self._publish_reactions:
            self.reactions_pub.publish(self._cloud_out.fill(stamp, dyn.cloud, self._frame_id))

        exceeds = self.load.of_arrays(eff, qd)
        self._markers_ready = True
        if first or exceeds != self._reported_mask:  # (a period's slices do not count: they send a few)
            self._reported_mask = exceeds
            self.diagnostics.changed()
        return None

    def _blame_wrenches(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, exc: Exception) -> str:
        """The reason a sample failed: if it computes without the topics' tip wrenches, those are the
        cause, named and dropped (the next sample is computed without them)."""
        if not self._wrench_active.any():
            return str(exc)
        held = self._wrench_active.copy()
        self._wrench_active[:] = False
        self.dynamics.set_loads(self._total_loads())
        try:
            self.dynamics(q, qd, qdd)
        except (HandarmError, ValueError):
            self._wrench_active[:] = held
            self.dynamics.set_loads(self._total_loads())
            return str(exc)
        fingers = ", ".join(f"finger_{d + 1}" for d in np.flatnonzero(held))
        self._next_expiry()
        self.input.refuse("tip_wrench", f"the tip wrench of {fingers} makes the dynamics fail ({exc}): dropped")
        return f"{exc}: caused by the tip wrench of {fingers}, dropped; the next sample is computed without it"

    # ------------------------------------------------------------------ markers

    def _set_markers(self, on: bool, rate: float) -> None:
        if self._marker_timer is not None:
            self.destroy_timer(self._marker_timer)
            self._marker_timer = None
            self.markers_pub.publish(MarkerArray(markers=[Marker(action=Marker.DELETEALL)]))
        if on:
            self._marker_timer = self.create_timer(1.0 / rate, self._publish_markers)

    def _publish_markers(self) -> None:
        """Only when a sample came since the last ones: a held stream costs nothing."""
        if not self._markers_ready:
            return
        self._markers_ready = False
        self.markers_pub.publish(self.markers())

    def markers(self) -> MarkerArray:
        """Arrows of the last accepted sample: tip forces (red) and moments (orange) at each E, and the
        largest joint forces (blue) at their joints; length wrench_marker_scale per N (N m)."""
        header = Header(stamp=self.input.stamp, frame_id=self._frame_id)
        scale = float(self._values["wrench_marker_scale"])
        dyn = self.dynamics
        out = [Marker(header=header, action=Marker.DELETEALL)]

        def arrow(ns: str, i: int, start: np.ndarray, vec: np.ndarray, rgb: tuple[float, float, float]) -> None:
            m = Marker(header=header, ns=ns, id=int(i), type=Marker.ARROW, action=Marker.ADD,
                       points=[Point(x=float(start[0]), y=float(start[1]), z=float(start[2])),
                               Point(x=float(start[0] + scale * vec[0]), y=float(start[1] + scale * vec[1]),
                                     z=float(start[2] + scale * vec[2]))],
                       color=ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=1.0))
            m.pose.orientation.w = 1.0
            m.scale.x, m.scale.y = 0.003, 0.006  # shaft and head diameters, m
            out.append(m)

        for d in range(N_FINGERS):
            if np.any(dyn.tip_force[d]):
                arrow("tip_force", d + 1, dyn.tips[d], dyn.tip_force[d], (0.9, 0.1, 0.1))
            if np.any(dyn.tip_moment[d]):
                arrow("tip_moment", d + 1, dyn.tips[d], dyn.tip_moment[d], (1.0, 0.6, 0.0))
        k = int(self._values["wrench_marker_reactions"])
        if k:
            f = dyn.cloud[:, 3:6]
            for rank, j in enumerate(np.argsort(-np.einsum("ji,ji->j", f, f), kind="stable")[:k]):
                arrow("reaction_force", rank, dyn.cloud[j, 0:3], f[j], (0.1, 0.3, 0.9))
        return MarkerArray(markers=out)

    # ------------------------------------------------------------------ parameters

    def _check_params(self, changes: list[Parameter]) -> SetParametersResult:
        """Refuse, with the core's reason, a run-time value the core refuses."""
        new = dict(self._values)
        new.update({c.name: c.value for c in changes})
        names = {c.name for c in changes}
        try:
            if names & set(LOAD_PARAMS):
                tf, tm = self._tip_params(new)
                check_loads(self.base_model.gravity, self._total_loads(_vec(new["gravity"], 3, "gravity"), tf, tm), 1)
            if names & set(PAYLOAD_PARAMS):
                self._payload_model(new)
            if "frame_id" in names and not (isinstance(new["frame_id"], str) and new["frame_id"].strip()):
                raise ValueError("frame_id must be a frame name, got ''")
        except ValueError as exc:
            changed = ", ".join(sorted(names & set(LOAD_PARAMS + PAYLOAD_PARAMS + ("frame_id",))))
            return SetParametersResult(successful=False, reason=f"{changed}: {exc}")
        return SetParametersResult(successful=True)

    def _apply_params(self, changes: list[Parameter]) -> None:
        for c in changes:
            self._values[c.name] = c.value
        names = {c.name for c in changes}
        v = self._values
        if names & set(PAYLOAD_PARAMS):
            self.model = self._payload_model(v)
            self.dynamics = SampleDynamics(self.model, self.dynamics.loads)
            self._markers_ready = False
        if names & set(LOAD_PARAMS):
            self._gravity = _vec(v["gravity"], 3, "gravity")
            self._param_tf, self._param_tm = self._tip_params(v)
            self.dynamics.set_loads(self._total_loads())
        if "tip_wrench_timeout" in names:
            self._timeout_ns = int(v["tip_wrench_timeout"] * 1e9)
            self._next_expiry()
        if "source" in names and v["source"] != self.input.source:
            self.input.subscribe(v["source"])
        if "accel_cutoff_hz" in names:
            self.input.set_cutoff(v["accel_cutoff_hz"])
        if "publish_reactions" in names:
            self._publish_reactions = bool(v["publish_reactions"])
        if "frame_id" in names:
            self._frame_id = v["frame_id"]
        if names & {"wrench_markers", "wrench_marker_rate"}:
            self._set_markers(v["wrench_markers"], v["wrench_marker_rate"])
        self.diagnostics.changed()

    # ------------------------------------------------------------------ diagnostics

    def _collect(self) -> list[Status]:
        mass = float(self._values["payload.mass"])
        active = self._wrench_active.copy()
        out = [self.input.status("input", lambda: {
            "payload (kg)": mass, "tip wrenches from topics": ", ".join(
                f"finger_{d + 1}" for d in np.flatnonzero(active)) or "none"})]
        out += [self._actuator_status(i) for i in range(N_CONTROL)]
        return out

    def _actuator_status(self, i: int) -> Status:
        ld = self.load
        name = ld.names[i]
        unit, speed_unit = ld.units[i]
        if self.samples == 0:
            return status(self, name, STALE, "no input yet")
        values = functools.partial(self._actuator_values, i)
        if not ld.exceeds[i]:  # the figure in the message is no change: the array each period brings it
            return status(self, name, OK, f"load {100.0 * ld.load[i]:.1f} %", values, key="ok")
        rating = "stall torque" if ld.servo[i] else "nominal force"
        over = 1.0 + RATIO_TOL
        parts = []  # every check exceeded, the worst (sizing's limited_by) first
        if ld.load[i] > over:
            parts.append(("effort", f"effort {abs(ld.effort[i]):.3g} {unit} exceeds its {rating} "
                                    f"{ld.rating[i]:.3g} {unit} ({100.0 * ld.load[i]:.0f} %)"))
        if ld.servo[i] and ld.envelope[i] > over and ld.envelope[i] > ld.load[i]:  # (at rest they are equal)
            parts.append(("torque-speed", f"beyond the torque-speed line at {abs(ld.rate[i]):.3g} rad/s "
                                          f"({100.0 * ld.envelope[i]:.0f} %)"))
        if ld.speed[i] > over:
            parts.append(("speed", f"speed {abs(ld.rate[i]):.3g} {speed_unit} exceeds its rated "
                                   f"{ld.speed_rating[i]:.3g} {speed_unit} ({100.0 * ld.speed[i]:.0f} %)"))
        worst = ld.limited_by(i)
        parts.sort(key=lambda p: p[0] != worst)
        message = "; ".join(text for _, text in parts)
        return status(self, name, WARN, message, values, key=tuple(kind for kind, _ in parts))

    def _actuator_values(self, i: int) -> dict[str, Any]:
        ld = self.load
        unit, speed_unit = ld.units[i]
        values = {f"effort ({unit})": float(ld.effort[i]),
                  f"rating ({unit})": float(ld.rating[i]),
                  "load (%)": 100.0 * float(ld.load[i])}
        if ld.servo[i]:
            values["envelope (%)"] = 100.0 * float(ld.envelope[i])
        values.update({f"speed ({speed_unit})": float(ld.rate[i]),
                       f"rated speed ({speed_unit})": float(ld.speed_rating[i]),
                       "speed (%)": 100.0 * float(ld.speed[i])})
        return values


def main(args: list[str] | None = None) -> int:
    return run(InverseDynamicsNode, args, compiles=True)


if __name__ == "__main__":
    sys.exit(main())
