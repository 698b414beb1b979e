"""The message layouts of :mod:`handarm_ros.layouts`, bound to rclpy's message classes.

Every node builds and reads its messages through these names; the layouts
themselves (names, units, field order, the readers' checks) are written once,
in :mod:`handarm_ros.layouts`, where the bag tools take them too with rosbags'
classes (:mod:`handarm_ros.bags.layouts`)."""
from __future__ import annotations

from collections.abc import Sequence

from builtin_interfaces.msg import Duration, Time
from sensor_msgs.msg import JointState, PointCloud2, PointField
from std_msgs.msg import Header, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from .. import layouts
from ..core.model import CONTROL_NAMES
from ..layouts import (  # noqa: F401
    POINT_FIELDS,
    REACTION_FIELDS,
    BadMessage,
    darray,
    duration_to_s,
    name_order,
    point_state_rows,
    reaction_rows,
    read_cloud,
    read_goal,
    read_joint_state,
    read_setpoint,
    read_wrench,
    stamp_to_ns,
)

RCLPY = layouts.MessageClasses(Time=Time, Duration=Duration, Header=Header, JointState=JointState,
                               JointTrajectory=JointTrajectory, JointTrajectoryPoint=JointTrajectoryPoint,
                               PointCloud2=PointCloud2, PointField=PointField, String=String,
                               floats=darray, blob=bytes)


def ns_to_stamp(ns: int) -> Time:
    return layouts.ns_to_stamp(RCLPY, ns)


def setpoint_msg(stamp: Time, q, qd, qdd, names: Sequence[str] = CONTROL_NAMES, frame_id: str = "") -> JointTrajectory:
    return layouts.setpoint_msg(RCLPY, stamp, q, qd, qdd, names, frame_id)


def joint_state_msg(stamp: Time, names: Sequence[str], position=None, velocity=None, effort=None,
                    frame_id: str = "") -> JointState:
    return layouts.joint_state_msg(RCLPY, stamp, names, position, velocity, effort, frame_id)


def cloud_fields(names: Sequence[str]) -> list[PointField]:
    return layouts.cloud_fields(RCLPY, names)


def cloud_msg(stamp: Time, frame_id: str, fields: Sequence[PointField], data) -> PointCloud2:
    return layouts.cloud_msg(RCLPY, stamp, frame_id, fields, data)


def names_msg(names: Sequence[str]) -> String:
    return layouts.names_msg(RCLPY, names)


for _f in (ns_to_stamp, setpoint_msg, joint_state_msg, cloud_fields, cloud_msg, names_msg):
    _f.__doc__ = getattr(layouts, _f.__name__).__doc__
