"""metadata.yaml of a rosbag2 bag, as rosbag2 for ROS 2 Jazzy writes it (version 9).

Written by :class:`~handarm_ros.bags.writer.BagWriter` when a bag is opened, at
each split and when it is closed, so that a bag cut short by a crash is still a
rosbag2 folder whose files a reader finds; read back by
:func:`read_metadata`, which also takes the version 4-8 files of older rosbag2
releases (rosbags parses them).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..outputs import replacing
from .errors import CorruptBag, NotABag

VERSION = 9  # rosbag2 Jazzy
ROS_DISTRO = "jazzy"
METADATA = "metadata.yaml"


@dataclass
class TopicMeta:
    """One topic of a bag: ``qos`` the offered QoS records (see types.qos_records)."""

    name: str
    type: str
    serialization_format: str = "cdr"
    qos: list[dict[str, Any]] = field(default_factory=list)
    type_hash: str = ""
    count: int = 0


@dataclass
class FileMeta:
    path: str  # relative to the bag folder
    start_ns: int = 0
    duration_ns: int = 0
    count: int = 0


@dataclass
class BagMeta:
    storage: str  # 'mcap' or 'sqlite3'
    topics: list[TopicMeta]
    files: list[FileMeta]
    compression_format: str = ""
    compression_mode: str = ""
    custom_data: dict[str, str] | None = None
    ros_distro: str = ROS_DISTRO
    version: int = VERSION

    @property
    def count(self) -> int:
        return sum(f.count for f in self.files)

    @property
    def start_ns(self) -> int:
        starts = [f.start_ns for f in self.files if f.count]
        return min(starts) if starts else 0

    @property
    def end_ns(self) -> int:
        ends = [f.start_ns + f.duration_ns for f in self.files if f.count]
        return max(ends) if ends else 0


def metadata_dict(meta: BagMeta) -> dict[str, Any]:
    """The YAML document, key for key as rosbag2 Jazzy's metadata_io writes it."""
    return {"rosbag2_bagfile_information": {
        "version": meta.version,
        "storage_identifier": meta.storage,
        "duration": {"nanoseconds": max(0, meta.end_ns - meta.start_ns)},
        "starting_time": {"nanoseconds_since_epoch": meta.start_ns},
        "message_count": meta.count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": t.serialization_format,
                                "offered_qos_profiles": list(t.qos), "type_description_hash": t.type_hash},
             "message_count": t.count}
            for t in meta.topics],
        "compression_format": meta.compression_format,
        "compression_mode": meta.compression_mode,
        "relative_file_paths": [f.path for f in meta.files],
        "files": [{"path": f.path, "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                   "duration": {"nanoseconds": f.duration_ns}, "message_count": f.count} for f in meta.files],
        "custom_data": meta.custom_data or None,
        "ros_distro": meta.ros_distro,
    }}


class _NoAliases(yaml.SafeDumper):
    """rosbag2's yaml-cpp emitter writes each repeated value out in full: no anchors, no aliases."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def metadata_text(meta: BagMeta) -> str:
    return yaml.dump(metadata_dict(meta), Dumper=_NoAliases, sort_keys=False, default_flow_style=False)


def write_metadata(folder: Path, meta: BagMeta) -> None:
    """Write metadata.yaml atomically (a crash leaves the old one or the new one)."""
    folder = Path(folder)
    with replacing(folder / METADATA) as tmp:
        tmp.write_text(metadata_text(meta), encoding="utf-8")


def _get(d: Any, *keys: str, default: Any = None) -> Any:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def read_metadata(folder: Path) -> BagMeta:
    """The metadata.yaml of the bag ``folder``; NotABag or CorruptBag with one line."""
    folder = Path(folder)
    path = folder / METADATA
    if not folder.is_dir():
        raise NotABag(f"{folder} is not a bag: not a folder" if folder.exists() else f"{folder} does not exist")
    if not path.is_file():
        raise NotABag(f"{folder} is not a bag: it has no {METADATA}")
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        line = str(exc).splitlines()[0]
        raise CorruptBag(f"{path} is not valid YAML: {line}") from None
    info = _get(doc, "rosbag2_bagfile_information")
    if not isinstance(info, dict):
        raise CorruptBag(f"{path} has no rosbag2_bagfile_information")
    storage = info.get("storage_identifier")
    if storage not in ("mcap", "sqlite3"):
        raise CorruptBag(f"{path}: storage_identifier {storage!r} is neither mcap nor sqlite3")
    topics = []
    for item in info.get("topics_with_message_count") or []:
        tm = _get(item, "topic_metadata") or {}
        if "name" not in tm or "type" not in tm:
            raise CorruptBag(f"{path}: a topic without name or type")
        qos = tm.get("offered_qos_profiles") or []
        if isinstance(qos, str):  # versions <= 8 keep the list as YAML text
            qos = yaml.safe_load(qos) or []
        topics.append(TopicMeta(tm["name"], tm["type"], tm.get("serialization_format", "cdr"), qos,
                                tm.get("type_description_hash", ""), int(item.get("message_count", 0))))
    files = []
    for f in info.get("files") or []:
        files.append(FileMeta(str(f.get("path")), int(_get(f, "starting_time", "nanoseconds_since_epoch", default=0)),
                              int(_get(f, "duration", "nanoseconds", default=0)), int(f.get("message_count", 0))))
    if not files:  # versions < 5 list only the paths
        files = [FileMeta(str(p)) for p in info.get("relative_file_paths") or []]
    return BagMeta(storage, topics, files, info.get("compression_format") or "", info.get("compression_mode") or "",
                   info.get("custom_data"), info.get("ros_distro", ""), int(info.get("version", 0)))
