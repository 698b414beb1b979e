"""Writing rosbag2 bags without ROS: MCAP (default) or sqlite3.

:class:`BagWriter` takes raw CDR bytes (the recorder's subscriptions give them
as they came off the wire) or, through :meth:`BagWriter.write_message`, rosbags
message objects. An MCAP bag is written with the ``mcap`` package: each
topic's ``ros2msg`` definition is embedded as its schema, its offered QoS and
type hash are on its channel as rosbag2_storage_mcap puts them, messages go
into chunks (``chunk_size``, optionally zstd or lz4 compressed) that are
written out whole, so a process killed mid-run leaves a file readable up to
its last complete chunk. ``split_size`` (bytes of the file on disk) /
``split_duration`` start a new file (``<bag>_1.mcap``, ...) as ``ros2 bag
record --max-bag-size/--max-bag-duration`` does. A sqlite3 bag is written by
rosbags' writer (one file, optional zstd per message) in write-ahead-log mode,
committed and checkpointed at every :meth:`BagWriter.flush`: a killed process
loses only what came after the last flush, and the database file holds every
flushed message even for readers that ignore the log. metadata.yaml
(:mod:`.metadata`) is written at open, at each split and at close.
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING, Any

import yaml

from .errors import BagError, BagExists
from .metadata import BagMeta, FileMeta, TopicMeta, metadata_text, write_metadata
from .types import qos_objects, qos_records, serialize, type_info

STORAGES = ("mcap", "sqlite3")
COMPRESSIONS = ("none", "zstd", "lz4")
CHUNK_SIZE = 1 << 20  # rosbag2_storage_mcap's default chunk size

if TYPE_CHECKING:
    import sqlite3
    from collections.abc import Iterable

    import mcap.writer
    import rosbags.rosbag2
    from rosbags.interfaces import Connection, Qos


@dataclass
class _Topic:
    meta: TopicMeta
    definition: str
    encoding: str
    channel: int = -1  # mcap channel id on the file being written
    connection: Connection | None = None  # rosbags Connection (sqlite3)


class BagWriter:
    """A rosbag2 bag being written into the new folder ``path``.

    ``add_topic`` once per topic, then ``write(topic_id, t_ns, data)``; ``close``
    finishes the files and metadata.yaml (a context manager closes on success
    and :meth:`abort` deletes the bag on an exception)."""

    def __init__(self, path: str | Path, *, storage: str = "mcap", compression: str = "none", split_size: int = 0,
                 split_duration_ns: int = 0, chunk_size: int = CHUNK_SIZE,
                 custom_data: dict[str, str] | None = None) -> None:
        self.path = Path(path)
        if storage not in STORAGES:
            raise BagError(f"storage {storage!r} is not one of {', '.join(STORAGES)}")
        if compression not in COMPRESSIONS or (storage == "sqlite3" and compression == "lz4"):
            ok = ("none", "zstd") if storage == "sqlite3" else COMPRESSIONS
            raise BagError(f"compression {compression!r} is not one of {', '.join(ok)} for {storage}")
        if storage == "sqlite3" and (split_size or split_duration_ns):
            raise BagError("splitting by size or duration needs the mcap storage")
        if split_size < 0 or split_duration_ns < 0 or chunk_size <= 0:
            raise BagError("split sizes and durations are >= 0, the chunk size > 0")
        if self.path.exists():
            raise BagExists(f"{self.path} exists already: a recording never overwrites")
        self.storage, self.compression = storage, compression
        self.split_size, self.split_duration_ns, self.chunk_size = int(split_size), int(split_duration_ns), chunk_size
        self.topics: list[_Topic] = []
        self._by_name: dict[str, int] = {}
        mode = "" if storage == "mcap" or compression == "none" else "MESSAGE"  # Jazzy's spelling
        self.meta = BagMeta(storage, [], [], compression_format="" if mode == "" else compression,
                            compression_mode=mode, custom_data=dict(custom_data or {}) or None)
        self._file: FileMeta  # of the file being written: set by _open_mcap / _open_sqlite
        self._mcap: mcap.writer.Writer | None = None  # from open to close of an mcap file
        self._stream: IO[bytes] | None = None  # that file
        self._schemas: dict[str, int] = {}  # its schema ids by type
        self._bytes = 0  # bytes handed to the current file
        self._rb: rosbags.rosbag2.Writer | None = None  # rosbags writer (sqlite3)
        self.closed = False
        try:
            if storage == "mcap":
                self.path.mkdir(parents=True)
                self._open_mcap()
            else:
                self._open_sqlite()
        except OSError as exc:
            raise BagError(f"cannot create the bag {self.path}: {exc.strerror or exc}") from None

    # ----------------------------------------------------------------- topics

    def add_topic(self, name: str, msgtype: str, qos: Iterable[Qos | dict[str, Any]] = (),
                  definition: str | None = None, type_hash: str | None = None, encoding: str = "ros2msg") -> int:
        """Register a topic; returns its id for :meth:`write`. ``qos``: offered
        profiles (dict records or rosbags Qos); ``definition`` defaults to the
        Jazzy typestore's."""
        if name in self._by_name:
            tid = self._by_name[name]
            if self.topics[tid].meta.type != msgtype:
                raise BagError(f"topic {name} is already recorded as {self.topics[tid].meta.type}, not {msgtype}")
            return tid
        info = type_info(msgtype)
        if self.storage == "sqlite3" and not (definition or info.definition):
            raise BagError(f"type {msgtype} of {name} has no installed definition: the sqlite3 storage "
                           f"needs one (record it in mcap)")
        t = _Topic(TopicMeta(name, msgtype, "cdr", qos_records(qos), info.hash if type_hash is None else type_hash),
                   info.definition if definition is None else definition, encoding if definition else info.encoding)
        self.topics.append(t)
        self.meta.topics.append(t.meta)
        self._by_name[name] = len(self.topics) - 1
        self._register(t)
        write_metadata(self.path, self.meta)
        return len(self.topics) - 1

    def topic_id(self, name: str) -> int:
        return self._by_name[name]

    # ----------------------------------------------------------------- messages

    def write(self, topic_id: int, t_ns: int, data: bytes | bytearray | memoryview,
              publish_ns: int | None = None) -> None:
        """One message: raw CDR ``data`` (bytes-like) received at ``t_ns``."""
        if self.closed:
            raise BagError(f"the bag {self.path} is closed")
        t = self.topics[topic_id]
        f = self._file
        if f.count and ((self.split_size and self._bytes >= self.split_size)
                        or (self.split_duration_ns and t_ns - f.start_ns >= self.split_duration_ns)):
            self._split()
            f = self._file
        if self._mcap is not None:
            self._mcap.add_message(t.channel, int(t_ns), bytes(data), int(t_ns if publish_ns is None else publish_ns))
        else:
            assert t.connection is not None  # added by _register
            self._sqlite_writer().write(t.connection, int(t_ns), bytes(data))
        if self._stream is not None:
            # on file bytes, as rosbag2's get_bagfile_size: what the finished chunks occupy on disk
            self._bytes = self._stream.tell()
        if f.count == 0 or t_ns < f.start_ns:
            end = f.start_ns + f.duration_ns if f.count else t_ns
            f.start_ns = int(t_ns)
            f.duration_ns = max(0, end - f.start_ns)
        else:
            f.duration_ns = max(f.duration_ns, int(t_ns) - f.start_ns)
        f.count += 1
        t.meta.count += 1

    def write_message(self, topic_id: int, t_ns: int, msg: Any) -> None:
        """A rosbags message object, serialized here (the file-side tools)."""
        self.write(topic_id, t_ns, serialize(msg, self.topics[topic_id].meta.type))

    def flush(self) -> None:
        """Write out the chunk in progress (a later crash loses nothing before this)."""
        if self._mcap is not None:
            self._mcap.flush()
            assert self._stream is not None  # open with _mcap
            self._stream.flush()
        elif self._rb is not None and self._rb.storage is not None:
            conn = self._sqlite_conn()
            conn.commit()
            conn.execute("PRAGMA wal_checkpoint(PASSIVE)")

    def split(self) -> str:
        """Finish the current file and go on in a new one (MCAP only); returns its name."""
        if self.closed:
            raise BagError(f"the bag {self.path} is closed")
        if self._mcap is None:
            raise BagError("splitting needs the mcap storage")
        self._split()
        return self._file.path

    # ----------------------------------------------------------------- close

    def close(self) -> Path:
        """Finish the files and metadata.yaml; returns the bag folder."""
        if self.closed:
            return self.path
        self.closed = True
        try:
            if self._mcap is not None:
                self._finish_mcap()
            else:
                conn = self._sqlite_conn()
                conn.commit()
                conn.execute("PRAGMA journal_mode=DELETE")  # a finished file is one file, as rosbag2 leaves it
                self._sqlite_writer().close()
            write_metadata(self.path, self.meta)
        except OSError as exc:
            raise BagError(f"cannot finish the bag {self.path}: {exc.strerror or exc}") from None
        return self.path

    def abort(self) -> None:
        """Drop the bag: no partial folder is left (for runs that failed)."""
        self.closed = True
        for closer in (getattr(self._stream, "close", None), getattr(self._rb, "abort", None)):
            try:
                if closer:
                    closer()
            except Exception:  # noqa: BLE001, S110 -- the folder is removed next anyway
                pass
        shutil.rmtree(self.path, ignore_errors=True)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # ----------------------------------------------------------------- storage

    def _open_mcap(self) -> None:
        from mcap.writer import CompressionType, Writer

        name = f"{self.path.name}_{len(self.meta.files)}.mcap"
        self._file = FileMeta(name)
        self.meta.files.append(self._file)
        # A chunk is one large write, which BufferedWriter hands to the OS at once:
        # a killed process leaves every finished chunk in the file.
        self._stream = open(self.path / name, "xb")  # noqa: SIM115 -- closed by _finish_mcap
        self._mcap = Writer(self._stream, chunk_size=self.chunk_size,
                            compression={"none": CompressionType.NONE, "zstd": CompressionType.ZSTD,
                                         "lz4": CompressionType.LZ4}[self.compression])
        self._mcap.start(profile="ros2", library="handarm_ros bags (mcap, rosbag2 layout)")
        self._schemas = {}
        self._bytes = 0
        for t in self.topics:
            self._register(t)
        write_metadata(self.path, self.meta)

    def _register(self, t: _Topic) -> None:
        if self._mcap is not None:
            sid = self._schemas.get(t.meta.type)
            if sid is None:
                sid = self._mcap.register_schema(t.meta.type, t.encoding, t.definition.encode())
                self._schemas[t.meta.type] = sid
            qos_text = yaml.safe_dump(t.meta.qos, sort_keys=False) if t.meta.qos else ""
            t.channel = self._mcap.register_channel(t.meta.name, "cdr", sid, {
                "offered_qos_profiles": qos_text, "topic_type_hash": t.meta.type_hash})
        else:
            t.connection = self._sqlite_writer().add_connection(t.meta.name, t.meta.type, msgdef=t.definition,
                                                rihs01=t.meta.type_hash or "RIHS01_" + "0" * 64,
                                                offered_qos_profiles=qos_objects(t.meta.qos))

    def _finish_mcap(self) -> None:
        assert self._mcap is not None and self._stream is not None  # called on an open mcap file only
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": metadata_text(self.meta)})
        self._mcap.finish()
        self._stream.close()
        self._mcap = None

    def _split(self) -> None:
        self._finish_mcap()
        self._open_mcap()

    def _open_sqlite(self) -> None:
        from rosbags.rosbag2 import Writer
        from rosbags.rosbag2.enums import (
            CompressionFormat,
            CompressionMode,
            StoragePlugin,
        )

        self._rb = rb = Writer(self.path, version=9, storage_plugin=StoragePlugin.SQLITE3)
        if self.compression == "zstd":
            rb.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
        rb.open()
        conn = self._sqlite_conn()
        conn.commit()
        conn.execute("PRAGMA journal_mode=WAL")
        self._file = FileMeta(f"{self.path.name}.db3")
        self.meta.files.append(self._file)
        write_metadata(self.path, self.meta)

    def _sqlite_writer(self) -> rosbags.rosbag2.Writer:
        assert self._rb is not None, "a sqlite3 bag has its rosbags writer from open to close"
        return self._rb

    def _sqlite_conn(self) -> sqlite3.Connection:
        """The database connection of rosbags' sqlite3 storage (committed and checkpointed here)."""
        from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

        storage = self._sqlite_writer().storage
        assert isinstance(storage, Sqlite3Writer), "the sqlite3 storage is open from open to close"
        return storage.conn
