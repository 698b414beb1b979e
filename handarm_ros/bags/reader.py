"""Reading rosbag2 bags without ROS: MCAP and sqlite3, whole or cut short.

:func:`open_bag` takes a bag folder (with or without metadata.yaml) or one
``.mcap`` / ``.db3`` file. Messages come as :class:`Record` (topic, type,
receive time, raw CDR bytes), streamed file by file, so memory does not grow
with the bag. A complete MCAP file is read through its index in time order
(``mcap``'s seeking reader); one without its summary (the writer was killed)
is read record by record up to its last complete chunk, and the bag is then
marked :attr:`Bag.cut_short` with the reason. sqlite3 bags, and bags whose
files or messages rosbag2 compressed, are read by rosbags' reader.
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

from .errors import BagError, CorruptBag, NotABag, first_line
from .metadata import METADATA, BagMeta, FileMeta, TopicMeta, read_metadata
from .types import register_definition

MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"

if TYPE_CHECKING:
    from mcap.records import Channel, ChunkIndex, Schema
    from mcap.summary import Summary


@dataclass(frozen=True)
class Record:
    topic: str
    type: str
    t_ns: int  # receive (log) time
    data: bytes  # CDR


@dataclass
class TopicStats:
    meta: TopicMeta
    definition: str = ""
    count: int = 0
    first_ns: int | None = None
    last_ns: int | None = None


@dataclass
class Bag:
    """An opened bag. ``meta`` is its metadata (rebuilt from the files when
    metadata.yaml is missing); ``problems`` lists, one line each, what is not
    as a finished bag would be (a file cut short, a damaged chunk, a missing
    file): messages were lost; ``warnings`` what is readable but not decodable
    (a schema that does not parse)."""

    path: Path
    meta: BagMeta
    files: list[Path]
    has_metadata: bool = True
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    compressions: set[str] = field(default_factory=set)  # the MCAP chunk compressions seen
    _definitions: dict[str, str] = field(default_factory=dict)
    _scanned: dict[str, TopicStats] | None = None
    _no_summary: set[Path] = field(default_factory=set)  # files found without a readable summary at open

    @property
    def storage(self) -> str:
        return self.meta.storage

    @property
    def cut_short(self) -> bool:
        return bool(self.problems)

    @property
    def topic_types(self) -> dict[str, str]:
        return {t.name: t.type for t in self.meta.topics}

    def definition(self, msgtype: str) -> str:
        return self._definitions.get(msgtype, "")

    # ----------------------------------------------------------------- messages

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None) -> Iterator[Record]:
        """Every message (of ``topics``), file after file, each file in time order
        (a cut-short file in the order written), from ``start_ns`` on."""
        want = None if topics is None else set(topics)
        rosbags_path = self.storage == "sqlite3" or self.meta.compression_mode.lower() in ("file", "message")
        if rosbags_path:
            yield from self._rosbags_messages(want, start_ns)
            return
        for path in self.files:
            for rec in self._mcap_messages(path, want):
                if start_ns is None or rec.t_ns >= start_ns:
                    yield rec

    def scan(self) -> dict[str, TopicStats]:
        """Per-topic counts and first/last times by reading every message
        (what ``info`` reports when the metadata cannot be trusted)."""
        if self._scanned is None:
            stats = {t.name: TopicStats(t, self.definition(t.type)) for t in self.meta.topics}
            for rec in self.messages():
                s = stats.get(rec.topic)
                if s is None:
                    s = stats[rec.topic] = TopicStats(TopicMeta(rec.topic, rec.type))
                    self.meta.topics.append(s.meta)
                s.count += 1
                s.first_ns = rec.t_ns if s.first_ns is None else min(s.first_ns, rec.t_ns)
                s.last_ns = rec.t_ns if s.last_ns is None else max(s.last_ns, rec.t_ns)
            self._scanned = stats
        return self._scanned

    # ----------------------------------------------------------------- mcap

    def _mcap_messages(self, path: Path, want: set[str] | None) -> Iterator[Record]:
        from mcap.reader import SeekingReader

        try:
            fh = open(path, "rb")  # noqa: SIM115 -- the with below
        except OSError as exc:
            raise CorruptBag(f"cannot open {path}: {exc.strerror or exc}") from None
        with fh:
            summary = None
            try:
                summary = SeekingReader(fh, validate_crcs=True).get_summary()
            except Exception:  # noqa: BLE001 -- no footer or a damaged summary: read it as a stream
                summary = None
            if summary is not None and summary.chunk_indexes and path not in self._no_summary:
                self._learn(summary.schemas.values())
                yield from self._indexed_messages(fh, path, summary, want)
                return
            fh.seek(0)
            yield from self._stream_messages(fh, path, want)

    def _indexed_messages(self, fh: IO[bytes], path: Path, summary: Summary,
                          want: set[str] | None) -> Iterator[Record]:
        """The messages of a file with a summary, chunk by chunk through its chunk
        index, in log-time order (chunks that overlap in time are merged). A chunk
        that does not read (a bad CRC, a bad record) is skipped and its time range
        and message count named in :attr:`problems`; the chunks after it are read."""
        import heapq

        from mcap.data_stream import ReadDataStream
        from mcap.records import Chunk, Message
        from mcap.stream_reader import breakup_chunk

        channels, schemas = summary.channels, summary.schemas
        ids = None if want is None else {i for i, c in channels.items() if c.topic in want}
        chunks = sorted(summary.chunk_indexes, key=lambda c: (c.message_start_time, c.chunk_start_offset))
        pending: list[tuple[int, int, int, Record]] = []  # (log_time, chunk offset, index in chunk, Record)
        lost: list[str] = []
        n_lost = 0
        for ci in chunks:
            if ids is not None and ci.message_index_offsets and not ids & set(ci.message_index_offsets):
                continue
            while pending and pending[0][0] < ci.message_start_time:
                yield heapq.heappop(pending)[3]
            try:
                fh.seek(ci.chunk_start_offset + 1 + 8)
                records = breakup_chunk(Chunk.read(ReadDataStream(fh)), validate_crc=True)
            except Exception as exc:  # noqa: BLE001 -- a CRC mismatch, a bad length, a bad compressed frame
                n = _chunk_count(fh, ci)
                n_lost += n
                lost.append(f"{ci.message_start_time * 1e-9:.9f}-{ci.message_end_time * 1e-9:.9f} s"
                            f"{f' ({n} messages)' if n else ''}: {first_line(exc)}")
                continue
            for k, r in enumerate(records):
                if isinstance(r, Message) and (ids is None or r.channel_id in ids):
                    ch = channels.get(r.channel_id)
                    if ch is None:
                        continue
                    sc = schemas.get(ch.schema_id)
                    heapq.heappush(pending, (r.log_time, ci.chunk_start_offset, k,
                                             Record(ch.topic, sc.name if sc else "", r.log_time, r.data)))
        while pending:
            yield heapq.heappop(pending)[3]
        if lost:
            self._note_cut(path, f"{path.name} has {len(lost)} damaged chunk{'s' if len(lost) > 1 else ''}, "
                                 f"skipped: {n_lost or 'their'} messages lost, at " + "; ".join(lost[:5])
                                 + (f"; and {len(lost) - 5} more" if len(lost) > 5 else ""))

    def _stream_messages(self, fh: IO[bytes], path: Path, want: set[str] | None) -> Iterator[Record]:
        from mcap.records import Channel, Footer, Message, Schema
        from mcap.stream_reader import StreamReader

        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        complete = False
        try:
            for r in StreamReader(fh, validate_crcs=True).records:
                if isinstance(r, Schema):
                    schemas[r.id] = r
                    self._learn([r])
                elif isinstance(r, Channel):
                    channels[r.id] = r
                elif isinstance(r, Message):
                    ch = channels.get(r.channel_id)
                    if ch is None:
                        continue
                    if want is None or ch.topic in want:
                        sc = schemas.get(ch.schema_id)
                        yield Record(ch.topic, sc.name if sc else "", r.log_time, r.data)
                elif isinstance(r, Footer):
                    complete = True
        except Exception as exc:  # noqa: BLE001 -- EndOfFile, a CRC mismatch, a bad record: the file stops here
            self._note_cut(path, f"{path.name} is cut short ({first_line(exc)}): read up to its last complete chunk")
            return
        if not complete:
            self._note_cut(path, f"{path.name} has no footer: read up to its last complete chunk")

    def _note_cut(self, path: Path, text: str) -> None:
        """One line per damaged file: a later, more precise reason replaces the first."""
        prefix = f"{path.name} "
        for i, p in enumerate(self.problems):
            if p.startswith(prefix):
                self.problems[i] = text
                return
        self.problems.append(text)

    def _learn(self, schemas: Iterable[Schema]) -> None:
        for s in schemas:
            if s.name and s.name not in self._definitions:
                text = s.data.decode("utf-8", "replace")
                self._definitions[s.name] = text
                if s.encoding in ("ros2msg", "ros2idl"):
                    try:
                        register_definition(s.name, text, s.encoding)
                    except BagError as exc:
                        self.warnings.append(f"{exc}: its messages are read as bytes, not decoded")

    # ----------------------------------------------------------------- rosbags

    def _rosbags_messages(self, want: set[str] | None, start_ns: int | None) -> Iterator[Record]:
        from rosbags.rosbag2 import Reader

        try:
            with Reader(self.path) as reader:
                conns = [c for c in reader.connections if want is None or c.topic in want]
                for c in reader.connections:
                    if c.msgdef and c.msgdef.data:
                        self._definitions.setdefault(c.msgtype, c.msgdef.data)
                for conn, t_ns, data in reader.messages(connections=conns, start=start_ns):
                    yield Record(conn.topic, conn.msgtype, t_ns, bytes(data))
        except BagError:
            raise
        except Exception as exc:  # noqa: BLE001 -- rosbags' ReaderError, sqlite3.DatabaseError, ...
            raise CorruptBag(f"{self.path}: {first_line(exc)}") from None


def _chunk_count(fh: IO[bytes], ci: ChunkIndex) -> int:
    """How many messages a chunk held, from its message indexes (0 if they do not read)."""
    try:
        fh.seek(ci.chunk_start_offset + ci.chunk_length)
        data = fh.read(ci.message_index_length)
        n, pos = 0, 0
        while pos + 9 <= len(data):
            length = int.from_bytes(data[pos + 1:pos + 9], "little")
            body = data[pos + 9:pos + 9 + length]
            n += max(0, (len(body) - 2 - 4) // 16)  # channel id u16, then a u32-prefixed array of (u64, u64)
            pos += 9 + length
        return n
    except (OSError, ValueError):
        return 0


def _magic(path: Path) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(16)
    except OSError:
        return b""


def open_bag(path: str | Path) -> Bag:
    """Open a bag folder or a single .mcap / .db3 file (NotABag, CorruptBag: one line)."""
    path = Path(path)
    if not path.exists():
        raise NotABag(f"{path} does not exist")
    if path.is_file():
        head = _magic(path)
        if head.startswith(MCAP_MAGIC):
            meta = BagMeta("mcap", [], [FileMeta(path.name)])
            bag = Bag(path.parent, meta, [path], has_metadata=False)
            _topics_from_mcap(bag)
            return bag
        if head.startswith(SQLITE_MAGIC):
            raise NotABag(f"{path} is a sqlite3 file: open its bag folder (with metadata.yaml)")
        raise NotABag(f"{path} is not a bag: neither a folder nor an MCAP file")
    if (path / METADATA).is_file():
        meta = read_metadata(path)
        files = [path / f.path for f in meta.files]
        bag = Bag(path, meta, files)
        missing = [f for f in files if not f.is_file()]
        # A compressed file's path names the decompressed one in some rosbag2 versions.
        missing = [f for f in missing if not f.with_name(f.name + ".zstd").is_file()]
        if missing:
            bag.problems.append(f"{', '.join(f.name for f in missing)} listed in metadata.yaml "
                                f"but missing")
            bag.files = [f for f in files if f not in missing]
        if meta.storage == "sqlite3":
            for f in bag.files:
                hot = [p.name for p in (f.with_name(f.name + "-wal"), f.with_name(f.name + "-journal"))
                       if p.is_file() and p.stat().st_size]
                if hot:
                    bag.problems.append(f"{f.name} was not closed (its writer was killed?): {', '.join(hot)} "
                                        f"holds its last writes; `handarm reindex {path}` takes them in")
        if meta.storage == "mcap" and meta.compression_mode == "":
            _topics_from_mcap(bag)
        return bag
    mcaps = sorted(path.glob("*.mcap"), key=split_order)
    if mcaps:  # a folder whose metadata.yaml was lost: the MCAP files carry everything
        bag = Bag(path, BagMeta("mcap", [], [FileMeta(p.name) for p in mcaps]), mcaps, has_metadata=False)
        bag.problems.append(f"no {METADATA}: topics and counts read from the files")
        _topics_from_mcap(bag)
        return bag
    if any(path.glob("*.db3")):
        raise NotABag(f"{path} has a .db3 file but no {METADATA}")
    raise NotABag(f"{path} is not a bag: no {METADATA} and no .mcap or .db3 file")


def split_order(p: Path) -> tuple[int, str]:
    """Sort key of a bag's split files: ``<bag>_<index>.mcap`` by index (a name without one first)."""
    stem = p.stem.rsplit("_", 1)
    return (int(stem[1]) if len(stem) == 2 and stem[1].isdigit() else -1, p.name)


def _topics_from_mcap(bag: Bag) -> None:
    """Topics (and their QoS, hash and definitions) from each file's summary,
    or, where a file has none, from its records up to where it stops."""
    import yaml
    from mcap.reader import SeekingReader
    from mcap.records import Channel, Schema
    from mcap.stream_reader import StreamReader

    known = {t.name: t for t in bag.meta.topics}
    for path in bag.files:
        schemas: dict[int, Schema] = {}
        channels: list[Channel] = []
        try:
            with open(path, "rb") as fh:
                head = fh.read(8)
                if head != MCAP_MAGIC:
                    raise CorruptBag(f"{path} is not an MCAP file" if head else f"{path} is empty")
                fh.seek(0)
                summary = None
                try:
                    summary = SeekingReader(fh).get_summary()
                except Exception:  # noqa: BLE001
                    summary = None
                if summary is not None:
                    schemas, channels = dict(summary.schemas), list(summary.channels.values())
                    bag.compressions.update(c.compression for c in summary.chunk_indexes)
                else:
                    fh.seek(0)
                    try:
                        for r in StreamReader(fh).records:
                            if isinstance(r, Schema):
                                schemas[r.id] = r
                            elif isinstance(r, Channel):
                                channels.append(r)
                    except Exception:  # noqa: BLE001, S110 -- what follows the damage is not read
                        pass
                    bag._no_summary.add(path)
                    bag._note_cut(path, f"{path.name} has no summary (the writer did not finish): "
                                        f"read up to its last complete chunk")
        except OSError as exc:
            raise CorruptBag(f"cannot read {path}: {exc.strerror or exc}") from None
        bag._learn(schemas.values())
        for ch in channels:
            if ch.topic in known:
                continue
            sc = schemas.get(ch.schema_id)
            qos_text = ch.metadata.get("offered_qos_profiles", "")
            try:
                qos = yaml.safe_load(qos_text) or [] if qos_text else []
            except yaml.YAMLError:
                qos = []
            t = TopicMeta(ch.topic, sc.name if sc else "", ch.message_encoding, qos if isinstance(qos, list) else [],
                          ch.metadata.get("topic_type_hash", ""))
            known[ch.topic] = t
            bag.meta.topics.append(t)
