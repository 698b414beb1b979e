"""``handarm info``: what a bag holds, as ``ros2 bag info`` shows it, plus whether it was cut short.

Counts and times come from reading every message (streamed), not from
metadata.yaml alone: a bag whose recorder was killed has a metadata.yaml that
predates its last messages."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .reader import Bag, open_bag


@dataclass(frozen=True)
class TopicInfo:
    name: str
    type: str
    count: int
    rate_hz: float  # messages per second over the topic's own first-to-last span (0 for < 2)
    first_ns: int | None
    last_ns: int | None


@dataclass(frozen=True)
class BagInfo:
    path: Path
    storage: str
    files: list[str]
    size_bytes: int
    compression: str
    count: int
    start_ns: int | None
    end_ns: int | None
    topics: list[TopicInfo]
    cut_short: bool
    problems: list[str]
    warnings: list[str] = field(default_factory=list)

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:  # a bag without messages
            return 0.0
        return (self.end_ns - self.start_ns) * 1e-9


def bag_info(path_or_bag: Bag | str | Path) -> BagInfo:
    bag = path_or_bag if isinstance(path_or_bag, Bag) else open_bag(path_or_bag)
    stats = bag.scan()
    topics = []
    for name, s in stats.items():
        span = 0 if s.first_ns is None or s.last_ns is None else s.last_ns - s.first_ns
        rate = (s.count - 1) / (span * 1e-9) if s.count > 1 and span > 0 else 0.0
        topics.append(TopicInfo(name, s.meta.type, s.count, rate, s.first_ns, s.last_ns))
    firsts = [t.first_ns for t in topics if t.first_ns is not None]
    lasts = [t.last_ns for t in topics if t.last_ns is not None]
    comp = bag.meta.compression_mode and f"{bag.meta.compression_format} ({bag.meta.compression_mode.lower()})"
    if not comp:  # MCAP's own chunk compression, as its chunk index says
        chunks = sorted(c for c in bag.compressions if c)
        comp = ", ".join(f"{c} (chunk)" for c in chunks) if chunks else ""
    size = sum(f.stat().st_size for f in bag.files if f.is_file())
    return BagInfo(bag.path, bag.storage, [f.name for f in bag.files], size, comp or "none",
                   sum(t.count for t in topics), min(firsts) if firsts else None, max(lasts) if lasts else None,
                   topics, bag.cut_short, list(bag.problems), list(bag.warnings))


def format_info(info: BagInfo) -> str:
    def stamp(ns: int | None) -> str:
        return "-" if ns is None else f"{ns * 1e-9:.9f} s"

    lines = [
        f"bag:          {info.path}",
        (f"storage:      {info.storage}, {len(info.files)} file{'s' if len(info.files) != 1 else ''} "
         f"({', '.join(info.files)}), {info.size_bytes / 1e6:.3f} MB, compression {info.compression}"),
        f"duration:     {info.duration_s:.6f} s",
        f"start, end:   {stamp(info.start_ns)}, {stamp(info.end_ns)}",
        f"messages:     {info.count}",
        f"state:        {'CUT SHORT' if info.cut_short else 'complete'}",
    ]
    lines += [f"  {p}" for p in info.problems]
    lines += [f"  warning: {w}" for w in info.warnings]
    w = max([len(t.name) for t in info.topics] + [5])
    wt = max([len(t.type) for t in info.topics] + [4])
    lines.append(f"{'topic':<{w}}  {'type':<{wt}}  {'count':>8}  {'rate Hz':>9}")
    for t in sorted(info.topics, key=lambda t: t.name):
        lines.append(f"{t.name:<{w}}  {t.type:<{wt}}  {t.count:>8}  {t.rate_hz:>9.2f}")
    return "\n".join(lines)
