"""trajectory_generator: plays a motion of (4.1)/(4.2) segments as set-points.

Publishes ``handarm/setpoint`` (trajectory_msgs/JointTrajectory, one point,
the 13 control parameters: positions, velocities, accelerations) once per
tick of a timer at parameter ``rate`` on the node's clock, so ``use_sim_time``
works. Each set-point is the motion at its header stamp, the clock's now():
the motion time advances with the clock, not with the number of ticks, so a
late tick does not slow the motion. A tick so late that the timer skipped
periods first publishes the set-points of the ticks it skipped, each the motion
at its own stamp, the time that tick was due on the timer's schedule (at most
:data:`handarm_ros.core.pacing.CATCH_UP_TICKS`; older ones are skipped and
counted in /diagnostics), never earlier than the last command: a busy
executor does not leave holes in the stream.

What plays (the scenario by ``loop``, a goal, holding) and every rule of
start, stop, reset and goals is :class:`handarm_ros.core.playback.Playback`;
this node only translates messages, services and parameters into its calls.

Goals on ``~/goal`` (trajectory_msgs/JointTrajectory): any non-empty subset of
the 13 names, points with time_from_start > 0 and strictly increasing
(counted from the goal's arrival; header.stamp is ignored), positions only
(velocities, accelerations and efforts may be given, finite and one per name,
and are ignored: the law fixes them). Each named parameter moves from the
current set-point position through its waypoints by parameter ``goal_law``:
'smooth' = (4.1) between consecutive waypoints, at rest at each one;
'linear' = (4.2), constant speed between waypoints. The others hold their
current position. No position jump; the velocity steps at the arrival to the
goal's start value (0 for 'smooth', the first segment's speed for 'linear'),
the parameters outside the goal stop where they are; a 'linear' goal also
steps at each waypoint and to 0 at its end. After its last waypoint the goal
holds at rest. A goal plays at once, also while stopped. A goal whose segment asks more than an
actuator's no-load speed at the bus voltages ``servo_voltage``, ``linear_voltage`` is refused with the
reason (:func:`handarm_ros.core.playback.check_speed`).
"""
from __future__ import annotations

import functools
import sys
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from rclpy.parameter import Parameter
import numpy as np
import numpy.typing as npt

from ..core.errors import HandarmError
from ..core.motion import LINEAR, SMOOTH
from ..core.pacing import missed_ticks
from rcl_interfaces.msg import SetParametersResult

from ..core.playback import (FORTH_BACK, GOAL, HOLDING, LOOPS, NONE, PLAYING, Playback, check_in_range,
                             no_load_speeds)
from . import messages
from .diagnostics import OK, WARN, Diagnostics, Refusals, Status, status
from .params import Param, declare, load_model_param, load_motion_param
from .qos import SETPOINT, STREAM
from .runner import run
from .cost import CallbackCost

PARAMS = (
    Param("scenario", "", "scenario YAML file of the motion to play ('' = config/scenario_thesis.yaml)",
          read_only=True),
    Param("model", "", "model YAML file whose ranges goals must respect ('' = config/handarm.yaml)",
          read_only=True),
    Param("rate", 100.0, "set-points published per second (Hz)", range=(1.0, 2000.0)),
    Param("loop", NONE, "how the scenario plays: once then hold its last point; forth then back in "
          "time, again and again; or forth again and again (jumps back to its start)",
          choices=LOOPS, read_only=True),
    Param("autostart", True, "play the scenario at the first tick; false: hold its first point "
          "until ~/start", read_only=True),
    Param("servo_voltage", 6.0, "servo bus supply (V), as hardware_sim's: a goal asking more than a servo's "
          "no-load speed at it is refused", range=(0.0, 100.0)),
    Param("linear_voltage", 12.0, "linear actuators' bus supply (V), as hardware_sim's: a goal asking more "
          "than a rod's no-load speed at it is refused", range=(0.0, 100.0)),
    Param("goal_law", SMOOTH, "law between the waypoints of a goal: (4.1), at rest at each waypoint, "
          "or (4.2), constant speed", choices=(SMOOTH, LINEAR)),
)

STATE_TEXT = {PLAYING: "playing the scenario", GOAL: "playing a goal", HOLDING: "holding"}


class TrajectoryGeneratorNode(Node):
    def __init__(self, node_name: str = "trajectory_generator", **kwargs: Any):
        super().__init__(node_name, **kwargs)
        p = declare(self, PARAMS)
        self.model = load_model_param(p["model"])
        motion = load_motion_param(p["scenario"])
        check_in_range(motion, self.model)
        self.playback = Playback(motion, p["loop"])
        self._voltages = {"servo_voltage": p["servo_voltage"], "linear_voltage": p["linear_voltage"]}
        self.speeds = self._speeds(self._voltages)  # ValueError naming the parameter: exit 2
        self.refusals = Refusals(self)
        self._rate = float(p["rate"])
        self._goal_law = p["goal_law"]
        self._autostart = bool(p["autostart"])
        self._first_tick = True
        self._period_ns = round(1e9 / self._rate)
        self._last_ns: int | None = None  # stamp of the last set-point, or of the last command if later
        self._last_due: int | None = None  # when the timer's last tick was due (its schedule)
        self.caught_up = 0  # set-points of missed ticks published late
        self.skipped = 0  # missed ticks beyond the catch-up limit, never published
        self.goals_accepted = 0
        self._goal_refused = False
        self._state = HOLDING

        self._tick_clock = self.get_clock()
        self._pub = self.create_publisher(JointTrajectory, SETPOINT, STREAM)
        self._setpoint_out = messages.SetpointOut()  # names set once, refilled per tick
        self.tick_cost = CallbackCost()  # the ticks' median and worst over the last second
        self.create_subscription(JointTrajectory, "~/goal", self._on_goal, STREAM)
        for name, call in (("start", self.playback.start), ("stop", self.playback.stop),
                           ("reset", self.playback.reset)):
            self.create_service(Trigger, f"~/{name}", self._trigger(name, call))
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._on_parameters)
        self._timer = self.create_timer(1.0 / self._rate, self._tick)
        self.diagnostics = Diagnostics(self, self._statuses)
        what = "plays it at the first tick" if self._autostart else "holds its first point until ~/start"
        self.get_logger().info(
            f"{motion.name}: {self.playback.duration:.6g} s, loop {p['loop']}, {self._rate:g} Hz; {what}")

    # ------------------------------------------------------------------ ticks

    def _now_ns(self) -> int:
        # the clock's value as an int: rclpy's Clock.now() wraps it in a Time object first
        handle = self._tick_clock.handle
        with handle:  # held while read, as Clock.now() does
            return int(handle.get_now().nanoseconds)

    def _tick(self) -> None:
        t0 = time.perf_counter_ns()
        ns = self._now_ns()
        if self._first_tick:
            # At the first tick, not at construction: the first set-point is the
            # motion's first point however long the executor took to start.
            self._first_tick = False
            if self._autostart:
                self.playback.start(ns)
        # the timer's own schedule: this tick was due a period before its next call (rcl advanced it)
        until = self._timer.time_until_next_call()
        due = ns + until - self._period_ns if until is not None else ns
        late, skipped = missed_ticks(self._last_due, due, self._period_ns, after_ns=self._last_ns)
        self._last_due = due
        self.skipped += skipped
        try:
            for stamp in late:
                self._publish(stamp)
            self.caught_up += len(late)
            self._publish(ns)
        except Exception:
            # Ctrl-C: rclpy's signal thread shuts the context down while a tick
            # may be running; the publisher then refuses (RCLError). Not an error.
            if self.context.ok():
                raise
            return
        self._advance_floor(ns)
        state = self.playback.state(ns)
        if state != self._state:
            self._state = state
            self.diagnostics.changed()
        self.tick_cost.add(time.perf_counter_ns() - t0)

    def _publish(self, ns: int) -> None:
        q, qd, qdd = self.playback.sample(ns)
        self._pub.publish(self._setpoint_out.fill_ns(ns, q, qd, qdd))

    def _advance_floor(self, ns: int) -> None:
        """A set-point was published, or a command acted, at ns: no missed tick at or before it is filled in
        (it would be out of order, or the motion changed there)."""
        if self._last_ns is None or ns > self._last_ns:
            self._last_ns = ns

    # ------------------------------------------------------------------ commands

    def _trigger(self, name: str, call: Callable[[int], tuple[bool, str]]) -> Callable[[Any, Any], Any]:
        def serve(request: Any, response: Any) -> Any:
            self._first_tick = False  # an explicit command cancels a pending autostart
            ns = self._now_ns()
            response.success, response.message = call(ns)
            self._advance_floor(ns)
            self.get_logger().info(f"~/{name}: {response.message}")
            self.diagnostics.changed()
            return response
        return serve

    def _on_goal(self, msg: JointTrajectory) -> None:
        try:
            joints, times, values = messages.read_goal(msg)
            ns = self._now_ns()
            motion = self.playback.goal(ns, joints, times, values, self._goal_law, self.model, self.speeds)
        except (HandarmError, ValueError) as exc:  # BadMessage, MotionError, ConfigError: the reason
            self._goal_refused = True
            self.refusals("goal", str(exc))
            self.diagnostics.changed()
            return
        self._first_tick = False
        self._advance_floor(ns)
        self.goals_accepted += 1
        self._goal_refused = False
        self.get_logger().info(f"goal accepted: {len(joints)} joint(s), {len(times)} waypoint(s), "
                               f"{motion.t_end:.6g} s, law {self._goal_law}")
        self.diagnostics.changed()

    def _speeds(self, volts: dict[str, float]) -> npt.NDArray[np.float64]:
        try:
            return no_load_speeds(self.model, volts["servo_voltage"], volts["linear_voltage"])
        except ValueError as exc:
            raise ValueError(f"parameter servo_voltage / linear_voltage: {exc}") from None

    def _check_parameters(self, changes: list[Parameter]) -> SetParametersResult:
        volts = dict(self._voltages)
        volts.update({c.name: c.value for c in changes if c.name in volts})
        try:
            self._speeds(volts)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _on_parameters(self, changed: list[Parameter]) -> None:
        # Validity (ranges, choices, read-only) was checked before the change.
        for prm in changed:
            if prm.name == "rate":
                self._rate = float(prm.value)
                self._period_ns = round(1e9 / self._rate)
                self._last_due = None  # a new timer, a new schedule
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(1.0 / self._rate, self._tick)
            elif prm.name == "goal_law":
                self._goal_law = prm.value
            elif prm.name in self._voltages:
                self._voltages[prm.name] = prm.value
                self.speeds = self._speeds(self._voltages)

    # ------------------------------------------------------------------ diagnostics

    def _statuses(self) -> list[Status]:
        ns = self._now_ns()
        pb = self.playback
        state = pb.state(ns)
        text = STATE_TEXT[state]
        if state == PLAYING:
            text += f" (loop {pb.loop})"
        elif state == HOLDING:
            text += " at the end" if pb.ended(ns) else " (stopped)"
        level = OK
        if self._goal_refused:
            level = WARN
            text += f"; last goal refused: {self.refusals.last.get('goal', '')}"
        values = functools.partial(self._playback_values, ns, state)
        return [status(self, "playback", level, text, values)]

    def _playback_values(self, ns: int, state: str) -> dict[str, Any]:
        pb = self.playback
        values: dict[str, Any] = {
            "state": state,
            "source": pb.source,
            "loop": pb.loop,
            "motion time (s)": pb.motion_time(ns),
            "duration (s)": pb.duration,
            "rate (Hz)": self._rate,
            "goal law": self._goal_law,
            "goals accepted": self.goals_accepted,
            "goals refused": self.refusals.count.get("goal", 0),
            "missed ticks caught up": self.caught_up,
            "missed ticks skipped": self.skipped,
            **self.tick_cost.values("tick"),
        }
        if pb.loop == FORTH_BACK and pb.source == "scenario":
            values["direction"] = "back" if pb.backwards(ns) else "forth"
        values.update(self.refusals.values())
        return values


def main(args: list[str] | None = None) -> int:
    return run(TrajectoryGeneratorNode, args)


if __name__ == "__main__":
    sys.exit(main())
