"""One scalar signal out of a CSV table or a bag topic, for the vibration analysis (no rclpy).

A field path names a number inside a message: attribute names joined by dots, each optionally indexed,
``position[3]``, ``wrench.force.z``, ``points[0].positions[1]``. The same path reads a bag's deserialised
messages (rosbags) and a live rclpy message (the vibration_monitor node): both are attribute trees.
"""
from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .core.errors import SignalError
from .outputs import PathArg

MAX_SAMPLES = 5_000_000  # 40 MB of float64 per column: far above a 10 s record at 1 kHz
_STEP = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[-?\d+\])*)$")


def parse_field_path(path: str) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """``a.b[2].c`` -> (("a", ()), ("b", (2,)), ("c", ())); a SignalError names a malformed step."""
    if not isinstance(path, str) or not path.strip():
        raise SignalError("empty field path")
    steps = []
    for part in path.strip().split("."):
        m = _STEP.match(part)
        if not m:
            raise SignalError(f"field path {path!r}: {part!r} is not a name with optional [index]")
        steps.append((m.group(1), tuple(int(i) for i in re.findall(r"-?\d+", m.group(2)))))
    return tuple(steps)


def field_value(msg: Any, steps: Sequence[tuple[str, tuple[int, ...]]]) -> float:
    """The number at a parsed field path of a message; SignalError if missing or not a finite number."""
    obj = msg
    for name, idx in steps:
        try:
            obj = getattr(obj, name)
        except AttributeError:
            raise SignalError(f"the message has no field {name!r}") from None
        for i in idx:
            try:
                obj = obj[i]
            except (IndexError, TypeError, KeyError):
                n = len(obj) if hasattr(obj, "__len__") else "no"
                raise SignalError(f"{name}[{i}] is out of range ({n} elements)") from None
    try:
        x = float(obj)
    except (TypeError, ValueError):
        raise SignalError(f"the field is a {type(obj).__name__}, not a number") from None
    if not math.isfinite(x):
        raise SignalError("the field is not finite")
    return x


def read_csv_signal(path: PathArg, column: str | None = None) -> tuple[np.ndarray, np.ndarray, str]:
    """(t, x, column) from a CSV with a time column ``t`` (the project's tables); column default: the
    first other one. Other columns (text included) are not read. A SignalError names the file, the data
    row (1-based) and the column."""
    from .errors import TableError
    from .inputs import read_table

    role = "signal"
    chosen: list[str] = []

    def pick(names: list[str]) -> list[str]:
        if "t" not in names:
            raise TableError(f"{role} {path}: no time column 't' (columns: {', '.join(names[:8])})")
        others = [n for n in names if n != "t"]
        if column is None and not others:
            raise TableError(f"{role} {path}: no column besides 't'")
        name = others[0] if column is None else column
        if name not in names:
            raise TableError(f"{role} {path}: no column {name!r} (columns: {', '.join(names[:8])}"
                             f"{', ...' if len(names) > 8 else ''})")
        if name == "t":
            raise TableError(f"{role} {path}: --column t is the time, not a signal")
        chosen.append(name)
        return ["t", name]

    try:
        _, _, data = read_table(path, role, pick, max_rows=MAX_SAMPLES)
    except TableError as exc:
        raise SignalError(str(exc)) from None
    if data.shape[0] == 0:
        raise SignalError(f"{role} {path}: no data rows, only the header")
    return data[:, 0], data[:, 1], chosen[0]


def _stamp(msg: Any) -> float | None:
    h = getattr(msg, "header", None)
    st = getattr(h, "stamp", None)
    if st is None:
        return None
    return float(st.sec) + 1e-9 * float(st.nanosec)


def read_bag_signal(path: PathArg, topic: str, field: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, x) of a field of every message of a topic in a bag (rosbag2 sqlite3 or mcap, or ROS 1), time the
    header stamps when the messages have them (else the bag's receive times), in seconds."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    steps = parse_field_path(field)
    p = Path(path)
    if not p.exists():
        raise SignalError(f"{path}: no such bag")
    try:
        reader = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as exc:  # noqa: BLE001  (rosbags raises its own errors, and others, for a non-bag)
        raise SignalError(f"{path}: not a readable bag ({exc})") from None
    try:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            topics = sorted({c.topic for c in reader.connections})
            raise SignalError(f"{path}: no topic {topic!r} (topics: {', '.join(topics[:8])})")
        ts, xs = [], []
        for conn, t_rx, raw in reader.messages(connections=conns):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except KeyError:
                raise SignalError(f"{topic}: the bag has no definition of its type {conn.msgtype}: its messages "
                                  f"cannot be decoded") from None
            except Exception as exc:  # noqa: BLE001 -- rosbags' own decoding errors
                raise SignalError(f"{topic} ({conn.msgtype}): a message does not decode ({exc})") from None
            try:
                xs.append(field_value(msg, steps))
            except SignalError as exc:
                raise SignalError(f"{topic} ({conn.msgtype}), field {field!r}: {exc}") from None
            st = _stamp(msg)
            ts.append(st if st is not None and st > 0 else 1e-9 * t_rx)
            if len(xs) > MAX_SAMPLES:
                raise SignalError(f"{topic}: more than {MAX_SAMPLES:,} messages")
    finally:
        reader.close()
    if not xs:
        raise SignalError(f"{path}: topic {topic!r} has no messages")
    return np.asarray(ts), np.asarray(xs)
