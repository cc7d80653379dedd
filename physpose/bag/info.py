"""`physpose bag info`: what a bag holds (files, duration, topics, types, counts, rates, size).

By default every chunk's CRC is checked (one pass over the data): a damaged chunk is salvaged, listed,
and the counts are those of the messages that can be recovered.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime

from physpose.bag.model import BagFile, Damage, TopicInfo
from physpose.bag.reader import BagReader, PathArg

__all__ = ["BagInfo", "bag_info", "format_info"]


@dataclass(frozen=True)
class BagInfo:
    files: tuple[BagFile, ...]
    topics: tuple[TopicInfo, ...]  # sorted by name
    start_ns: int | None
    end_ns: int | None
    message_count: int
    warnings: tuple[str, ...]
    damage: tuple[Damage, ...] = ()
    checked: bool = False  # every chunk's CRC was checked

    @property
    def damaged(self) -> bool:
        """Part of the bag could not be read back as written (messages may be lost)."""
        return any(f.damaged for f in self.files)

    @property
    def duration_ns(self) -> int:
        return 0 if self.start_ns is None or self.end_ns is None else self.end_ns - self.start_ns

    @property
    def size_bytes(self) -> int:
        return sum(f.size_bytes for f in self.files)

    @property
    def truncated(self) -> bool:
        return any(f.truncated for f in self.files)

    def rate_hz(self, topic: TopicInfo) -> float | None:
        """Average rate over the bag's duration: exact for a topic that spans the bag, a lower
        bound for one that started late or stopped early (the index has no per-topic times).
        """
        if self.duration_ns <= 0 or topic.message_count < 2:
            return None
        return (topic.message_count - 1) * 1e9 / self.duration_ns


def bag_info(paths: PathArg | Sequence[PathArg], *, check: bool = True) -> BagInfo:
    """What the bag holds. `check` reads every chunk once to check its CRC; without, complete files
    are known from their indexes alone (no message data is read). Damaged files are always scanned.
    """
    with BagReader(paths, check=check) as reader:
        return BagInfo(
            files=tuple(reader.files),
            topics=tuple(sorted(reader.topics.values(), key=lambda t: t.topic)),
            start_ns=reader.start_ns,
            end_ns=reader.end_ns,
            message_count=reader.message_count,
            warnings=tuple(reader.warnings),
            damage=tuple(reader.damage),
            checked=check,
        )


def _size(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} TiB"  # pragma: no cover


def _stamp(ns: int | None) -> str:
    if ns is None:
        return "-"
    sec, frac = divmod(ns, 1_000_000_000)
    text = f"{sec}.{frac:09d} s"
    if sec > 946_684_800:  # after 2000: a wall-clock stamp worth a date
        text += f" ({datetime.fromtimestamp(sec, UTC):%Y-%m-%d %H:%M:%S} UTC)"
    return text


def _qos(topic: TopicInfo) -> str:
    if not topic.offered_qos:
        return "-"
    q = topic.offered_qos[0]
    text = f"{q.reliability.value}/{q.durability.value}/depth {q.depth}"
    return text + (f" (+{len(topic.offered_qos) - 1})" if len(topic.offered_qos) > 1 else "")


def format_info(info: BagInfo) -> str:
    """The text `physpose bag info` prints."""
    storages = sorted({f.storage for f in info.files})
    compressions = sorted({c for f in info.files for c in f.compression})
    libraries = sorted({f.library for f in info.files if f.library})
    storage = ", ".join(storages)
    if compressions:
        storage += f"; compression {', '.join(compressions)}"
    if libraries:
        storage += f"; written by {', '.join(libraries)}"
    lines = [
        f"Files:       {info.files[0].path}" if len(info.files) == 1 else f"Files:       {len(info.files)}",
        *(f"             {f.path} ({_size(f.size_bytes)})" for f in info.files if len(info.files) > 1),
        f"Bag size:    {_size(info.size_bytes)} ({info.size_bytes} bytes)",
        f"Storage:     {storage}",
        f"Duration:    {info.duration_ns / 1e9:.3f} s",
        f"Start:       {_stamp(info.start_ns)}",
        f"End:         {_stamp(info.end_ns)}",
        f"Messages:    {info.message_count}",
        f"Topics:      {len(info.topics)}",
    ]
    if info.truncated:
        lines.append("Status:      INCOMPLETE (read up to the last complete record; see the warnings)")
    if info.damaged:
        recovered = sum(d.recovered for d in info.damage)
        lost = sum(d.lost for d in info.damage)
        at_least = "" if all(d.exact for d in info.damage) else "at least "
        skipped = sum(f.skipped_records for f in info.files)
        lines.append(
            f"Status:      DAMAGED ({len(info.damage)} damaged chunks or regions: {recovered} messages "
            f"recovered from them, {at_least}{lost} lost"
            + (f"; {skipped} other records unreadable" if skipped else "")
            + "; see the warnings)"
        )
    elif info.checked and not info.truncated and any(f.storage == "mcap" for f in info.files):
        lines.append("Status:      OK (every chunk CRC checked)")
    rows = [("topic", "type", "count", "rate", "offered QoS")]
    for topic in info.topics:
        rate = info.rate_hz(topic)
        rows.append(
            (
                topic.topic,
                topic.type_name or "?",
                str(topic.message_count),
                "-" if rate is None else f"{rate:.2f} Hz",
                _qos(topic),
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for row in rows:
        cells = [c.rjust(w) if i in (2, 3) else c.ljust(w) for i, (c, w) in enumerate(zip(row, widths, strict=True))]
        lines.append("  " + "  ".join(cells).rstrip())
    return "\n".join(lines)
