"""Message <-> array conversion, in one place, for rclpy messages and for bag files alike.

Nodes never build or read a message field by field themselves: they call
these functions (through :mod:`handarm_ros.nodes.messages`, which binds them to
rclpy's message classes), and the bag tools call the same functions bound to
rosbags' typestore classes (:mod:`handarm_ros.bags.layouts`, no rclpy), so a
layout (names, units, field order) is defined once and documented here and in
the README's interface table. The builders take a :class:`MessageClasses`
first; the readers only read attributes, so they take either kind of message.

Validation raises :class:`~handarm_ros.errors.BadMessage` with a one-line reason that a node logs
(throttled) and reports on /diagnostics; the caller keeps its last good state.

Layouts
-------
* set-point (``handarm/setpoint``): trajectory_msgs/JointTrajectory with
  exactly one point; ``joint_names`` the 13 control parameters (any order),
  ``positions`` required, ``velocities`` and ``accelerations`` either empty
  (taken as 0) or one per name. rad, rad/s, rad/s^2 for servos; m, m/s, m/s^2
  for the linear actuators' rods.
* actuator states, efforts, /joint_states: sensor_msgs/JointState.
* point clouds (``handarm/point_states``, ``handarm/joint_reactions``):
  sensor_msgs/PointCloud2, one point per item (a model point, a joint), every
  field FLOAT64, little endian, dense, height 1; item names, in cloud order,
  on the latched std_msgs/String topic ``<cloud topic>/names``, one per line.
"""
from __future__ import annotations

import array
import functools
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, overload

import numpy as np
import numpy.typing as npt

from .core.model import CONTROL_NAMES
from .errors import BadMessage

FLOAT64 = 8  # sensor_msgs/PointField.FLOAT64

# Messages are rclpy's or rosbags' classes, told apart by nothing but their attributes: Any.
Message = Any
Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class MessageClasses:
    """The message classes a builder makes, and how their array fields are filled:
    ``floats`` turns values into a float64[] field, ``blob`` bytes into a uint8[] one."""

    Time: Any
    Duration: Any
    Header: Any
    JointState: Any
    JointTrajectory: Any
    JointTrajectoryPoint: Any
    PointCloud2: Any
    PointField: Any
    String: Any
    floats: Callable[[Any], Any]
    blob: Callable[[bytes], Any]


# --------------------------------------------------------------------------- time


def stamp_to_ns(stamp: Message) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(C: MessageClasses, ns: int) -> Message:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return C.Time(sec=sec, nanosec=nsec)


def duration_to_s(d: Message) -> float:
    return float(d.sec) + float(d.nanosec) * 1e-9


# --------------------------------------------------------------------------- arrays


def darray(x: npt.ArrayLike) -> array.array[float]:
    """float64 array.array from anything array-like: the fast way into a
    message's float64[] field (rosidl checks a numpy array element by element)."""
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(x, dtype=np.float64).tobytes())
    return out


def _finite(values: np.ndarray, what: str, names: Sequence[str]) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        i = int(np.argmax(bad))
        raise BadMessage(f"{what} of {names[i]!r} is {float(values[i])}, not a finite number")


def name_order(names: Sequence[str], expected: Sequence[str] = CONTROL_NAMES, *,
               complete: bool = True) -> npt.NDArray[np.intp]:
    """Index into ``names`` of each ``expected`` name (-1 where absent if not ``complete``).

    Refuses unknown and duplicated names, and missing ones when ``complete``.
    """
    # A stream repeats one name list: its order is worked out once (the result is read-only).
    return _name_order(tuple(names), tuple(expected), complete)


@functools.lru_cache(maxsize=64)
def _name_order(names: tuple[str, ...], expected: tuple[str, ...], complete: bool) -> npt.NDArray[np.intp]:
    index = {n: i for i, n in enumerate(expected)}
    order = np.full(len(expected), -1, dtype=np.intp)
    for k, n in enumerate(names):
        i = index.get(n)
        if i is None:
            raise BadMessage(f"unknown joint name {n!r}")
        if order[i] >= 0:
            raise BadMessage(f"joint name {n!r} appears twice")
        order[i] = k
    if complete and (order < 0).any():
        missing = [expected[i] for i in np.flatnonzero(order < 0)]
        raise BadMessage(f"missing joint name{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
    order.setflags(write=False)
    return order


@overload
def _field(values: Sequence[float], n: int, what: str, names: Sequence[str], *,
           required: Literal[True]) -> Array: ...


@overload
def _field(values: Sequence[float], n: int, what: str, names: Sequence[str], *,
           required: bool) -> Array | None: ...


def _field(values: Sequence[float], n: int, what: str, names: Sequence[str], *, required: bool) -> Array | None:
    """A float64[] field as an array of n, or None when empty and optional."""
    if len(values) == 0:
        if required:
            raise BadMessage(f"{what} is empty, expected {n} values")
        return None
    if len(values) != n:
        raise BadMessage(f"{what} has {len(values)} values for {n} joint names")
    out = np.asarray(values, dtype=np.float64)
    if not np.isfinite(out).all():  # (not a sum: huge finite values would overflow it, with numpy's warning)
        _finite(out, what, names)
    return out


# --------------------------------------------------------------------------- set-points


def setpoint_msg(C: MessageClasses, stamp: Message, q: npt.ArrayLike, qd: npt.ArrayLike, qdd: npt.ArrayLike,
                 names: Sequence[str] = CONTROL_NAMES, frame_id: str = "") -> Message:
    """The one-point JointTrajectory of ``handarm/setpoint``."""
    pt = C.JointTrajectoryPoint(positions=C.floats(q), velocities=C.floats(qd), accelerations=C.floats(qdd),
                                effort=C.floats(()), time_from_start=C.Duration(sec=0, nanosec=0))
    return C.JointTrajectory(header=C.Header(stamp=stamp, frame_id=frame_id), joint_names=list(names),
                             points=[pt])


def read_setpoint(msg: Message, expected: Sequence[str] = CONTROL_NAMES) -> tuple[int, Array, Array, Array]:
    """(stamp_ns, q, qd, qdd), each (13,) in ``expected`` order, from a set-point.

    Velocities and accelerations may be empty (zero); positions may not.
    """
    if len(msg.points) != 1:
        raise BadMessage(f"a set-point has exactly one trajectory point, got {len(msg.points)}")
    names = list(msg.joint_names)
    order = name_order(names, expected)
    pt = msg.points[0]
    n = len(names)
    q = _field(pt.positions, n, "positions", names, required=True)
    qd = _field(pt.velocities, n, "velocities", names, required=False)
    qdd = _field(pt.accelerations, n, "accelerations", names, required=False)
    zeros = np.zeros(len(expected))
    return (stamp_to_ns(msg.header.stamp), q[order], zeros if qd is None else qd[order],
            zeros if qdd is None else qdd[order])


def read_goal(msg: Message, expected: Sequence[str] = CONTROL_NAMES,
              ) -> tuple[npt.NDArray[np.intp], Array, Array]:
    """(joints, times, positions) of a goal: a JointTrajectory of n points over
    any k of the ``expected`` names.

    ``joints`` (k,) the index into ``expected`` of each of ``joint_names``, in
    message order; ``times`` (n,) each point's time_from_start (s, unchecked:
    the caller's law decides what it accepts); ``positions`` (n, k). Velocities,
    accelerations and efforts may be empty or one finite value per name; they
    are checked, not returned (the goal's law fixes them).
    """
    names = list(msg.joint_names)
    if not names:
        raise BadMessage("the goal names no joint")
    if not msg.points:
        raise BadMessage("the goal has no point")
    order = name_order(names, expected, complete=False)
    joints = np.empty(len(names), dtype=np.intp)
    joints[order[order >= 0]] = np.flatnonzero(order >= 0)
    n, k = len(msg.points), len(names)
    times = np.empty(n)
    positions = np.empty((n, k))
    for i, pt in enumerate(msg.points):
        try:
            positions[i] = _field(pt.positions, k, "positions", names, required=True)
            for f in ("velocities", "accelerations", "effort"):
                _field(getattr(pt, f), k, f, names, required=False)
        except BadMessage as exc:
            raise BadMessage(f"point {i}: {exc}") from None
        times[i] = duration_to_s(pt.time_from_start)
    return joints, times, positions


# --------------------------------------------------------------------------- joint states


def joint_state_msg(C: MessageClasses, stamp: Message, names: Sequence[str], position: npt.ArrayLike | None = None,
                    velocity: npt.ArrayLike | None = None, effort: npt.ArrayLike | None = None,
                    frame_id: str = "") -> Message:
    """A JointState; a field given as None is left empty."""
    def f(x: npt.ArrayLike | None) -> Any:
        return C.floats(() if x is None else x)

    return C.JointState(header=C.Header(stamp=stamp, frame_id=frame_id), name=list(names), position=f(position),
                        velocity=f(velocity), effort=f(effort))


def read_joint_state(msg: Message, expected: Sequence[str] = CONTROL_NAMES,
                     fields: Iterable[str] = ("position",), *, complete: bool = True,
                     ) -> tuple[int, npt.NDArray[np.intp], dict[str, Array]]:
    """(stamp_ns, order, {field: (len(expected),) array}) from a JointState.

    ``fields`` must be present (one value per name). With ``complete=False``
    any subset of ``expected`` may be named; ``order`` (len(expected),) is then
    -1 for the absent ones and their values are NaN.
    """
    names = list(msg.name)
    order = name_order(names, expected, complete=complete)
    present = order >= 0
    out: dict[str, Array] = {}
    for f in fields:
        values = _field(getattr(msg, f), len(names), f, names, required=True)
        full = np.full(len(expected), np.nan)
        full[present] = values[order[present]]
        out[f] = full
    return stamp_to_ns(msg.header.stamp), order, out


# --------------------------------------------------------------------------- wrenches


def read_wrench(msg: Message, frames: Sequence[str]) -> tuple[Array, Array]:
    """(force (3,), torque (3,)) of a WrenchStamped, refused unless finite and given in one of ``frames``."""
    if msg.header.frame_id not in frames:
        raise BadMessage(f"frame_id {msg.header.frame_id!r} is not the global frame "
                         f"({' or '.join(repr(f) for f in frames)}); transform the wrench to it first")
    w = msg.wrench
    f = np.array([w.force.x, w.force.y, w.force.z])
    t = np.array([w.torque.x, w.torque.y, w.torque.z])
    for what, x in (("force", f), ("torque", t)):
        if not np.all(np.isfinite(x)):
            raise BadMessage(f"{what} {x.tolist()} is not finite")
    return f, t


# --------------------------------------------------------------------------- point clouds


def cloud_fields(C: MessageClasses, names: Sequence[str]) -> list[Message]:
    return [C.PointField(name=n, offset=8 * i, datatype=FLOAT64, count=1) for i, n in enumerate(names)]


def cloud_msg(C: MessageClasses, stamp: Message, frame_id: str, fields: Sequence[Message],
              data: npt.ArrayLike) -> Message:
    """PointCloud2 of (items, len(fields)) float64 values; ``fields`` from cloud_fields (built once)."""
    data = np.ascontiguousarray(data, dtype="<f8")
    n, k = data.shape
    if k != len(fields):
        raise ValueError(f"cloud data has {k} columns for {len(fields)} fields")
    return C.PointCloud2(header=C.Header(stamp=stamp, frame_id=frame_id), height=1, width=n, fields=list(fields),
                         is_bigendian=False, point_step=8 * k, row_step=8 * k * n, data=C.blob(data.tobytes()),
                         is_dense=True)


def names_msg(C: MessageClasses, names: Sequence[str]) -> Message:
    """The std_msgs/String of a cloud's ``<topic>/names``: one item name per line, cloud order."""
    return C.String(data="\n".join(names))


def point_state_rows(p: Array, v: Array, a: Array, out: Array | None = None) -> Array:
    """The (points, 9) rows of ``handarm/point_states``: x y z, vx vy vz, ax ay az (POINT_FIELDS)."""
    out = np.empty(p.shape[:-1] + (9,)) if out is None else out
    out[..., 0:3], out[..., 3:6], out[..., 6:9] = p, v, a
    return out


def reaction_rows(points: Array, force: Array, moment: Array, out: Array | None = None) -> Array:
    """The (joints, 9) rows of ``handarm/joint_reactions``: the joint's point, the force and the
    moment on its child body (REACTION_FIELDS), as core.stream.SampleDynamics fills its cloud."""
    return point_state_rows(points, force, moment, out)


def read_cloud(msg: Message) -> tuple[list[str], Array]:
    """(field names, (width, fields) float64 array) of a cloud written by cloud_msg."""
    names = [f.name for f in msg.fields]
    if any(f.datatype != FLOAT64 or f.offset != 8 * i for i, f in enumerate(msg.fields)):
        raise BadMessage("cloud fields are not consecutive FLOAT64 values")
    k = len(names)
    if msg.height != 1 or msg.point_step != 8 * k or len(msg.data) != 8 * k * msg.width:
        raise BadMessage("cloud layout does not match its fields")
    data = np.frombuffer(bytes(msg.data), dtype=">f8" if msg.is_bigendian else "<f8").reshape(msg.width, k)
    return names, data.astype(np.float64)


POINT_FIELDS = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
REACTION_FIELDS = ("x", "y", "z", "fx", "fy", "fz", "mx", "my", "mz")
