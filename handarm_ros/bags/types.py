"""Message types on the file side: definitions, type hashes, QoS records.

No rclpy here: the type definitions come from rosbags' typestore of ROS 2
Jazzy (the same ``.msg`` texts that rosbag2 embeds), so a bag can be written,
read and decoded where ROS is not installed. Deserializing is for the tools
that need the values (export, plot, info); the recorder and the player move
raw CDR bytes only.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore

from .errors import BagError


@functools.lru_cache(maxsize=1)
def typestore():
    """rosbags' typestore of the ROS 2 Jazzy messages (built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


@dataclass(frozen=True)
class TypeInfo:
    """One message type as a bag stores it: ``definition`` in rosbag2's
    concatenated ``ros2msg`` form (the type's .msg, then each dependency after a
    line of '='), ``hash`` its RIHS01 type description hash ('' if unknown)."""

    name: str
    definition: str
    hash: str
    encoding: str = "ros2msg"


@functools.lru_cache(maxsize=256)
def type_info(msgtype: str) -> TypeInfo:
    """The definition of ``msgtype`` (e.g. ``sensor_msgs/msg/JointState``).

    A type outside the Jazzy typestore gets an empty definition: its messages
    are still recorded (raw bytes), only a reader without the type cannot decode them."""
    ts = typestore()
    if msgtype not in ts.types:
        return TypeInfo(msgtype, "", "")
    text, _ = ts.generate_msgdef(msgtype, ros_version=2)
    return TypeInfo(msgtype, text, ts.hash_rihs01(msgtype))


def register_definition(msgtype: str, definition: str) -> None:
    """Teach the typestore a type found in a bag (its embedded ros2msg text), so
    that bags of custom types can be decoded."""
    from rosbags.typesys import get_types_from_msg

    ts = typestore()
    if msgtype in ts.types or not definition:
        return
    try:
        ts.register(get_types_from_msg(definition, msgtype))
    except Exception as exc:  # noqa: BLE001 -- rosbags raises its own parse errors
        raise BagError(f"the definition of {msgtype} in the bag does not parse: {exc}") from None
    type_info.cache_clear()


def deserialize(data, msgtype: str):
    """A rosbags message object (dataclass) of the CDR bytes ``data``."""
    try:
        return typestore().deserialize_cdr(bytes(data), msgtype)
    except KeyError:
        raise BagError(f"no definition of the type {msgtype}") from None
    except Exception as exc:  # noqa: BLE001
        raise BagError(f"a {msgtype} message does not decode: {exc}") from None


def serialize(msg, msgtype: str | None = None) -> bytes:
    """CDR bytes of a rosbags message object."""
    return bytes(typestore().serialize_cdr(msg, msgtype or msg.__msgtype__))


def qos_records(profiles) -> list[dict]:
    """Offered QoS profiles as rosbag2 Jazzy (metadata version 9) writes them:
    a list of dicts (history, depth, reliability, durability, deadline, lifespan,
    liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions).

    ``profiles``: rosbags ``Qos`` objects or such dicts already."""
    out = []
    for p in profiles or ():
        out.append(dict(p) if isinstance(p, dict) else dump_qos_v9([p])[0])
    return out


def qos_objects(records) -> list[Qos]:
    """rosbags ``Qos`` objects of metadata records (version 8 YAML text or version 9 list)."""
    from rosbags.rosbag2.metadata import parse_qos

    if not records:
        return []
    try:
        return parse_qos(records)
    except Exception as exc:  # noqa: BLE001
        raise BagError(f"offered_qos_profiles do not parse: {exc}") from None


def qos_record(*, history: str, depth: int, reliability: str, durability: str, deadline_ns: int,
               lifespan_ns: int, liveliness: str, lease_ns: int,
               avoid_ros_namespace_conventions: bool = False) -> dict:
    """One offered QoS profile as metadata version 9 writes it (times as sec/nsec)."""
    def t(ns):
        s, n = divmod(int(ns), 1_000_000_000)
        return {"sec": s, "nsec": n}

    return {"history": history, "depth": int(depth), "reliability": reliability, "durability": durability,
            "deadline": t(deadline_ns), "lifespan": t(lifespan_ns), "liveliness": liveliness,
            "liveliness_lease_duration": t(lease_ns),
            "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions)}
