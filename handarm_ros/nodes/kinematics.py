"""kinematics node: the passive joints and every point from the set-points or the measured states.

Per input sample one call of the compiled kinematics (:class:`handarm_ros.core.stream.SampleKinematics`,
the kernel of :func:`handarm_ros.core.kinematics.kinematics`, chapters 4 and 5 of the thesis) and three
messages, each with the header stamp of that input:

* ``joint_states`` (sensor_msgs/JointState): the 45 joints of the URDF's kinematic tree
  (``model.tree_joints``, the URDF's joint names and order), position and velocity (rad, rad/s;
  m, m/s for the actuator rods), for robot_state_publisher and RViz;
* ``handarm/point_states`` (sensor_msgs/PointCloud2): the 115 points of ``model.point_names`` in
  that order, fields ``x y z vx vy vz ax ay az`` (float64, m, m/s, m/s^2) in frame ``frame_id``;
  the names, one per line, on the latched ``handarm/point_states/names``;
* ``handarm/markers`` (visualization_msgs/MarkerArray) at ``marker_rate``: the fingertip paths
  (the last ``trail_length`` samples of each point ``finger_<d>_E``) and all the points.

``robot_description`` (latched) carries the URDF of the same model, published once at start.

With ``source: measured`` the input is ``handarm/actuator_states`` (positions and velocities of the
13); the accelerations are estimated by :class:`handarm_ros.core.estimation.AccelerationEstimator`
(filtered backward difference of the velocities, cut-off ``accel_cutoff_hz``; restarts at 0 on the
first sample, after a gap over 0.5 s, on a change of source and on a backward jump of the ROS clock).

An input that cannot be computed (non-finite values, wrong lengths, unknown, missing or duplicated
names, a stamp refused by the stamp rule of :mod:`handarm_ros.nodes.inputs`, a position outside its
admissible range; a pose where a linkage cannot assemble) is refused: a throttled log line and a
/diagnostics warning; the node keeps its last good state and never publishes a non-finite value.
"""
from __future__ import annotations

import sys
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import ColorRGBA, Header, String
from visualization_msgs.msg import Marker, MarkerArray
from rclpy.parameter import Parameter
import numpy.typing as npt
from rclpy.timer import Timer

from ..core.errors import HandarmError
from ..core.model import N_CONTROL, N_FINGERS
from ..core.stream import SampleKinematics
from ..core.urdf import urdf_xml
from . import inputs, messages
from .diagnostics import Diagnostics, Status
from .params import Param, declare, load_model_param
from .qos import JOINT_STATES, LATCHED, MARKERS, POINT_STATES, ROBOT_DESCRIPTION, STREAM
from .runner import run

PARAMS = inputs.PARAMS + (
    Param("frame_id", "world", "frame of the point cloud and the markers: the URDF's root link (frame 0)"),
    Param("marker_rate", 10.0, "rate of handarm/markers (Hz), 0 = no markers", range=(0.0, 100.0)),
    Param("trail_length", 200, "samples in each fingertip path", range=(2, 5000)),
    Param("model", "", "model file ('' = the default config/handarm.yaml)", read_only=True),
)

_TRAIL_COLORS = ((0.90, 0.30, 0.20), (0.95, 0.65, 0.10), (0.30, 0.75, 0.30), (0.20, 0.55, 0.90),
                 (0.65, 0.35, 0.85))


class KinematicsNode(Node):
    """Set-points or measured actuator states in; joint states, point states and markers out."""

    def __init__(self, node_name: str = "kinematics", **kwargs: Any):
        super().__init__(node_name, **kwargs)
        values = declare(self, PARAMS)
        if not values["frame_id"].strip():
            raise ValueError("parameter frame_id must be a frame name, got ''")
        self.add_on_set_parameters_callback(self._check_params)
        self.model = load_model_param(values["model"])
        model = self.model

        # Everything a sample needs that does not depend on it, built once.
        self._tree = np.array([model.joint_index(j.name) for j in model.tree_joints], dtype=np.intp)
        self.joint_names = [j.name for j in model.tree_joints]
        self.point_names = list(model.point_names)
        self._tips = np.array([model.point_index(f"finger_{d}_E") for d in range(1, N_FINGERS + 1)], dtype=np.intp)
        self._fields = messages.cloud_fields(messages.POINT_FIELDS)
        # one compiled call a sample; its cloud (points, 9) holds the last accepted sample
        self.sample = SampleKinematics(model, self._tree)
        self._cloud = self.sample.cloud
        self._joints = self.sample.joints  # (2, tree joints): their values and rates, joint_states' arrays
        # the fingertips' x y z as indices into the cloud's flat view: one indexed copy a sample into the trail
        self._cloud_flat = self._cloud.reshape(-1)
        self._tip_xyz = (self._tips[:, None] * self._cloud.shape[1] + np.arange(3)).ravel()
        self._frame_id: str = values["frame_id"]
        # the outgoing messages, their names and fields set once
        self._joint_states_out = messages.JointStateOut(self.joint_names, ("position", "velocity"))
        self._cloud_out = messages.CloudOut(self._frame_id, self._fields, len(self.point_names))
        # The first call of a compiled entry point loads (or compiles) it: pay that now, not on the
        # first sample.
        self.sample(np.mean(model.admissible_ranges, axis=1), np.zeros(N_CONTROL), np.zeros(N_CONTROL))
        self.sample.cloud[:] = 0.0

        self.joint_states_pub = self.create_publisher(JointState, JOINT_STATES, STREAM)
        self.point_states_pub = self.create_publisher(PointCloud2, POINT_STATES, STREAM)
        self.markers_pub = self.create_publisher(MarkerArray, MARKERS, STREAM)
        self._pub_names = self.create_publisher(String, POINT_STATES + "/names", LATCHED)
        self._pub_urdf = self.create_publisher(String, ROBOT_DESCRIPTION, LATCHED)
        self._pub_names.publish(messages.names_msg(self.point_names))
        self._pub_urdf.publish(String(data=urdf_xml(model)))

        self._trail_length = 0
        self._trail_i = 0
        self._trail_n = 0
        self._marker_timer: Timer | None = None
        self._markers_dirty = False
        self._make_trails(values["trail_length"])
        self._set_marker_rate(values["marker_rate"])

        # Subscribed last: the first sample finds everything in place.
        self.input = inputs.MotionInput(self, values["source"], values["accel_cutoff_hz"], self._compute)
        self.refusals = self.input.refusals
        self.add_post_set_parameters_callback(self._apply_params)
        self.diagnostics = Diagnostics(self, self._collect)

    def destroy_node(self) -> None:
        self.input.destroy()
        super().destroy_node()

    @property
    def samples(self) -> int:
        return self.input.samples

    # ------------------------------------------------------------------ compute and publish

    def _compute(self, stamp: messages.StampLike, q: npt.NDArray[np.float64], qd: npt.NDArray[np.float64],
                 qdd: npt.NDArray[np.float64]) -> str | None:
        sk = self.sample
        try:
            cloud = sk.of_arrays(q, qd, qdd)  # refused: non-finite input or result, a loop that cannot close
        except (HandarmError, ValueError) as exc:
            return str(exc)
        self.joint_states_pub.publish(self._joint_states_out.fill_rows(stamp, self._joints))
        self.point_states_pub.publish(self._cloud_out.fill(stamp, cloud, self._frame_id))
        i = self._trail_i
        self._trail[i] = self._cloud_flat[self._tip_xyz]  # (an indexed copy costs half np.take's with out=)
        i += 1
        self._trail_i = 0 if i == self._trail_length else i
        if self._trail_n < self._trail_length:
            self._trail_n += 1
        self._markers_dirty = True
        return None

    # ------------------------------------------------------------------ markers

    def _make_trails(self, length: int) -> None:
        self._trail_length = int(length)
        self._trail = np.zeros((self._trail_length, N_FINGERS * 3))  # per sample, fingers 1-5 x y z
        self._trail_i = 0  # next slot
        self._trail_n = 0  # slots filled
        # The marker messages and their Point objects are built once and refilled in place: a Point
        # set through its properties costs a fifth of a new one.
        self._trail_markers = []
        for d in range(N_FINGERS):
            r, g, b = _TRAIL_COLORS[d]
            m = Marker(ns="fingertip_paths", id=d, type=Marker.LINE_STRIP, action=Marker.ADD,
                       color=ColorRGBA(r=r, g=g, b=b, a=1.0))
            m.pose.orientation.w = 1.0
            m.scale.x = 0.002  # line width, m
            self._trail_markers.append((m, [Point() for _ in range(self._trail_length)]))
        m = Marker(ns="points", id=0, type=Marker.SPHERE_LIST, action=Marker.ADD,
                   color=ColorRGBA(r=0.1, g=0.1, b=0.1, a=0.8), points=[Point() for _ in self.point_names])
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = 0.006  # sphere diameter, m
        self._points_marker = m

    def _set_marker_rate(self, rate: float) -> None:
        if self._marker_timer is not None:
            self.destroy_timer(self._marker_timer)
            self._marker_timer = None
            # RViz keeps markers of lifetime 0: clear them when they stop.
            self.markers_pub.publish(MarkerArray(markers=[Marker(header=Header(frame_id=self._frame_id),
                                                                     action=Marker.DELETEALL)]))
        if rate > 0:
            self._marker_timer = self.create_timer(1.0 / rate, self._publish_markers)

    def _publish_markers(self) -> None:
        """Only when a sample came since the last ones: a held stream costs nothing."""
        if not self._markers_dirty:
            return
        self._markers_dirty = False
        self.markers_pub.publish(self.markers())

    def markers(self) -> MarkerArray:
        """The fingertip paths (oldest sample first) and the points of the last accepted sample."""
        stamp = self.input.stamp
        header = Header(stamp=stamp if stamp is not None else Time(), frame_id=self._frame_id)
        out = []
        n = self._trail_n
        if n >= 2:  # a LINE_STRIP needs two points
            order = np.arange(self._trail_i - n, self._trail_i) % self._trail_length
            for d, (m, pool) in enumerate(self._trail_markers):
                pts = pool[:n]
                _fill(pts, self._trail[order, 3 * d:3 * d + 3])
                m.header = header
                m.points = pts
                out.append(m)
        _fill(self._points_marker.points, self._cloud[:, 0:3])
        self._points_marker.header = header
        out.append(self._points_marker)
        return MarkerArray(markers=out)

    # ------------------------------------------------------------------ parameters

    def _check_params(self, changes: list[Parameter]) -> SetParametersResult:
        for c in changes:
            if c.name == "frame_id" and not (isinstance(c.value, str) and c.value.strip()):
                return SetParametersResult(successful=False, reason="frame_id must be a frame name, got ''")
        return SetParametersResult(successful=True)

    def _apply_params(self, changes: list[Parameter]) -> None:
        for c in changes:
            if c.name == "source" and c.value != self.input.source:
                self.input.subscribe(c.value)
                self._make_trails(self._trail_length)  # a path of another source is not this one's
            elif c.name == "accel_cutoff_hz":
                self.input.set_cutoff(c.value)
            elif c.name == "frame_id":
                self._frame_id = c.value
            elif c.name == "marker_rate":
                self._set_marker_rate(c.value)
            elif c.name == "trail_length" and c.value != self._trail_length:
                self._make_trails(c.value)
        self.diagnostics.changed()

    # ------------------------------------------------------------------ diagnostics

    def _collect(self) -> list[Status]:
        return [self.input.status("kinematics")]


def _fill(points: list, xyz: np.ndarray) -> None:
    for p, (x, y, z) in zip(points, xyz.tolist(), strict=True):
        p.x = x
        p.y = y
        p.z = z


def main(args: list[str] | None = None) -> int:
    return run(KinematicsNode, args, compiles=True)


if __name__ == "__main__":
    sys.exit(main())
