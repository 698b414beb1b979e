"""The message layouts of :mod:`handarm_ros.layouts`, bound to rclpy's message classes.

Every node builds and reads its messages through these names; the layouts
themselves (names, units, field order, the readers' checks) are written once,
in :mod:`handarm_ros.layouts`, where the bag tools take them too with rosbags'
classes (:mod:`handarm_ros.bags.layouts`)."""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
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


# --------------------------------------------------------------------------- outgoing messages, built once
# A node publishes the same layout thousands of times a second: each of these holds one message whose
# names, fields and frame are set once (rosidl checks a list of names string by string), and a sample only
# refills its stamp and its float arrays in bulk. rclpy serializes a message when it is published, so
# refilling it for the next sample is safe.


class JointStateOut:
    """One sensor_msgs/JointState of fixed names, refilled per sample (the layout of joint_state_msg)."""

    def __init__(self, names: Sequence[str], frame_id: str = ""):
        self.msg = JointState(header=Header(frame_id=frame_id), name=list(names))

    def fill(self, stamp: Time, position=None, velocity=None, effort=None) -> JointState:
        m = self.msg
        m.header.stamp = stamp
        m.position = darray(() if position is None else position)
        m.velocity = darray(() if velocity is None else velocity)
        m.effort = darray(() if effort is None else effort)
        return m


class CloudOut:
    """One sensor_msgs/PointCloud2 of fixed fields and size, refilled per sample (the layout of cloud_msg)."""

    def __init__(self, frame_id: str, fields: Sequence[PointField], width: int):
        k = len(fields)
        self.shape = (int(width), k)
        self.msg = PointCloud2(header=Header(frame_id=frame_id), height=1, width=int(width), fields=list(fields),
                               is_bigendian=False, point_step=8 * k, row_step=8 * k * int(width), is_dense=True)

    def fill(self, stamp: Time, data, frame_id: str | None = None) -> PointCloud2:
        data = np.ascontiguousarray(data, dtype="<f8")
        if data.shape != self.shape:
            raise ValueError(f"cloud data of shape {data.shape}, the cloud holds {self.shape}")
        m = self.msg
        m.header.stamp = stamp
        if frame_id is not None and frame_id != m.header.frame_id:
            m.header.frame_id = frame_id
        m.data = data.tobytes()
        return m


class SetpointOut:
    """One handarm/setpoint JointTrajectory (one point) of fixed names, refilled per tick (setpoint_msg's
    layout)."""

    def __init__(self, names: Sequence[str] = CONTROL_NAMES, frame_id: str = ""):
        self._point = JointTrajectoryPoint(effort=darray(()), time_from_start=Duration(sec=0, nanosec=0))
        self.msg = JointTrajectory(header=Header(frame_id=frame_id), joint_names=list(names), points=[self._point])

    def fill(self, stamp: Time, q, qd, qdd) -> JointTrajectory:
        self.msg.header.stamp = stamp
        pt = self.msg.points[0]
        pt.positions = darray(q)
        pt.velocities = darray(qd)
        pt.accelerations = darray(qdd)
        return self.msg
