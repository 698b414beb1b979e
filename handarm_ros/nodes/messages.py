"""The message layouts of :mod:`handarm_ros.layouts`, bound to rclpy's message classes.

Every node builds and reads its messages through these names; the layouts
themselves (names, units, field order, the readers' checks) are written once,
in :mod:`handarm_ros.layouts`, where the bag tools take them too with rosbags'
classes (:mod:`handarm_ros.bags.layouts`)."""
from __future__ import annotations

import array
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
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


def setpoint_msg(stamp: Time, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike,
                 names: Sequence[str] = CONTROL_NAMES, frame_id: str = "") -> JointTrajectory:
    return layouts.setpoint_msg(RCLPY, stamp, q, qd, qdd, names, frame_id)


def joint_state_msg(stamp: Time, names: Sequence[str], position: npt.ArrayLike | None = None,
                    velocity: npt.ArrayLike | None = None, effort: npt.ArrayLike | None = None,
                    frame_id: str = "") -> JointState:
    return layouts.joint_state_msg(RCLPY, stamp, names, position, velocity, effort, frame_id)


def cloud_fields(names: Sequence[str]) -> list[PointField]:
    return layouts.cloud_fields(RCLPY, names)


def cloud_msg(stamp: Time, frame_id: str, fields: Sequence[PointField], data: npt.ArrayLike) -> PointCloud2:
    return layouts.cloud_msg(RCLPY, stamp, frame_id, fields, data)


def names_msg(names: Sequence[str]) -> String:
    return layouts.names_msg(RCLPY, names)


for _f in (ns_to_stamp, setpoint_msg, joint_state_msg, cloud_fields, cloud_msg, names_msg):
    _f.__doc__ = getattr(layouts, _f.__name__).__doc__


# --------------------------------------------------------------------------- outgoing messages, built once
# A node publishes the same layout thousands of times a second. Each of these holds one message kept
# serialized (CDR, as rmw serializes it): the names, fields and frame are written once, and a sample only
# overwrites its stamp and its float arrays in that buffer, through numpy views, and publishes the bytes.
# rclpy's publish of a message object converts every field to C first (the 45 names of a JointState, the
# fields of a PointCloud2 one by one), many times what publishing its bytes costs (bench/bench_kinematics_node.py).
# The layout is found, not written by hand: the message is serialized once by rmw with marker values
# in its stamp and arrays, and the markers' places are the fields' offsets (see Serialized).

_SEC_MARK = 0x2B3C4D5E  # a stamp no real message of the construction has (about year 2093)
_NSEC_MARK = 0x1A2B3C4D  # < 1e9


def _cdr_length(blob: bytes, msg: Any) -> int:
    """The length of the CDR message at the start of ``blob``. rmw_fastrtps' serialize returns a
    buffer of its estimated (upper-bound) size, with unwritten bytes after the message, which rmw's
    own publish never sends: published as they are, they reach a recorder and make strict readers
    (rosbags: "CDR message size mismatch") refuse the bag. The end is where a decoder of the type's
    definition stops."""
    from ..bags.types import typestore

    ts = typestore()
    md = ts.get_msgdef(f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}")
    _, pos = md.deserialize_cdr_le(blob[4:], 0, md.cls, ts)
    return 4 + pos


class Serialized:
    """A message of fixed layout kept as its CDR bytes, with writable views on its stamp and float arrays.

    ``msg``: the message, its fixed parts (names, fields, frame) set; ``stamp``: the Time inside it that
    each sample sets; ``arrays``: (object, field name, length) of each float64[] field a sample fills, in
    the order :meth:`fill` takes them (a uint8[] field holding an array.array('B') takes that many float64
    values as their little-endian bytes, as PointCloud2's data). Each array is serialized with that length
    whatever it held.
    """

    def __init__(self, msg: Any, stamp: Time, arrays: Sequence[tuple[object, str, int]]):
        from rclpy.serialization import serialize_message  # needs rclpy's typesupport, loaded with the nodes

        marks = []
        for k, (obj, field, n) in enumerate(arrays):
            # distinct values no stamp, length or string byte run produces
            mark = np.pi * (1.0 + np.arange(n)) + 1.0e7 * (k + 1)
            raw = isinstance(getattr(obj, field), array.array) and getattr(obj, field).typecode == "B"
            setattr(obj, field, array.array("B", mark.astype("<f8").tobytes()) if raw else darray(mark))
            marks.append(mark)
        stamp.sec, stamp.nanosec = _SEC_MARK, _NSEC_MARK
        blob = serialize_message(msg)
        if blob[1] != 1:  # CDR encapsulation: 0x0001 is little-endian, the only one rmw writes here
            raise RuntimeError("this rmw serializes big-endian CDR")
        length = _cdr_length(blob, msg)
        blob = blob[:length]
        # the buffer placed so that the CDR body (after the 4-byte encapsulation) is 8-byte aligned in
        # memory: CDR aligns float64[] relative to it, so their views are aligned arrays
        self._raw = np.zeros(length + 8, dtype=np.uint8)
        s = (-(self._raw.ctypes.data + 4)) % 8
        self.buf = self._raw[s:s + length]
        self.buf[:] = np.frombuffer(blob, dtype=np.uint8)
        t = self._find(blob, np.array([_SEC_MARK, _NSEC_MARK], dtype="<u4").tobytes())
        self._sec = self.buf[t:t + 4].view("<i4")
        self._nsec = self.buf[t + 4:t + 8].view("<u4")
        self.views = []
        offsets = []
        for mark in marks:
            if not len(mark):  # an empty array: nothing to fill
                self.views.append(np.zeros(0))
                continue
            o = self._find(blob, mark.astype("<f8").tobytes())
            offsets.append(o)
            self.views.append(self.buf[o:o + 8 * len(mark)].view("<f8"))
        for v in self.views:
            v[:] = 0.0
        # The arrays as the rows of one strided view when they are of one length and evenly spaced (a
        # JointState's, each after the 4-byte length of the next and its padding): one copy fills them all.
        self.rows: np.ndarray | None = None
        lengths = {len(m) for m in marks}
        steps = {b - a for a, b in zip(offsets[:-1], offsets[1:], strict=True)}
        if len(offsets) == len(marks) > 1 and len(lengths) == 1 and len(steps) == 1:
            self.rows = np.ndarray((len(marks), len(marks[0])), dtype="<f8", buffer=self.buf, offset=offsets[0],
                                   strides=(steps.pop(), 8))
        self._sec[0] = self._nsec[0] = 0

    @staticmethod
    def _find(blob: bytes, pattern: bytes) -> int:
        at = blob.find(pattern)
        if at < 0 or blob.find(pattern, at + 1) >= 0:
            raise RuntimeError("a field of the message was not found once in its serialization")
        return at

    def fill(self, stamp: Time, *arrays: npt.ArrayLike) -> bytes:
        """The bytes of the message with this stamp (a builtin_interfaces Time) and these arrays (each of
        its field's length; a wrong one is a ValueError)."""
        self._sec[0] = stamp.sec
        self._nsec[0] = stamp.nanosec
        return self._arrays(arrays)

    def fill_ns(self, ns: int, *arrays: npt.ArrayLike) -> bytes:
        """As :meth:`fill`, the stamp given in nanoseconds (no Time message built)."""
        self._sec[0], self._nsec[0] = divmod(ns, 1_000_000_000)
        return self._arrays(arrays)

    def stamped(self, stamp: Time) -> bytes:
        """The bytes with this stamp, the arrays as the caller wrote them into :attr:`views`."""
        self._sec[0] = stamp.sec
        self._nsec[0] = stamp.nanosec
        return self.buf.tobytes()

    def _arrays(self, arrays: tuple[npt.ArrayLike, ...]) -> bytes:
        if len(arrays) != len(self.views):
            raise ValueError(f"{len(arrays)} arrays for the message's {len(self.views)}")
        for v, x in zip(self.views, arrays, strict=True):
            v[:] = x
        return self.buf.tobytes()


class JointStateOut:
    """One sensor_msgs/JointState of fixed names, the given ``fields`` ('position', 'velocity', 'effort', in
    that order, one value a name) and the others empty: joint_state_msg's layout, serialized."""

    def __init__(self, names: Sequence[str], fields: Sequence[str] = ("position", "velocity", "effort"),
                 frame_id: str = ""):
        order = ("position", "velocity", "effort")
        if list(fields) != [f for f in order if f in fields]:
            raise ValueError(f"fields {tuple(fields)}: a subset of {order} in that order")
        self.fields = tuple(fields)
        msg = JointState(header=Header(frame_id=frame_id), name=list(names))
        self._out = Serialized(msg, msg.header.stamp, [(msg, f, len(names)) for f in self.fields])

    def fill(self, stamp: Time, *arrays: npt.ArrayLike) -> bytes:
        """The message's bytes: ``arrays`` one per field, in the order of ``fields``."""
        views = self._out.views
        if len(arrays) != len(views):
            raise ValueError(f"{len(arrays)} arrays for the fields {self.fields}")
        for v, x in zip(views, arrays, strict=True):
            v[:] = x
        return self._out.stamped(stamp)

    def fill_rows(self, stamp: Time, rows: npt.NDArray[np.float64]) -> bytes:
        """As :meth:`fill`, the arrays given as the rows of one (fields, names) array (a node's own, as
        SampleKinematics.joints): one copy into the message where its layout allows."""
        out = self._out
        if out.rows is None:
            return self.fill(stamp, *rows)
        if rows.shape != out.rows.shape:  # (a row would broadcast)
            raise ValueError(f"rows of shape {rows.shape} for the fields {self.fields} of {out.rows.shape[1]} names")
        out.rows[...] = rows
        return out.stamped(stamp)

    def fill_ns(self, ns: int, *arrays: npt.ArrayLike) -> bytes:
        """As :meth:`fill`, stamped ``ns`` nanoseconds."""
        if len(arrays) != len(self.fields):
            raise ValueError(f"{len(arrays)} arrays for the fields {self.fields}")
        return self._out.fill_ns(ns, *arrays)


class CloudOut:
    """One sensor_msgs/PointCloud2 of fixed fields and size (cloud_msg's layout), serialized; a new frame
    re-serializes it once."""

    def __init__(self, frame_id: str, fields: Sequence[PointField], width: int):
        k = len(fields)
        self.shape = (int(width), k)
        self._fields = list(fields)
        self._make(frame_id)

    def _make(self, frame_id: str) -> None:
        w, k = self.shape
        msg = PointCloud2(header=Header(frame_id=frame_id), height=1, width=w, fields=self._fields,
                          is_bigendian=False, point_step=8 * k, row_step=8 * k * w, is_dense=True)
        msg.data = array.array("B")  # uint8[]: Serialized writes its float64 values as their bytes
        self._out = Serialized(msg, msg.header.stamp, [(msg, "data", w * k)])
        self._grid = self._out.views[0].reshape(self.shape)  # the data's bytes as (width, fields) float64
        self.frame_id = frame_id

    def fill(self, stamp: Time, data: npt.ArrayLike, frame_id: str | None = None) -> bytes:
        """The message's bytes: ``data`` (width, fields) float64; ``frame_id`` the header's (None: as it is)."""
        if frame_id is not None and frame_id != self.frame_id:
            self._make(frame_id)
        shape = data.shape if isinstance(data, np.ndarray) else np.shape(data)
        if shape != self.shape:
            raise ValueError(f"cloud data of shape {shape}, the cloud holds {self.shape}")
        self._grid[...] = data
        return self._out.stamped(stamp)


class SetpointOut:
    """One handarm/setpoint JointTrajectory (one point) of fixed names, refilled per tick (setpoint_msg's
    layout), serialized."""

    def __init__(self, names: Sequence[str] = CONTROL_NAMES, frame_id: str = ""):
        pt = JointTrajectoryPoint(effort=darray(()), time_from_start=Duration(sec=0, nanosec=0))
        msg = JointTrajectory(header=Header(frame_id=frame_id), joint_names=list(names), points=[pt])
        n = len(names)
        self._out = Serialized(msg, msg.header.stamp, [(pt, "positions", n), (pt, "velocities", n),
                                                       (pt, "accelerations", n)])

    def fill(self, stamp: Time, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> bytes:
        return self._out.fill(stamp, q, qd, qdd)

    def fill_ns(self, ns: int, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> bytes:
        """As :meth:`fill`, stamped ``ns`` nanoseconds."""
        return self._out.fill_ns(ns, q, qd, qdd)
