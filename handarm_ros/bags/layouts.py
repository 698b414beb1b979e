"""The message layouts of :mod:`handarm_ros.layouts` bound to rosbags' typestore classes:
the same messages the nodes publish, built where rclpy is not installed, for
bags written from files (``handarm scenario --bag``)."""
from __future__ import annotations

import numpy as np

from .. import layouts
from .types import typestore


def _classes() -> layouts.MessageClasses:
    t = typestore().types
    return layouts.MessageClasses(
        Time=t["builtin_interfaces/msg/Time"], Duration=t["builtin_interfaces/msg/Duration"],
        Header=t["std_msgs/msg/Header"], JointState=t["sensor_msgs/msg/JointState"],
        JointTrajectory=t["trajectory_msgs/msg/JointTrajectory"],
        JointTrajectoryPoint=t["trajectory_msgs/msg/JointTrajectoryPoint"],
        PointCloud2=t["sensor_msgs/msg/PointCloud2"], PointField=t["sensor_msgs/msg/PointField"],
        String=t["std_msgs/msg/String"],
        floats=lambda x: np.array(x, dtype=np.float64).reshape(-1),
        blob=lambda b: np.frombuffer(b, dtype=np.uint8))


ROSBAGS = _classes()
