"""What every node of the suite shares, under one name: the QoS and topic names (:mod:`.qos`), the
parameters and the files they name (:mod:`.params`), /diagnostics and refusals (:mod:`.diagnostics`),
and the body of main() (:mod:`.runner`). A node's module imports this one; each concept lives in its own."""
from __future__ import annotations

from .diagnostics import ERROR, OK, STALE, WARN, Diagnostics, Refusals, kv, status
from .params import Param, declare, load_model_param, load_motion_param
from .qos import (ACTUATOR_EFFORTS, ACTUATOR_STATES, DIAGNOSTICS, DIAGNOSTICS_TOPIC, JOINT_REACTIONS, JOINT_STATES,
                  LATCHED, MARKERS, POINT_STATES, ROBOT_DESCRIPTION, ROBOT_JOINT_COMMAND, ROBOT_JOINT_STATES,
                  SETPOINT, STREAM, TIP_WRENCH, WRENCH_MARKERS)
from .runner import (StopSignal, default_executor, init, internal_error, ros_args_error, run, spin,
                     warn_unknown_parameters)

__all__ = [
    "ACTUATOR_EFFORTS", "ACTUATOR_STATES", "DIAGNOSTICS", "DIAGNOSTICS_TOPIC", "ERROR", "JOINT_REACTIONS",
    "JOINT_STATES", "LATCHED", "MARKERS", "OK", "POINT_STATES", "ROBOT_DESCRIPTION", "ROBOT_JOINT_COMMAND",
    "ROBOT_JOINT_STATES", "SETPOINT", "STALE", "STREAM", "TIP_WRENCH", "WARN", "WRENCH_MARKERS", "Diagnostics",
    "Param", "Refusals", "StopSignal", "declare", "default_executor", "init", "internal_error", "kv",
    "load_model_param", "load_motion_param", "ros_args_error", "run", "spin", "status",
    "warn_unknown_parameters",
]
