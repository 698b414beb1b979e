"""Message types on the file side: definitions, type hashes, QoS records.

No rclpy here. A type's definition comes, as rosbag2's
LocalMessageDefinitionSource finds it, from the installed interface files:
``share/<pkg>/msg/<Name>.msg`` (or ``.idl``) under each prefix of
``AMENT_PREFIX_PATH`` and of this Python environment (where the ROS wheels put
them), with its dependencies concatenated after lines of '='; its RIHS01 hash
from the ``.json`` type description beside it. A type with no installed file
falls back to rosbags' typestore of ROS 2 Jazzy, so a bag can be written, read
and decoded where ROS is not installed. Deserializing is for the tools that
need the values (export, plot, info); the recorder and the player move raw CDR
bytes only.
"""
from __future__ import annotations

import contextlib
import functools
import json
import os
import re
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.typesys import Stores, get_typestore

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

from .errors import BagError


@functools.lru_cache(maxsize=1)
def typestore() -> Typestore:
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


SEPARATOR = "=" * 80
PRIMITIVES = frozenset(["bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
                        "int32", "uint32", "int64", "uint64", "string", "wstring"])


def _prefixes() -> list[Path]:
    seen: set[str] = set()
    out: list[Path] = []
    for p in [*os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep), sys.prefix]:
        if p and p not in seen:
            seen.add(p)
            out.append(Path(p))
    return out


def _interface_file(msgtype: str, ext: str) -> Path | None:
    """share/<pkg>/msg/<Name>.<ext> of the first prefix that has it."""
    pkg, _, name = msgtype.partition("/msg/")
    if not pkg or not name:
        return None
    for prefix in _prefixes():
        f = prefix / "share" / pkg / "msg" / f"{name}.{ext}"
        if f.is_file():
            return f
    return None


def _msg_dependencies(pkg: str, text: str) -> list[str]:
    """The message types a .msg text uses, as pkg/msg/Name, in order of appearance."""
    deps: list[str] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        base = re.sub(r"\[.*\]$", "", line.split()[0]).split("<=", 1)[0]
        if base in PRIMITIVES:  # constants are primitive too
            continue
        if base == "Header":
            full = "std_msgs/msg/Header"
        elif "/" in base:
            p, _, n = base.rpartition("/")
            full = f"{p.split('/')[0]}/msg/{n}"
        else:
            full = f"{pkg}/msg/{base}"
        if full not in deps:
            deps.append(full)
    return deps


def _idl_includes(text: str) -> list[str]:
    """The message types an .idl text #includes, as pkg/msg/Name."""
    return [inc for inc in re.findall(r'#include\s+"([\w/]+)\.idl"', text)
            if inc.count("/") == 2 and inc.split("/")[1] == "msg"]


def _concatenated(msgtype: str, ext: str) -> str | None:
    """The .msg or .idl text of ``msgtype`` and of every type it uses, each
    dependency after a line of '=' and its ``MSG:`` / ``IDL:`` name, as rosbag2
    concatenates them; None where a file is missing."""
    parts: list[str] = []
    done: set[str] = set()
    todo = [msgtype]
    while todo:
        t = todo.pop(0)
        if t in done:
            continue
        done.add(t)
        f = _interface_file(t, ext)
        if f is None:
            return None
        text = f.read_text(encoding="utf-8")
        if ext == "idl":
            parts.append(f"{SEPARATOR}\nIDL: {t}\n{text}")
            deps = _idl_includes(text)
        else:
            parts.append(text if t == msgtype else f"{SEPARATOR}\nMSG: {t.replace('/msg/', '/')}\n{text}")
            deps = _msg_dependencies(t.split("/")[0], text)
        todo += [d for d in deps if d not in done]
    return "\n".join(p.rstrip("\n") for p in parts) + "\n"


def _installed_msgdef(msgtype: str) -> tuple[str, str] | None:
    """(definition, encoding) from the installed files (.msg first, else .idl), or None where a file is missing."""
    for ext, encoding in (("msg", "ros2msg"), ("idl", "ros2idl")):
        if _interface_file(msgtype, ext) is not None:
            text = _concatenated(msgtype, ext)
            return None if text is None else (text, encoding)
    return None


def _installed_hash(msgtype: str) -> str:
    f = _interface_file(msgtype, "json")
    if f is None:
        return ""
    try:
        for h in json.loads(f.read_text(encoding="utf-8")).get("type_hashes", []):
            if h.get("type_name") == msgtype:
                return str(h.get("hash_string", ""))
    except (OSError, ValueError, AttributeError):
        pass
    return ""


@functools.lru_cache(maxsize=256)
def type_info(msgtype: str) -> TypeInfo:
    """The definition of ``msgtype`` (e.g. ``sensor_msgs/msg/JointState``).

    From the installed interface files first, then rosbags' Jazzy typestore. A
    type found in neither gets an empty definition and encoding (the MCAP
    specification's schema for "no schema"): its messages are still recorded
    as raw bytes, only a reader without the type cannot decode them. A type
    found installed is taught to the typestore, so that its messages decode."""
    ts = typestore()
    try:
        found = _installed_msgdef(msgtype)
    except (OSError, UnicodeDecodeError):
        found = None
    if found is not None:
        text, encoding = found
        type_hash = _installed_hash(msgtype)
        if msgtype not in ts.types:
            with contextlib.suppress(Exception):  # recorded all the same; only decoding it here fails
                _register(text, msgtype, encoding)
        if not type_hash and msgtype in ts.types:
            type_hash = ts.hash_rihs01(msgtype)
        return TypeInfo(msgtype, text, type_hash, encoding)
    if msgtype not in ts.types:
        return TypeInfo(msgtype, "", "", "")
    text, _ = ts.generate_msgdef(msgtype, ros_version=2)
    return TypeInfo(msgtype, text, ts.hash_rihs01(msgtype))


def _register(definition: str, msgtype: str, encoding: str = "ros2msg") -> None:
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    ts = typestore()
    if encoding == "ros2idl":
        types: dict[str, Any] = {}
        for part in definition.split(SEPARATOR + "\nIDL: ")[1:]:
            types.update(get_types_from_idl(part.split("\n", 1)[1]))
        ts.register(types)
    else:
        ts.register(get_types_from_msg(definition, msgtype))


def register_definition(msgtype: str, definition: str, encoding: str = "ros2msg") -> None:
    """Teach the typestore a type found in a bag (its embedded ros2msg text), so
    that bags of custom types can be decoded."""
    ts = typestore()
    if msgtype in ts.types or not definition:
        return
    try:
        _register(definition, msgtype, encoding)
    except Exception as exc:  # noqa: BLE001 -- rosbags raises its own parse errors
        raise BagError(f"the definition of {msgtype} in the bag does not parse: {exc}") from None
    type_info.cache_clear()


def deserialize(data: bytes | bytearray | memoryview, msgtype: str) -> Any:
    """A rosbags message object (dataclass) of the CDR bytes ``data``."""
    try:
        return typestore().deserialize_cdr(bytes(data), msgtype)
    except KeyError:
        raise BagError(f"no definition of the type {msgtype}") from None
    except Exception as exc:  # noqa: BLE001
        raise BagError(f"a {msgtype} message does not decode: {exc}") from None


def serialize(msg: Any, msgtype: str | None = None) -> bytes:
    """CDR bytes of a rosbags message object."""
    return bytes(typestore().serialize_cdr(msg, msgtype or msg.__msgtype__))


def qos_records(profiles: Iterable[Qos | dict[str, Any]] | None) -> list[dict[str, Any]]:
    """Offered QoS profiles as rosbag2 Jazzy (metadata version 9) writes them:
    a list of dicts (history, depth, reliability, durability, deadline, lifespan,
    liveliness, liveliness_lease_duration, avoid_ros_namespace_conventions).

    ``profiles``: rosbags ``Qos`` objects or such dicts already."""
    out: list[dict[str, Any]] = []
    for p in profiles or ():
        out.append(dict(p) if isinstance(p, dict) else dict(dump_qos_v9([p])[0]))
    return out


def qos_objects(records: list[dict[str, Any]] | str | None) -> list[Qos]:
    """rosbags ``Qos`` objects of metadata records (version 8 YAML text or version 9 list)."""
    from rosbags.rosbag2.metadata import parse_qos

    if not records:
        return []
    try:
        # the records have QosDict's keys (qos_records makes them so); a malformed one raises, refused below
        return parse_qos(records)  # type: ignore[arg-type]
    except Exception as exc:  # noqa: BLE001
        raise BagError(f"offered_qos_profiles do not parse: {exc}") from None


def qos_record(*, history: str, depth: int, reliability: str, durability: str, deadline_ns: int,
               lifespan_ns: int, liveliness: str, lease_ns: int,
               avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """One offered QoS profile as metadata version 9 writes it (times as sec/nsec)."""
    def t(ns: int) -> dict[str, int]:
        s, n = divmod(int(ns), 1_000_000_000)
        return {"sec": s, "nsec": n}

    return {"history": history, "depth": int(depth), "reliability": reliability, "durability": durability,
            "deadline": t(deadline_ns), "lifespan": t(lifespan_ns), "liveliness": liveliness,
            "liveliness_lease_duration": t(lease_ns),
            "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions)}
