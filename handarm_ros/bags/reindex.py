"""``handarm reindex``: make a bag whose recorder was killed whole again, as ``ros2 bag reindex`` does.

An MCAP file without its summary and footer (or with a summary that does not
read) is written anew beside itself, record for record, up to where the old
one stops: its schemas, channels (with their QoS and type hash metadata) and
every message of every chunk that reads, in new chunks of the same
compression, then the summary, the chunk and message indexes, the statistics
and the footer; a chunk that does not read is skipped and named. The new file
replaces the old one only once it is complete (a crash or an error leaves the
old one as it was). A sqlite3 file is opened read-write, which makes SQLite
roll back a hot journal or replay its write-ahead log, is checkpointed into
the database file and switched back to a rollback journal, and its integrity
is checked. metadata.yaml is then written from what the files hold: topics,
per-topic and per-file counts, start times and durations.
"""
from __future__ import annotations

import os
import sqlite3
import struct
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from .errors import CorruptBag, NotABag, first_line
from .metadata import METADATA, BagMeta, FileMeta, TopicMeta, metadata_text, read_metadata, write_metadata
from .reader import MCAP_MAGIC, split_order

if TYPE_CHECKING:
    from mcap.records import McapRecord
    from mcap.writer import Writer

Progress = Callable[[str], None]


def reindex(path: str | Path, progress: Progress | None = None) -> tuple[BagMeta, list[str]]:
    """Repair the bag folder ``path`` in place; returns its new metadata and one
    line per file that was rebuilt or lost data (NotABag, CorruptBag: one line)."""
    path = Path(path)
    if not path.is_dir():
        raise NotABag(f"{path} is not a bag folder" if path.exists() else f"{path} does not exist")
    old = None
    if (path / METADATA).is_file():
        try:
            old = read_metadata(path)
        except CorruptBag:
            old = None  # rewritten from the files below
    mcaps = sorted(path.glob("*.mcap"), key=split_order)
    db3s = sorted(path.glob("*.db3"))
    storage = old.storage if old is not None else ("mcap" if mcaps else "sqlite3" if db3s else "")
    if storage == "mcap" and mcaps:
        return _reindex_mcap(path, mcaps, old, progress)
    if storage == "sqlite3" and db3s:
        return _reindex_sqlite(path, db3s[0], old, progress)
    raise NotABag(f"{path} is not a bag: no .mcap or .db3 file to reindex")


# --------------------------------------------------------------------- mcap

def _summary_ok(f: Path) -> bool:
    from mcap.reader import SeekingReader

    try:
        with open(f, "rb") as fh:
            summary = SeekingReader(fh, validate_crcs=True).get_summary()
        return summary is not None and summary.statistics is not None
    except Exception:  # noqa: BLE001 -- no footer, a bad summary: rebuilt
        return False


def _reindex_mcap(folder: Path, files: list[Path], old: BagMeta | None,
                  progress: Progress | None) -> tuple[BagMeta, list[str]]:
    from mcap.reader import SeekingReader

    notes: list[str] = []
    topics: dict[str, TopicMeta] = {}
    metas: list[FileMeta] = []
    old_topics = {t.name: t for t in old.topics} if old is not None else {}
    custom = old.custom_data if old is not None else None
    for f in files:
        if progress is not None:
            progress(f.name)
        if f.stat().st_size < len(MCAP_MAGIC) or f.read_bytes()[:8] != MCAP_MAGIC:
            raise CorruptBag(f"{f} is not an MCAP file: nothing to reindex in it")
        if not _summary_ok(f):
            lost = _rebuild_mcap(f)
            notes.append(f"{f.name}: summary and footer rebuilt" + (f"; {lost}" if lost else ""))
        fm = FileMeta(f.name)
        with open(f, "rb") as fh:
            reader = SeekingReader(fh, validate_crcs=True)
            summary = reader.get_summary()
            # _summary_ok held or the file was just rebuilt with its summary and statistics
            assert summary is not None and summary.statistics is not None
            for ch in summary.channels.values():
                if ch.topic not in topics:
                    sc = summary.schemas.get(ch.schema_id)
                    qos = _qos(ch.metadata.get("offered_qos_profiles", ""))
                    prior = old_topics.get(ch.topic)
                    topics[ch.topic] = TopicMeta(ch.topic, sc.name if sc else (prior.type if prior else ""),
                                                 ch.message_encoding or "cdr", qos or (prior.qos if prior else []),
                                                 ch.metadata.get("topic_type_hash", "")
                                                 or (prior.type_hash if prior else ""))
            st = summary.statistics
            for cid, n in st.channel_message_counts.items():
                topics[summary.channels[cid].topic].count += n
            fm.count = st.message_count
            if st.message_count:
                fm.start_ns, fm.duration_ns = st.message_start_time, st.message_end_time - st.message_start_time
        metas.append(fm)
    meta = BagMeta("mcap", list(topics.values()), metas, custom_data=custom)
    write_metadata(folder, meta)
    return meta, notes


def _qos(text: str | None) -> list[dict[str, Any]]:
    try:
        q = yaml.safe_load(text) if text else []
    except yaml.YAMLError:
        return []
    return q if isinstance(q, list) else []


def _rebuild_mcap(f: Path) -> str:
    """Write ``f`` anew from its records; returns what was lost ('' if nothing)."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Chunk, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk
    from mcap.writer import CompressionType, Writer

    tmp = f.with_name(f".{f.name}.reindex.{os.getpid()}.tmp")
    lost_chunks, stopped = 0, ""
    try:
        with open(f, "rb") as src, open(tmp, "xb") as dst:
            writer = None
            schema_ids: dict[int, int] = {}
            channel_ids: dict[int, int] = {}
            pending_channels: dict[int, Channel] = {}
            metadata: list[Metadata] = []

            def start(compression: str) -> Writer:
                w = Writer(dst, compression={"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}.get(
                    compression, CompressionType.NONE))
                w.start(profile="ros2", library="handarm_ros bags (mcap, rosbag2 layout; reindexed)")
                return w

            def handle(r: McapRecord, w: Writer) -> None:
                if isinstance(r, Schema):
                    if r.id not in schema_ids:
                        schema_ids[r.id] = w.register_schema(r.name, r.encoding, r.data)
                elif isinstance(r, Channel):
                    if r.id not in channel_ids:
                        if r.schema_id and r.schema_id not in schema_ids:
                            pending_channels[r.id] = r
                            return
                        channel_ids[r.id] = w.register_channel(r.topic, r.message_encoding,
                                                               schema_ids.get(r.schema_id, 0), dict(r.metadata))
                elif isinstance(r, Message):
                    cid = channel_ids.get(r.channel_id)
                    if cid is not None:
                        w.add_message(cid, r.log_time, r.data, r.publish_time, r.sequence)

            records = StreamReader(src, emit_chunks=True).records  # each chunk's CRC: breakup_chunk
            pending: list[McapRecord] = []  # records before the first chunk tells the compression
            try:
                for r in records:
                    if isinstance(r, Chunk):
                        if writer is None:
                            writer = start(r.compression)
                            for p in pending:
                                handle(p, writer)
                        try:
                            inner = breakup_chunk(r, validate_crc=True)
                        except Exception:  # noqa: BLE001 -- a chunk whose data is damaged: the next one may read
                            lost_chunks += 1
                            continue
                        for x in inner:
                            handle(x, writer)
                    elif isinstance(r, (Schema, Channel, Message)):
                        if writer is None:
                            pending.append(r)
                        else:
                            handle(r, writer)
                    elif isinstance(r, Metadata):
                        metadata.append(r)
            except (EndOfFile, struct.error):
                pass  # the file ends inside a record: where the killed writer stopped
            except Exception as exc:  # noqa: BLE001 -- a record that does not read: nothing after it is reachable
                stopped = first_line(exc)
            if writer is None:
                writer = start("")
                for p in pending:
                    handle(p, writer)
            for ch in pending_channels.values():
                if ch.id not in channel_ids:
                    channel_ids[ch.id] = writer.register_channel(ch.topic, ch.message_encoding, 0, dict(ch.metadata))
            for m in metadata:
                writer.add_metadata(m.name, dict(m.metadata))
            writer.finish()
        os.replace(tmp, f)
    finally:
        tmp.unlink(missing_ok=True)
    out = []
    if lost_chunks:
        out.append(f"{lost_chunks} damaged chunk{'s' if lost_chunks > 1 else ''} left out")
    if stopped:
        out.append(f"the file stopped at a damaged record ({stopped})")
    return "; ".join(out)


# --------------------------------------------------------------------- sqlite3

def _reindex_sqlite(folder: Path, db: Path, old: BagMeta | None,
                    progress: Progress | None) -> tuple[BagMeta, list[str]]:
    if progress is not None:
        progress(db.name)
    notes: list[str] = []
    hot = [p.name for p in (db.with_name(db.name + "-wal"), db.with_name(db.name + "-journal")) if p.exists()]
    try:
        conn = sqlite3.connect(str(db))
        try:
            conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            conn.execute("PRAGMA journal_mode=DELETE")
            check = conn.execute("PRAGMA integrity_check").fetchone()[0]
            if check != "ok":
                raise CorruptBag(f"{db}: {check.splitlines()[0]}: the database cannot be repaired")
            rows = conn.execute("SELECT id, name, type, serialization_format, offered_qos_profiles, "
                                "type_description_hash FROM topics ORDER BY id").fetchall()
            counts = {tid: (n, lo, hi) for tid, n, lo, hi in conn.execute(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id")}
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        raise CorruptBag(f"{db}: {first_line(exc)}: the database cannot be repaired") from None
    if hot:
        notes.append(f"{db.name}: {' and '.join(hot)} of the killed writer taken into the database")
    topics: list[TopicMeta] = []
    starts: list[int] = []
    ends: list[int] = []
    total = 0
    for tid, name, msgtype, fmt, qos, type_hash in rows:
        n, lo, hi = counts.get(tid, (0, None, None))
        topics.append(TopicMeta(name, msgtype, fmt or "cdr", _qos(qos), type_hash or "", n))
        total += n
        if n:
            starts.append(lo)
            ends.append(hi)
    fm = FileMeta(db.name, min(starts) if starts else 0, (max(ends) - min(starts)) if starts else 0, total)
    meta = BagMeta("sqlite3", topics, [fm], old.compression_format if old else "",
                   old.compression_mode if old else "", old.custom_data if old else None)
    write_metadata(folder, meta)
    _store_metadata(db, meta)
    return meta, notes


def _store_metadata(db: Path, meta: BagMeta) -> None:
    """The metadata table of a version 9 sqlite3 bag holds metadata.yaml's text too."""
    try:
        conn = sqlite3.connect(str(db))
        try:
            if conn.execute("SELECT name FROM sqlite_master WHERE name='metadata'").fetchone():
                conn.execute("DELETE FROM metadata")
                conn.execute("INSERT INTO metadata(metadata_version, metadata) VALUES(?, ?)",
                             (meta.version, metadata_text(meta)))
                conn.commit()
        finally:
            conn.close()
    except sqlite3.DatabaseError:
        pass
