"""The message layouts of :mod:`handarm_ros.layouts`, bound to rclpy's message classes.

Every node builds and reads its messages through these names; the layouts
themselves (names, units, field order, the readers' checks) are written once,
in :mod:`handarm_ros.layouts`, where the bag tools take them too with rosbags'
classes (:mod:`handarm_ros.bags.layouts`)."""
from __future__ import annotations

import array
import struct
from collections.abc import Sequence
from typing import Any, NamedTuple, TypeAlias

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


class Stamp(NamedTuple):
    """A header stamp read from a message's bytes, in place of a builtin_interfaces Time (a rosidl
    __init__ with its checks: about 0.5 us, 2 on a busy machine, against 0.2); the output messages'
    ``fill`` read the same two fields of either, so the stamp is copied as it came, bit for bit."""

    sec: int
    nanosec: int


StampLike: TypeAlias = Time | Stamp  # what the output messages' fill take


def to_time(stamp: StampLike) -> Time:
    """A builtin_interfaces Time of ``stamp`` (for a message object built field by field)."""
    return stamp if isinstance(stamp, Time) else Time(sec=stamp.sec, nanosec=stamp.nanosec)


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
        self.msg = msg  # (its arrays hold the markers: their lengths are the layout's)
        self.stamp_at = t  # the offsets of the stamp and of each array (None: empty), for RawReader
        self.offsets: list[int | None] = []
        self._sec = self.buf[t:t + 4].view("<i4")
        self._nsec = self.buf[t + 4:t + 8].view("<u4")
        self.views = []
        offsets = []
        for mark in marks:
            if not len(mark):  # an empty array: nothing to fill
                self.views.append(np.zeros(0))
                self.offsets.append(None)
                continue
            o = self._find(blob, mark.astype("<f8").tobytes())
            offsets.append(o)
            self.offsets.append(o)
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

    def fill(self, stamp: StampLike, *arrays: npt.ArrayLike) -> bytes:
        """The bytes of the message with this stamp (a builtin_interfaces Time or a Stamp) and these arrays (each of
        its field's length; a wrong one is a ValueError)."""
        self._sec[0] = stamp.sec
        self._nsec[0] = stamp.nanosec
        return self._arrays(arrays)

    def fill_ns(self, ns: int, *arrays: npt.ArrayLike) -> bytes:
        """As :meth:`fill`, the stamp given in nanoseconds (no Time message built)."""
        self._sec[0], self._nsec[0] = divmod(ns, 1_000_000_000)
        return self._arrays(arrays)

    def stamped(self, stamp: StampLike) -> bytes:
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

    def fill(self, stamp: StampLike, *arrays: npt.ArrayLike) -> bytes:
        """The message's bytes: ``arrays`` one per field, in the order of ``fields``."""
        views = self._out.views
        if len(arrays) != len(views):
            raise ValueError(f"{len(arrays)} arrays for the fields {self.fields}")
        for v, x in zip(views, arrays, strict=True):
            v[:] = x
        return self._out.stamped(stamp)

    def fill_rows(self, stamp: StampLike, rows: npt.NDArray[np.float64]) -> bytes:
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

    def fill(self, stamp: StampLike, data: npt.ArrayLike, frame_id: str | None = None) -> bytes:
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

    def fill(self, stamp: StampLike, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> bytes:
        return self._out.fill(stamp, q, qd, qdd)

    def fill_ns(self, ns: int, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike) -> bytes:
        """As :meth:`fill`, stamped ``ns`` nanoseconds."""
        return self._out.fill_ns(ns, q, qd, qdd)


# --------------------------------------------------------------------------- incoming messages, read from their bytes
# rclpy hands a subscription's callback a message object built field by field in Python (the rosidl classes'
# __init__ and setters, a Time and a Header, each array converted): 19-25 us for a set-point or a JointState
# of this project, many times what its callback does with it. Subscribed with raw=True the callback gets the
# CDR bytes instead. A message of the layout the project's own publishers write (SetpointOut, JointStateOut)
# is then read from its bytes: compared with that layout's template in every byte that is not the stamp or
# a float64 array, its floats copied into an aligned buffer. Anything else is deserialized and read as a
# message, by the readers that give the reasons.

CDR_LE = b"\x00\x01"  # the encapsulation of little-endian plain CDR, what rmw writes here
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time: int32 sec, uint32 nanosec


def header_stamp(blob: bytes) -> Stamp | None:
    """The stamp of a message whose type starts with std_msgs/Header, from its CDR bytes: the Time is the
    first field, 4 bytes after the encapsulation; None unless little-endian plain CDR (then deserialize)."""
    if len(blob) < 12 or blob[0:2] != CDR_LE:
        return None
    return Stamp._make(_STAMP.unpack_from(blob, 4))


_CDR_SIZES = {"boolean": 1, "octet": 1, "char": 1, "uint8": 1, "int8": 1, "uint16": 2, "int16": 2, "uint32": 4,
              "int32": 4, "float": 4, "uint64": 8, "int64": 8, "double": 8}


def _cdr_fields(msg: Any, pos: int, spans: list[tuple[int, int]]) -> int:
    """Walks ``msg`` as plain CDR lays it out from ``pos`` (in the body, after the encapsulation): appends
    the (start, end) of every byte a field writes, not the alignment padding between them, which rmw
    leaves as whatever its buffer held; returns the end."""
    for name, typ in msg.get_fields_and_field_types().items():
        pos = _cdr_value(getattr(msg, name), typ, pos, spans)
    return pos


def _cdr_value(value: Any, typ: str, pos: int, spans: list[tuple[int, int]]) -> int:
    def put(pos: int, size: int) -> int:
        pos += -pos % size  # CDR aligns a primitive to its size (8 at most), relative to the body
        spans.append((pos, pos + size))
        return pos + size

    if typ.startswith("sequence<") and typ.endswith(">"):
        pos = put(pos, 4)  # the uint32 length, then the elements
        for x in value:
            pos = _cdr_value(x, typ[9:-1], pos, spans)
        return pos
    if typ == "string":
        pos = put(pos, 4)
        n = len(value.encode()) + 1  # the characters and their NUL
        spans.append((pos, pos + n))
        return pos + n
    if typ in _CDR_SIZES:
        return put(pos, _CDR_SIZES[typ])
    if "/" in typ:
        return _cdr_fields(value, pos, spans)
    raise ValueError(f"no CDR layout for a field of type {typ}")


class RawReader:
    """Reads the messages of one fixed layout, a :class:`Serialized` template, from their CDR bytes.

    :meth:`take` accepts a blob only when it has the template's length and, outside the stamp and the
    float64 arrays, every byte of the template that a field writes (encapsulation, frame, names, array
    lengths, the empty fields and whatever follows; not the alignment padding, which is no field and
    which rmw leaves as its buffer held it): then it is the template's message with another stamp and
    other floats, and those are copied into a buffer aligned as CDR aligns float64 (relative to the body
    after the 4-byte encapsulation), so that :attr:`views` are aligned float64 arrays in message order,
    as the template's. Anything else is refused, and the caller reads it as a message."""

    def __init__(self, template: Serialized, names: Sequence[str] = ()):
        self.key = tuple(names)  # the names of the template, as the caller built it
        blob = template.buf.tobytes()
        self.length = n = len(blob)
        spans: list[tuple[int, int]] = []
        if _cdr_fields(template.msg, 0, spans) != n - 4:
            raise RuntimeError("the CDR walk of the message does not end where its serialization does")
        mask = bytearray(n)
        mask[0:4] = b"\xff" * 4  # the encapsulation (its options too)
        for a, b in spans:
            mask[4 + a:4 + b] = b"\xff" * (b - a)
        free = [(template.stamp_at, template.stamp_at + 8)]
        for o, v in zip(template.offsets, template.views, strict=True):
            if o is not None:
                free.append((o, o + 8 * len(v)))
        for a, b in free:
            mask[a:b] = bytes(b - a)
        # The fixed bytes compared as one integer: the blob's bits under the mask against the template's
        # (a constant cost, however many names and paddings cut them into runs).
        self._mask = int.from_bytes(mask, "little")
        self._fixed = int.from_bytes(blob, "little") & self._mask
        self.stamp_at = template.stamp_at
        self._raw = np.zeros(n + 8, dtype=np.uint8)
        s = (-(self._raw.ctypes.data + 4)) % 8
        self.buf = self._raw[s:s + n]
        self._into = self.buf.data  # a memoryview: a bytes copy into it is one memcpy
        self.views = [self.buf[o:o + 8 * len(v)].view("<f8") if o is not None else np.zeros(0)
                      for o, v in zip(template.offsets, template.views, strict=True)]
        # the arrays as the rows of one strided view, where the template has one (Serialized.rows)
        self.rows: np.ndarray | None = None
        if template.rows is not None:
            first = next(o for o in template.offsets if o is not None)
            self.rows = np.ndarray(template.rows.shape, dtype="<f8", buffer=self.buf, offset=first,
                                   strides=template.rows.strides)
        self.taken = 0  # blobs read from their bytes (the tests tell the paths apart by it)

    def take(self, blob: bytes) -> bool:
        """True, the floats in :attr:`views`, when ``blob`` is a message of the template's layout."""
        if len(blob) != self.length or int.from_bytes(blob, "little") & self._mask != self._fixed:
            return False
        self._into[:] = blob
        self.taken += 1
        return True

    def stamp(self, blob: bytes) -> Stamp:
        """The header stamp of a blob :meth:`take` accepted."""
        return Stamp._make(_STAMP.unpack_from(blob, self.stamp_at))


def setpoint_reader(names: Sequence[str] = CONTROL_NAMES) -> RawReader:
    """A :class:`RawReader` of SetpointOut's set-points of these names (frame '', one point, q, qd, qdd
    given, no efforts, time_from_start 0): :attr:`RawReader.views` positions, velocities, accelerations."""
    return RawReader(SetpointOut(names)._out, names)


def joint_state_reader(names: Sequence[str] = CONTROL_NAMES,
                       fields: Sequence[str] = ("position", "velocity", "effort")) -> RawReader:
    """A :class:`RawReader` of JointStateOut's states of these names and fields (frame '')."""
    return RawReader(JointStateOut(names, fields)._out, names)


def deserialize(blob: bytes, msg_type: Any) -> tuple[Any, str]:
    """(the message, '') of a blob rclpy can deserialize as ``msg_type``, else (None, a one-line reason)."""
    from rclpy.serialization import deserialize_message

    try:
        return deserialize_message(blob, msg_type), ""
    except Exception:  # noqa: BLE001  # rmw's errors (RMWError and others) say the bytes are no message
        # (rmw's own text names its C++ source file and line: nothing a user can act on)
        kind = f"{msg_type.__module__.split('.')[0]}/{msg_type.__name__}"
        return None, f"{len(blob)} bytes that are not a {msg_type.__name__} message (they do not deserialize as {kind})"
