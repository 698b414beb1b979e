"""hardware_sim node: the 8 LFD-06 servos and 5 linear actuators of the model, simulated.

A managed (lifecycle) node, as ros2_control hardware components are:

* configure: loads the model (``model``) and builds the plant
  (:class:`handarm_ros.core.plant.Plant`, ``dynamics`` coupled or kinematic) at ``initial_positions``,
  at rest, unpowered; from then on the plant runs in real time (x ``rate_factor``) and its
  measurement is published, as ros2_control reads an inactive component's states;
* activate: powers the actuators, which hold where they are; commands are accepted;
* deactivate: cuts the power (servos back-drive under the shorted-motor braking, rods hold);
  commands are refused;
* cleanup / shutdown: the plant, its publishers, subscriptions and timer are destroyed.

``autostart`` (default true) configures and activates at start, so ``ros2 run handarm_ros
hardware_sim`` alone works (a configuration that fails is then one line on stderr, exit 2).

Inputs (both any time while active; each command is applied to the actuators it names, at the first
integration step at or after its header stamp, at once if the stamp is zero or already past, so the
command stamped latest wins and, for equal stamps, the later arrival):

* ``handarm/setpoint`` (trajectory_msgs/JointTrajectory, one point, the 13 names): the positions are
  the position commands (the velocities are ignored, as a servo takes position pulses; the
  accelerations are the kinematic mode's load feed-forward);
* ``robot_joint_command`` (sensor_msgs/JointState, any subset of the 13 names; exactly one of
  position, velocity, effort filled, one value per name): position, velocity or (coupled only) effort
  commands, ros2_control's topic_based hardware interface convention.

Position commands beyond an actuator's admissible range (servo range, finger usable stroke) are
clamped to it and reported (log, /diagnostics); anything else wrong (non-finite values, wrong lengths,
unknown, missing or duplicated names, a stamp refused by :class:`handarm_ros.core.admission.StampGate`
against the simulated time: more than ``max_lead`` seconds ahead, or earlier than the same source's
previous one until 3 in order re-anchor it) is refused and the last good command kept. A change_state
request not valid now is answered success: false; after shutdown (finalized) main() returns 0.

Outputs, ``rate`` a second of the steady (wall) clock, paced by :class:`handarm_ros.core.pacing.Pacer`:

* ``handarm/actuator_states`` (sensor_msgs/JointState, the 13 names, position, velocity, effort:
  rad, rad/s, N m; m, m/s, N) and the same message on ``robot_joint_states``: the state after every
  ``rate_factor / rate`` simulated seconds (at 1 kHz, every step), so that a timer tick that comes late
  publishes each state its steps passed, each at its own stamp. Header stamp: the
  simulated time at which the measurement was taken: the node clock's time at configure, plus the
  plant's time (0 at configure, advancing rate_factor x the wall time from the first tick), plus
  the time that passed unsimulated (configure to the first tick, and any slip: a machine too slow for
  the rate loses that time, the state is frozen over it), so that with ``rate_factor`` 1 it follows
  the ROS clock; with ``latency`` the message leaves that long after its stamp. Each measurement is
  published once, stamps strictly increasing. The state stamped T results from the commands stamped
  up to T - dt (dt = 1 ms, the plant's step), each held from its step on; the diagnostics give the
  stamp of the last command applied.
* ``/clock`` (rosgraph_msgs/Clock) with ``publish_clock``: the simulated time, at each tick that advanced it
  and at each published state's stamp.
* ``/diagnostics``: one status per actuator ('<node>: <actuator>', message = its status word: ok,
  speed-limited, torque-limited, at stroke end, stalled, faulted [: why]) and one for the plant (lifecycle
  state, real-time margin of a step, slip, refusals), ~1 Hz and on change.

Faults by parameters at run time: ``fault.stall`` (names: jammed), ``fault.freeze`` (names: sensor
held), ``fault.power_cut``, and the bus voltages ``servo_voltage``, ``linear_voltage``.
"""
from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor
from rclpy.parameter import Parameter
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from lifecycle_msgs.srv import ChangeState
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..core.command_queue import CommandQueue
from ..core.errors import HandarmError
from ..core.model import CONTROL_NAMES, N_CONTROL
from ..core.pacing import Pacer
from ..core.errors import PlantError
from ..core.plant import DT, DYNAMICS, EFFORT, POSITION, VELOCITY, Plant, Sensors
from ..core.plant_params import initial_positions_error, names_mask, names_of
from ..core.plant_report import actuator_reports, plant_summary, real_time_margin
from . import messages
from .diagnostics import ERROR, WARN, Diagnostics, Refusals, Status, status
from .params import Param, declare, load_model_param, load_motion_param
from .qos import ACTUATOR_STATES, ROBOT_JOINT_COMMAND, ROBOT_JOINT_STATES, SETPOINT, STREAM
from .runner import StopSignal, run
from .cost import CallbackCost

CLOCK_TOPIC = "/clock"  # absolute, as rclpy's TimeSource subscribes to it
FIELD_MODES = {"position": POSITION, "velocity": VELOCITY, "effort": EFFORT}
DIAG_EVERY_NS = 50_000_000  # statuses are costly next to a step: looked at for a change at most 20 times a second
SOURCES = {"setpoint": "set-point", "command": "command"}  # the command streams, as refusals name them
# The steady clock as an int (ns): rcl's steady time is clock_gettime(CLOCK_MONOTONIC), which
# time.monotonic_ns reads without the Time object rclpy's Clock.now() builds (the timer keeps its steady Clock).
_steady_ns = time.monotonic_ns

def _scenario_start() -> list[float]:
    motion = load_motion_param("")
    return [float(x) for x in motion.evaluate(np.array([motion.t_start]))[0][0]]


def _params() -> tuple[Param, ...]:
    return (
        Param("model", "", "model file ('' = the default config/handarm.yaml); read at configure"),
        Param("dynamics", "coupled", "coupled: the actuator models drive the direct dynamics of the whole robot; "
              "kinematic: each actuator model steps under the inverse-dynamics load; read at configure",
              choices=DYNAMICS),
        Param("initial_positions", _scenario_start(), "the 13 positions at configure, at rest (rad, m; "
              "default the thesis scenario's start)"),
        Param("autostart", True, "configure and activate at start", read_only=True),
        Param("rate", 100.0, "measurements published per second (Hz, steady clock)", range=(1.0, 1000.0)),
        Param("rate_factor", 1.0, "simulated seconds per wall second", range=(0.1, 10.0)),
        Param("publish_clock", False, "publish the simulated time on /clock (for use_sim_time users)"),
        Param("max_lead", 1.0, "a command stamped further ahead of the simulated time is refused (s)",
              range=(0.0, 3600.0)),
        Param("servo_voltage", 6.0, "supply of the servo bus (V; the model's voltage_range, 4.8 ... 7.4 V for "
              "the LFD-06)", range=(0.0, 100.0)),
        Param("linear_voltage", 12.0, "supply of the linear actuators' bus (V; the model's voltage_range, "
              "6 ... 12 V)", range=(0.0, 100.0)),
        Param("noise.position_std", 0.0, "sensor noise on the positions, standard deviation (rad or m)",
              range=(0.0, 1.0)),
        Param("noise.velocity_std", 0.0, "sensor noise on the velocities, standard deviation (rad/s or m/s)",
              range=(0.0, 10.0)),
        Param("noise.seed", 0, "seed of the sensor noise", range=(0, 2**31 - 1)),
        Param("latency", 0.0, "measurement delay: a state is published this long after its stamp (s)",
              range=(0.0, 1.0)),
        Param("fault.power_cut", False, "cut the power of every actuator"),
    )


# string arrays whose default is empty: dynamically typed (an empty list has no type in rclpy)
NAME_LISTS = {
    "fault.stall": "actuators jammed: they stop and hold (string array of names; [] = none)",
    "fault.freeze": "actuators whose sensor freezes: its measurement is held (string array of names; [] = none)",
}
AT_CONFIGURE = ("model", "dynamics", "initial_positions")


class HardwareSimNode(LifecycleNode):
    """Set-points or ros2_control commands in; what the hardware would measure out."""

    def __init__(self, node_name: str = "hardware_sim", **kwargs: Any):
        super().__init__(node_name, **kwargs)
        self._params = _params()
        try:
            self.values = declare(self, self._params)
            for name, text in NAME_LISTS.items():
                self.values[name] = self.declare_parameter(
                    name, [], ParameterDescriptor(name=name, description=text, dynamic_typing=True)).value
        except ParameterException as exc:  # an override of the wrong type or out of range: one line
            raise ValueError(str(exc)) from None
        for name in NAME_LISTS:
            try:
                names_of(self.values[name])
            except ValueError as exc:
                raise ValueError(f"parameter {name}: {exc}") from None
        self.add_on_set_parameters_callback(self._check_params)
        self.add_post_set_parameters_callback(self._apply_params)
        self.refusals = Refusals(self)
        self.plant: Plant | None = None
        self.sensors: Sensors | None = None
        self.active = False
        self._state = "unconfigured"  # the lifecycle state, followed through the transition callbacks
        self.error = ""  # why the last configure failed
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pubs: list[Any] = []
        self._subs: list[Any] = []
        self._timer: Any = None
        self._clock_pub: Any = None
        self._clock_sent_ns = -1
        clock_msg = ClockMsg()
        self._clock_out = messages.Serialized(clock_msg, clock_msg.clock, ())  # /clock's bytes, stamp refilled
        self.pacer: Pacer | None = None
        self._reset_counters()
        self.diagnostics = Diagnostics(self, self._collect)
        self._guard_change_state()
        if self.values["autostart"]:
            if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
                raise ValueError(f"configure failed: {self.error}")
            self.trigger_activate()

    def _reset_counters(self) -> None:
        # applied more than a step and a half after its stamp: applied late
        self.commands = CommandQueue(SOURCES, self.values["max_lead"], late_ns=round(1.5 * DT * 1e9))
        self.clamped = 0  # position commands clamped to a range
        self.refused_steps = 0
        self.last_step_error = ""
        self.published = 0
        self._last_published_t = -1.0
        self._cost_ns = 0  # wall time of the steps in the current diagnostics window
        self._cost_steps = 0
        self._cost_max_ns = 0
        self._step_cost = CallbackCost()  # per step, median and worst over the last second
        self._margin = float("nan")
        self._worst_step_us = float("nan")
        self._per_step_us = float("nan")  # mean wall time of a step in the last window
        self._looked: tuple[object, ...] = ()  # _headlines() at the last look
        self._diag_ns = 0

    # ------------------------------------------------------------------ lifecycle

    def _guard_change_state(self) -> None:
        """A change_state request that is not valid now (an unknown id or label, a transition not
        allowed from the current state) is answered success: false with a log line; rclpy's own
        callback raises there, and the exception would end the executor, hence the process."""
        for srv in self.services:
            if srv.srv_type is ChangeState:
                served = srv.callback

                def guarded(request: Any, response: Any, served: Callable[[Any, Any], Any] = served) -> Any:
                    before = self.lifecycle_state
                    try:
                        return served(request, response)
                    except Exception as exc:  # noqa: BLE001 - rclpy's RCLError; the state is unchanged
                        t = request.transition
                        what = f"label {t.label!r}" if t.label else f"id {t.id}"
                        self.get_logger().warning(f"change_state refused: transition {what} is not "
                                                  f"available from {before} ({exc})")
                        response.success = False
                        return response

                srv.callback = guarded

    @property
    def lifecycle_state(self) -> str:
        """The current primary state's label."""
        return self._state

    @property
    def applied(self) -> int:
        return self.commands.applied

    @property
    def applied_late(self) -> int:
        return self.commands.applied_late

    @property
    def slip(self) -> float:
        return self.pacer.slip if self.pacer is not None else 0.0

    def _ended(self, ok: TransitionCallbackReturn, success: str, failure: str) -> TransitionCallbackReturn:
        """The state a transition callback returning ``ok`` leads to, noted; ``ok`` returned."""
        self._state = success if ok == TransitionCallbackReturn.SUCCESS else failure
        return ok

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._state = "configuring"
        return self._ended(self._configure(), "inactive", "unconfigured")

    def _configure(self) -> TransitionCallbackReturn:
        v = self.values
        try:
            model = load_model_param(v["model"])
            q0 = np.asarray(v["initial_positions"], dtype=float)
            if q0.shape != (N_CONTROL,):
                raise ValueError(f"parameter initial_positions must be 13 numbers ({', '.join(CONTROL_NAMES)}), "
                                 f"got {q0.size}")
            plant = Plant(model, dynamics=v["dynamics"], q0=q0, servo_voltage=v["servo_voltage"],
                          linear_voltage=v["linear_voltage"], powered=False)
            plant.set_stalled(names_mask(v["fault.stall"]))
            plant.set_frozen(names_mask(v["fault.freeze"]))
        except (HandarmError, ValueError, OSError) as exc:
            self.error = str(exc)
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.error = ""
        self.plant = plant
        self.sensors = Sensors(v["noise.position_std"], v["noise.velocity_std"], v["latency"], v["noise.seed"])
        self._reset_counters()
        # the plant starts at the first tick (no burst of steps at start): until then it rests
        self.pacer = Pacer(plant.dt, self.get_clock().now().nanoseconds, _steady_ns(),
                           v["rate"], v["rate_factor"])
        self._measured = False
        self.states_pub = self.create_publisher(JointState, ACTUATOR_STATES, STREAM)
        self.mirror_pub = self.create_publisher(JointState, ROBOT_JOINT_STATES, STREAM)
        self._states_out = messages.JointStateOut(CONTROL_NAMES)  # names set once, refilled per state
        self._pubs = [self.states_pub, self.mirror_pub]
        # the set-points as their CDR bytes, read from them when of SetpointOut's layout (_on_setpoint_raw)
        self._sp_reader, self._sp_order = messages.setpoint_reader(CONTROL_NAMES), np.arange(N_CONTROL)
        self._subs = [self.create_subscription(JointTrajectory, SETPOINT, self._on_setpoint_raw, STREAM, raw=True),
                      self.create_subscription(JointState, ROBOT_JOINT_COMMAND, self._on_command,
                                               STREAM)]
        self._set_clock(v["publish_clock"])
        self._start_timer()
        self.get_logger().info(f"configured: {v['dynamics']} dynamics of {model.source}, {plant.method} at "
                               f"{plant.dt * 1e3:g} ms ({plant.substeps} substep(s)), publishing at {v['rate']:g} Hz")
        self.diagnostics.changed()
        return TransitionCallbackReturn.SUCCESS

    def _configured(self) -> Plant:
        """The plant, in a state where there is one (inactive, active and their transitions)."""
        if self.plant is None:
            raise RuntimeError(f"no plant in lifecycle state {self._state}")
        return self.plant

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._state = "activating"
        plant = self._configured()
        self.commands.clear()
        self.active = True
        plant.set_power(not self.values["fault.power_cut"])
        plant.hold()
        self.get_logger().info("activated: actuators powered" if plant.powered
                               else "activated, but fault.power_cut holds the power off")
        self._state = "active"
        self._diag_now()
        return self._ended(super().on_activate(state), "active", "inactive")

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._state = "deactivating"
        self.active = False
        self.commands.clear()
        self._configured().set_power(False)
        self.get_logger().info("deactivated: power cut")
        self._state = "inactive"
        self._diag_now()
        return self._ended(super().on_deactivate(state), "inactive", "active")

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._state = "cleaningup"
        self._teardown()
        return self._ended(super().on_cleanup(state), "unconfigured", "inactive")

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._state = "shuttingdown"
        self._teardown()
        return self._ended(super().on_shutdown(state), "finalized", state.label)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._state = "errorprocessing"
        self._teardown()
        return self._ended(TransitionCallbackReturn.SUCCESS, "unconfigured", "finalized")

    def _teardown(self) -> None:
        self.active = False
        if self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = None
        self._set_clock(False)
        for pub in self._pubs:
            self.destroy_publisher(pub)
        for sub in self._subs:
            self.destroy_subscription(sub)
        self._pubs, self._subs = [], []
        self.plant = None
        self.sensors = None
        self.pacer = None
        self.commands.clear()
        self._diag_now()

    def _start_timer(self) -> None:
        if self._timer is not None:
            self.destroy_timer(self._timer)
        # the steady clock: independent of use_sim_time, even of the /clock this node publishes itself
        self._timer = self.create_timer(1.0 / self.values["rate"], self._tick, clock=self._steady)

    def _set_clock(self, on: bool) -> None:
        if on and self._clock_pub is None:
            self._clock_pub = self.create_publisher(ClockMsg, CLOCK_TOPIC, STREAM)
        elif not on and self._clock_pub is not None:
            self.destroy_publisher(self._clock_pub)
            self._clock_pub = None

    # ------------------------------------------------------------------ commands in

    def _refuse(self, kind: str, reason: str) -> None:
        self.refusals(kind, reason)
        self._diag_soon()

    def _admit(self, source: str, ns: int) -> str | None:
        """Why a command stamped ns cannot be queued (None if it can)."""
        if not self.active:
            return f"the node is {self.lifecycle_state}: commands are accepted when active"
        return self.commands.admit(source, ns, self._sim_ns())

    def _clamp_report(self, q: npt.NDArray[np.float64], mask: npt.NDArray[np.bool_]) -> None:
        plant = self._configured()
        n, k = plant.out_of_range(q, mask)  # the clamp command_position will apply, told now
        if n:
            self.clamped += 1
            r = plant.range
            self.get_logger().warning(
                f"clamped position command of {CONTROL_NAMES[k]} ({q[k]:.6g}) to its range "
                f"[{r[k, 0]:.6g}, {r[k, 1]:.6g}]" + (f" and {n - 1} more" if n > 1 else ""),
                throttle_duration_sec=1.0)
            self._diag_soon()

    def _queue_command(self, source: str, ns: int, mode: int, values: npt.NDArray[np.float64],
                       mask: npt.NDArray[np.bool_], qdd: npt.NDArray[np.float64] | None = None) -> None:
        note = self.commands.push(source, ns, mode, values, mask, qdd)
        if note:
            self.get_logger().warning(note)

    def _on_setpoint_raw(self, blob: bytes) -> None:
        # The usual set-point (SetpointOut's layout, the names of the last one taken), all its values
        # finite, read from its bytes: what read_setpoint returns of it (q and qdd in CONTROL_NAMES order,
        # copies); anything else deserialized and taken as a message, which gives the reasons.
        reader = self._sp_reader
        rows = reader.rows  # (SetpointOut's three arrays are evenly spaced: never None)
        if rows is not None and reader.take(blob) and np.isfinite(rows).all():
            order = self._sp_order
            stamp = reader.stamp(blob)
            return self._setpoint(stamp.sec * 1_000_000_000 + stamp.nanosec, rows[0][order], rows[2][order])
        msg, why = messages.deserialize(blob, JointTrajectory)
        if msg is None:
            return self._refuse("setpoint", why)
        self._on_setpoint(msg)

    def _on_setpoint(self, msg: JointTrajectory) -> None:
        try:
            ns, q, _, qdd = messages.read_setpoint(msg)
        except messages.BadMessage as exc:
            return self._refuse("setpoint", str(exc))
        names = list(msg.joint_names)
        if tuple(names) != self._sp_reader.key:  # a new names list, valid (read_setpoint took it): its layout
            self._sp_reader = messages.setpoint_reader(names)
            self._sp_order = messages.name_order(names)
        self._setpoint(ns, q, qdd)

    def _setpoint(self, ns: int, q: npt.NDArray[np.float64], qdd: npt.NDArray[np.float64]) -> None:
        why = self._admit("setpoint", ns)
        if why:
            return self._refuse("setpoint", why)
        mask = np.ones(N_CONTROL, bool)
        self._clamp_report(q, mask)
        self._queue_command("setpoint", ns, POSITION, q, mask, qdd)

    def _on_command(self, msg: JointState) -> None:
        filled = [f for f in FIELD_MODES if len(getattr(msg, f))]
        if len(filled) != 1:
            return self._refuse("command", "a command fills exactly one of position, velocity, effort (one "
                                f"value per name), got {', '.join(filled) if filled else 'none'}")
        field = filled[0]
        try:
            ns, order, values = messages.read_joint_state(msg, CONTROL_NAMES, (field,), complete=False)
        except messages.BadMessage as exc:
            return self._refuse("command", str(exc))
        mask = order >= 0
        if not mask.any():
            return self._refuse("command", "the command names no actuator")
        mode = FIELD_MODES[field]
        if mode == EFFORT and self.plant is not None and self.plant.dynamics != "coupled":
            return self._refuse("command", "effort commands need dynamics: coupled (the kinematic mode has no "
                                "dynamics to turn an effort into motion)")
        why = self._admit("command", ns)
        if why:
            return self._refuse("command", why)
        vals = values[field]
        if mode == POSITION:
            self._clamp_report(vals, mask)
        self._queue_command("command", ns, mode, vals, mask)

    # ------------------------------------------------------------------ stepping and measuring

    def stamp_ns(self, t: float) -> int:
        """The stamp (ns) of the plant's time t (s) (see :class:`handarm_ros.core.pacing.Pacer`)."""
        assert self.pacer is not None
        return self.pacer.stamp_ns(t)

    def _sim_ns(self) -> int:
        return self.pacer.stamp_ns(self.plant.t) if self.plant is not None and self.pacer is not None else 0

    def _tick(self) -> None:
        plant, pacer, sensors = self.plant, self.pacer, self.sensors
        if plant is None or pacer is None or sensors is None:
            return
        wall = _steady_ns()
        n = pacer.steps(wall, plant.t)
        cost = 0  # of the steps with their commands, not of the publications between them
        stepped = 0
        commands, perf_ns = self.commands, time.perf_counter_ns
        for i in range(n):
            t0 = perf_ns()
            if commands:
                commands.apply_due(plant, pacer.stamp_ns(plant.t))
            try:
                plant.step()
            except PlantError as exc:
                self.refused_steps += 1
                self.last_step_error = str(exc)
                self.get_logger().error(f"step refused, state kept: {exc}", throttle_duration_sec=1.0)
                # the state stays where it is and the time goes on; the next tick tries again
                pacer.skip(n - i)
                self._diag_soon()
                break
            cost += perf_ns() - t0
            stepped += 1
            # every state due for publication is published, stamped at its own time: a late tick
            # catches up by steps
            if pacer.publish_due(plant.t):
                self._publish_clock()  # a state's stamp is a time /clock went through
                self._measure(plant, pacer, sensors)
                self._publish(plant, pacer, sensors)
        if stepped:
            self._step_cost.add(cost // stepped)
            self._cost_ns += cost
            self._cost_steps += stepped
            self._cost_max_ns = max(self._cost_max_ns, cost // stepped)
        elif not self._measured and pacer.publish_due(plant.t):
            self._measure(plant, pacer, sensors)
            self._publish(plant, pacer, sensors)
        if sensors.latency > 0.0:
            self._publish(plant, pacer, sensors)  # a delayed measurement may have come due since
        self._publish_clock()
        if wall - self._diag_ns > DIAG_EVERY_NS:
            self._diag_ns = wall
            self._look()

    def _publish_clock(self) -> None:
        """The simulated time on /clock (with publish_clock), once per time."""
        if self._clock_pub is None:
            return
        ns = self._sim_ns()
        if ns != self._clock_sent_ns:
            self._clock_sent_ns = ns
            self._clock_pub.publish(self._clock_out.fill_ns(ns))

    def _measure(self, plant: Plant, pacer: Pacer, sensors: Sensors) -> None:
        self._measured = True
        q, qd, eff = plant.measure()  # new arrays: the delay line keeps them as they are
        sensors.record(pacer.since_epoch(plant.t), q, qd, eff, plant.frozen, copy=False)

    def _publish(self, plant: Plant, pacer: Pacer, sensors: Sensors) -> None:
        m = sensors.read(pacer.since_epoch(plant.t))
        if m is None or m[0] <= self._last_published_t:
            return  # nothing new: a measurement is published once
        t, q, qd, eff = m
        self._last_published_t = t
        msg = self._states_out.fill_ns(pacer.epoch_ns + round(t * 1e9), q, qd, eff)
        self.states_pub.publish(msg)
        self.mirror_pub.publish(msg)
        self.published += 1

    # ------------------------------------------------------------------ parameters

    def _check_params(self, changes: list[Parameter]) -> SetParametersResult:
        def no(reason: str) -> SetParametersResult:
            return SetParametersResult(successful=False, reason=reason)

        for c in changes:
            if c.name in AT_CONFIGURE and self.plant is not None:
                return no(f"{c.name} is read at configure: deactivate and clean up the node first")
            if c.name == "initial_positions":
                why = initial_positions_error(c.value)
                if why:
                    return no(why)
            elif c.name in NAME_LISTS:
                try:
                    names_of(c.value)
                except ValueError as exc:
                    return no(f"{c.name}: {exc}")
            elif c.name in ("servo_voltage", "linear_voltage") and self.plant is not None:
                try:
                    self.plant.check_voltage(c.name.split("_")[0], c.value)
                except ValueError as exc:
                    return no(f"{c.name}: {exc}")
        return SetParametersResult(successful=True)

    def _apply_params(self, changes: list[Parameter]) -> None:
        for c in changes:
            self.values[c.name] = c.value
        plant, sensors = self.plant, self.sensors
        for c in changes:
            if plant is None or sensors is None:  # read at configure
                break
            if c.name == "servo_voltage":
                plant.set_voltage("servo", c.value)
            elif c.name == "linear_voltage":
                plant.set_voltage("linear", c.value)
            elif c.name == "fault.stall":
                plant.set_stalled(names_mask(c.value))
            elif c.name == "fault.freeze":
                plant.set_frozen(names_mask(c.value))
            elif c.name == "fault.power_cut":
                plant.set_power(self.active and not c.value)
            elif c.name in ("noise.position_std", "noise.velocity_std", "latency"):
                sensors.configure(**{c.name.split(".")[-1]: c.value})
            elif c.name == "noise.seed":
                sensors.reseed(c.value)
            elif c.name in ("rate", "rate_factor"):
                if self.pacer is not None:
                    self.pacer.set_rate(self.values["rate"], self.values["rate_factor"])
                if c.name == "rate":
                    self._start_timer()
            elif c.name == "publish_clock":
                self._set_clock(c.value)
            elif c.name == "max_lead":
                self.commands.set_max_lead(c.value)
        self._diag_now()

    # ------------------------------------------------------------------ diagnostics

    def _diag_soon(self) -> None:
        self._diag_ns = 0  # look at the next tick

    def _diag_now(self) -> None:
        self._diag_ns = 0
        self.diagnostics.changed()

    def _look(self) -> None:
        """A look for a change, 20 times a second inside a tick: the statuses' levels and messages alone
        (some 50 us; the statuses with their values cost several times that), and only when one of them
        moved since the last look are the statuses collected (Diagnostics.changed)."""
        key = self._headlines()
        if key != self._looked:
            self._looked = key
            self.diagnostics.changed()

    def _headlines(self) -> tuple[object, ...]:
        """What the statuses' levels and messages are made of, as _collect makes them."""
        plant = self.plant
        if plant is None:
            return self.lifecycle_state, self.error
        return self._reports(plant)

    def _reports(self, plant: Plant) -> tuple[tuple[int, str], tuple[tuple[int, str], ...]]:
        """The plant's (level, line) and each actuator's (level, text), the margin brought up to date."""
        state = self.lifecycle_state
        self._update_margin(plant)
        return (plant_summary(state, plant.dynamics, self._margin, self.refused_steps, self.last_step_error),
                tuple(actuator_reports(plant.statuses(), plant.fault_reasons(), state == "active")))

    def _update_margin(self, plant: Plant) -> None:
        """The real-time margin and the worst step of the steps since the last update (a look or a
        collection: windows of at most DIAG_EVERY_NS while the node runs)."""
        if self._cost_steps:
            per_step = self._cost_ns / self._cost_steps
            self._margin = real_time_margin(per_step * 1e-9, self.values["rate_factor"], plant.dt)
            self._worst_step_us = self._cost_max_ns * 1e-3
            self._per_step_us = per_step * 1e-3
            self._cost_ns = self._cost_steps = self._cost_max_ns = 0

    def _collect(self) -> list[Status]:
        plant = self.plant
        state = self.lifecycle_state
        if plant is None:
            msg = f"{state}" + (f": configure failed: {self.error}" if self.error else "")
            return [status(self, "plant", ERROR if self.error else WARN, msg, self._node_values)]
        (level, msg), reports = self._reports(plant)
        out = [status(self, "plant", level, msg, functools.partial(self._plant_values, plant))]
        measured: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # measured once, by the first values sent
        for k, (name, (lvl, text)) in enumerate(zip(CONTROL_NAMES, reports, strict=True)):
            out.append(status(self, name, lvl, text, functools.partial(self._actuator_values, plant, k, measured)))
        return out

    def _node_values(self) -> dict[str, Any]:
        values: dict[str, Any] = {"lifecycle state": self.lifecycle_state, "refused commands": self.refusals.total()}
        values.update(self.refusals.values())
        for gate in self.commands.gates.values():
            if gate.last_reanchor:
                values[f"last {gate.what} stamp re-anchor"] = gate.last_reanchor
        return values

    def _plant_values(self, plant: Plant) -> dict[str, Any]:
        values = self._node_values()
        if self._per_step_us == self._per_step_us:  # (NaN until a step was timed)
            values["step cost (us)"] = self._per_step_us
        values.update(self._step_cost.values("step"))
        values.update({
            "dynamics": plant.dynamics, "method": plant.method, "step (s)": plant.dt, "substeps": plant.substeps,
            "simulated time (s)": plant.t, "real-time margin": self._margin,
            "worst step (us)": self._worst_step_us, "slip (s)": self.slip, "refused steps": self.refused_steps,
            "powered": plant.powered, "servo voltage (V)": float(plant.voltage[0]),
            "linear voltage (V)": float(plant.voltage[-1]), "commands applied": self.applied,
            "commands applied late": self.applied_late, "position commands clamped": self.clamped,
            "commands waiting": len(self.commands), "states published": self.published,
            "last applied command stamp (s)": self.commands.last_applied_stamp_ns * 1e-9,
        })
        if self.last_step_error:
            values["last refused step"] = self.last_step_error
        return values

    @staticmethod
    def _actuator_values(plant: Plant, k: int,
                         measured: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> dict[str, Any]:
        if not measured:
            measured.append(plant.measure())  # (rows of a new block: the plant's later steps do not touch it)
        q, qd, eff = measured[0]
        return {"position": float(q[k]), "velocity": float(qd[k]), "effort": float(eff[k]),
                "mode": ("position", "velocity", "effort")[plant.mode[k]], "target": float(plant.target[k]),
                "voltage (V)": float(plant.voltage[k])}


def _serve(executor: Executor, node: HardwareSimNode, stop: StopSignal) -> int:
    """Spin until a signal, or until the node is finalized (the shutdown transition): then exit 0."""
    while not stop.stop and node.context.ok() and node.lifecycle_state != "finalized":
        executor.spin_once(timeout_sec=0.1)
    if node.lifecycle_state == "finalized":
        node.get_logger().info("finalized: exiting")
    return 0


def main(args: list[str] | None = None) -> int:
    return run(HardwareSimNode, args, serve=_serve, compiles=True)


if __name__ == "__main__":
    sys.exit(main())
