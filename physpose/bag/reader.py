"""Reading bags: physpose's own MCAP files, foreign ROS 2 MCAP files, rosbag2 .db3 and directories.

Messages come in log-time order (ties in file order) as raw CDR bytes, merged across the files of a
split recording. A damaged or unfinished MCAP file (no summary: a recording killed with SIGKILL) is
read by a linear scan up to its last complete record; the reader then sets `truncated` and explains
in `warnings`. A damaged chunk (bad CRC, undecodable, cut off) is salvaged record by record, found by
the scan, by `check=True` (every CRC checked at open) or when reading reaches it; each one is listed
in `damage` and in `warnings`. SQLite bags and rosbag2 directories are read through rosbags; nothing
is unpickled. Only regular files and directories are opened (a FIFO would block).
"""

from __future__ import annotations

import heapq
import os
import re
import stat
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import BinaryIO, Protocol

from mcap.records import Channel

from physpose.bag.errors import BagError
from physpose.bag.index import MAGIC, McapIndex, index_mcap, read_block, verify
from physpose.bag.model import BagFile, BagMessage, Damage, TopicInfo
from physpose.bag.qos_profiles import parse_offered_qos
from physpose.qos import QoS

__all__ = ["BagReader", "PathArg"]

PathArg = str | os.PathLike[str]

_SQLITE_MAGIC = b"SQLite format 3\x00"


class _Source(Protocol):
    topics: dict[str, TopicInfo]
    start_ns: int | None
    end_ns: int | None
    warnings: list[str]
    metadata: list[tuple[str, dict[str, str]]]

    @property
    def file(self) -> BagFile: ...

    def messages(self, topics: set[str] | None, start_ns: int | None) -> Iterator[BagMessage]: ...

    def close(self) -> None: ...


def _merge_topic(topics: dict[str, TopicInfo], info: TopicInfo, where: str, warnings: list[str]) -> None:
    old = topics.get(info.topic)
    if old is None:
        topics[info.topic] = info
        return
    if old.type_name != info.type_name:
        warnings.append(f"{where}: topic {info.topic} has types {old.type_name} and {info.type_name}")
    offered = old.offered_qos + tuple(q for q in info.offered_qos if q not in old.offered_qos)
    topics[info.topic] = TopicInfo(
        topic=old.topic,
        type_name=old.type_name,
        message_count=old.message_count + info.message_count,
        offered_qos=offered,
        msgdef=old.msgdef or info.msgdef,
        msgdef_encoding=old.msgdef_encoding if old.msgdef else info.msgdef_encoding,
        message_encoding=old.message_encoding,
        metadata=old.metadata,
    )


class _McapSource:
    """One MCAP file: index from the summary, or from a scan when the file is damaged."""

    def __init__(self, path: Path, scan: bool = False, check: bool = False) -> None:
        self.path = path
        self.warnings: list[str] = []
        _require_regular(path)
        try:
            self._f: BinaryIO = open(path, "rb")  # noqa: SIM115 - closed by close()
        except OSError as err:
            raise BagError(f"{path}: cannot open: {err.strerror or err}") from err
        try:
            self.index: McapIndex = index_mcap(self._f, path, scan=scan)
            if check:
                verify(self._f, self.index)
        except OSError as err:
            self._f.close()
            raise BagError(f"{path}: cannot read: {err.strerror or err}") from err
        except BaseException:
            self._f.close()
            raise
        index = self.index
        self.start_ns, self.end_ns = index.start_ns, index.end_ns
        self.metadata = [(m.name, dict(m.metadata)) for m in index.metadata]
        total = sum(index.counts.values())
        if not index.complete:
            self.warnings.append(
                f"{path}: incomplete bag ({index.problem}); read {total} messages from the first "
                f"{index.usable_bytes} of {index.size} bytes, up to the last complete record. "
                f"`physpose bag reindex {path}` writes a repaired copy."
            )
        elif index.problem:
            self.warnings.append(
                f"{path}: {index.problem}; read by a full scan. `physpose bag reindex {path}` writes an indexed copy."
            )
        if index.skipped:
            self.warnings.append(
                f"{path}: skipped {len(index.skipped)} damaged record(s): {'; '.join(index.skipped[:3])}"
                + (" ..." if len(index.skipped) > 3 else "")
            )
        self._warned_damage = 0
        self._warn_damage()
        if index.profile != "ros2":
            self.warnings.append(f"{path}: MCAP profile is {index.profile!r}, not 'ros2'")
        self.topics: dict[str, TopicInfo] = {}
        for channel in index.channels.values():
            _merge_topic(self.topics, self._topic_info(channel), str(path), self.warnings)

    def _warn_damage(self) -> None:
        """One warning per damaged chunk or region, the first time it is found."""
        for damage in self.index.damage[self._warned_damage :]:
            self.warnings.append(
                f"{damage.describe()}. `physpose bag reindex {self.path}` writes a copy with what was recovered."
            )
        self._warned_damage = len(self.index.damage)

    @property
    def file(self) -> BagFile:
        index = self.index
        return BagFile(
            path=str(self.path),
            storage="mcap",
            size_bytes=index.size,
            message_count=sum(index.counts.values()),
            profile=index.profile,
            library=index.library,
            compression=tuple(sorted(c or "none" for c in index.compressions)),
            truncated=not index.complete,
            problem=index.problem,
            skipped_records=len(index.skipped),
            damage=tuple(index.damage),
        )

    def _topic_info(self, channel: Channel) -> TopicInfo:
        schema = self.index.schemas.get(channel.schema_id)
        qos: tuple[QoS, ...] = ()
        if text := channel.metadata.get("offered_qos_profiles", ""):
            try:
                qos = parse_offered_qos(text)
            except ValueError as err:
                self.warnings.append(f"{self.path}: topic {channel.topic}: {err}")
        return TopicInfo(
            topic=channel.topic,
            type_name=schema.name if schema else "",
            message_count=self.index.counts.get(channel.id, 0),
            offered_qos=qos,
            msgdef=schema.data.decode("utf-8", "replace") if schema else "",
            msgdef_encoding=schema.encoding if schema else "",
            message_encoding=channel.message_encoding,
            metadata=dict(channel.metadata),
        )

    def messages(self, topics: set[str] | None, start_ns: int | None) -> Iterator[BagMessage]:
        channels = self.index.channels
        wanted = {cid for cid, ch in channels.items() if topics is None or ch.topic in topics}
        types = {cid: (s.name if (s := self.index.schemas.get(ch.schema_id)) else "") for cid, ch in channels.items()}
        # A heap of blocks (by first log time) and loaded messages, keyed (time, offset, position):
        # a block is opened before any later message is yielded, so the output is in log-time order.
        heap: list[tuple[int, int, int, BagMessage | None]] = []
        for block_number, block in enumerate(self.index.blocks):
            if start_ns is not None and block.end_ns < start_ns:
                continue
            if block.channel_ids is not None and not (block.channel_ids & wanted):
                continue
            heap.append((block.start_ns, block.offset, -1 - block_number, None))
        heapq.heapify(heap)
        blocks = self.index.blocks
        while heap:
            _, offset, position, message = heapq.heappop(heap)
            if message is not None:
                yield message
                continue
            records = read_block(self._f, self.index, blocks[-1 - position])
            if len(self.index.damage) > self._warned_damage:
                self._warn_damage()
            for i, record in enumerate(records):
                if record.channel_id not in wanted:
                    if record.channel_id not in channels:
                        raise BagError(f"{self.path}: message on unknown channel {record.channel_id}")
                    continue
                if start_ns is not None and record.log_time < start_ns:
                    continue
                item = BagMessage(
                    topic=channels[record.channel_id].topic,
                    type_name=types[record.channel_id],
                    log_time_ns=record.log_time,
                    data=record.data,
                    publish_time_ns=record.publish_time,
                )
                heapq.heappush(heap, (record.log_time, offset, i, item))

    def close(self) -> None:
        self._f.close()


class _Rosbag2Source:
    """A rosbag2 .db3 file or directory (metadata.yaml), through rosbags."""

    def __init__(self, path: Path) -> None:
        from rosbags.interfaces import MessageDefinitionFormat
        from rosbags.rosbag2 import Reader, ReaderError

        self.path = path
        self.warnings: list[str] = []
        self.metadata: list[tuple[str, dict[str, str]]] = []
        try:
            self._reader = Reader(path)
            self._reader.open()
        except (ReaderError, OSError, ValueError, KeyError) as err:
            raise BagError(f"{path}: not a readable rosbag2 bag: {err}") from err
        except Exception as err:  # sqlite3.DatabaseError and other surprises of a garbage .db3
            raise BagError(f"{path}: not a readable rosbag2 bag: {err}") from err
        reader = self._reader
        encodings = {MessageDefinitionFormat.MSG: "ros2msg", MessageDefinitionFormat.IDL: "ros2idl"}
        self.topics: dict[str, TopicInfo] = {}
        for conn in reader.connections:
            qos = tuple(
                q
                for q in (_qos_from_rosbags(p) for p in getattr(conn.ext, "offered_qos_profiles", []))
                if q is not None
            )
            info = TopicInfo(
                topic=conn.topic,
                type_name=conn.msgtype,
                message_count=conn.msgcount,
                offered_qos=qos,
                msgdef=conn.msgdef.data,
                msgdef_encoding=encodings.get(conn.msgdef.format, ""),
                message_encoding=getattr(conn.ext, "serialization_format", "cdr"),
            )
            _merge_topic(self.topics, info, str(path), self.warnings)
        count = reader.message_count
        self.start_ns = reader.start_time if count else None
        self.end_ns = reader.end_time - 1 if count else None
        size = sum(f.stat().st_size for f in path.iterdir() if f.is_file()) if path.is_dir() else path.stat().st_size
        self._file = BagFile(
            path=str(path),
            storage="rosbag2" if path.is_dir() else "sqlite3",
            size_bytes=size,
            message_count=count,
            compression=(reader.compression_format,) if reader.compression_format else (),
        )

    @property
    def file(self) -> BagFile:
        return self._file

    def messages(self, topics: set[str] | None, start_ns: int | None) -> Iterator[BagMessage]:
        connections = [c for c in self._reader.connections if topics is None or c.topic in topics]
        if not connections:
            return
        try:
            for conn, timestamp, data in self._reader.messages(connections=connections, start=start_ns):
                yield BagMessage(conn.topic, conn.msgtype, timestamp, data, timestamp)
        except Exception as err:
            raise BagError(f"{self.path}: cannot read messages: {err}") from err

    def close(self) -> None:
        self._reader.close()


def _qos_from_rosbags(profile: object) -> QoS | None:
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosReliability

    from physpose.qos import DEFAULT, Durability, Reliability

    if not isinstance(profile, Qos):
        return None
    depth = profile.depth if profile.history is not QosHistory.KEEP_ALL and profile.depth > 0 else DEFAULT.depth
    return QoS(
        depth=depth,
        reliability=(
            Reliability.BEST_EFFORT if profile.reliability is QosReliability.BEST_EFFORT else Reliability.RELIABLE
        ),
        durability=(
            Durability.TRANSIENT_LOCAL if profile.durability is QosDurability.TRANSIENT_LOCAL else Durability.VOLATILE
        ),
    )


def _natural_key(path: Path) -> list[object]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]


def _require_regular(path: Path) -> None:
    """Refuses FIFOs, devices and sockets: opening one would block or read something that is no file."""
    try:
        mode = path.stat().st_mode
    except FileNotFoundError as err:
        raise BagError(f"{path}: no such file or directory") from err
    except OSError as err:
        raise BagError(f"{path}: cannot open: {err.strerror or err}") from err
    if not stat.S_ISREG(mode):
        kind = "a FIFO" if stat.S_ISFIFO(mode) else "a socket" if stat.S_ISSOCK(mode) else "a device"
        raise BagError(f"{path}: not a regular file ({kind}); bags are read from files or directories")


def _open_source(path: Path, scan: bool, check: bool) -> list[_Source]:
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return [_Rosbag2Source(path)]
        files = sorted(path.glob("*.mcap"), key=_natural_key)
        if not files:
            raise BagError(f"{path}: a directory with neither metadata.yaml nor .mcap files")
        return [_McapSource(f, scan, check) for f in files]
    _require_regular(path)
    if path.suffix == ".db3":
        return [_Rosbag2Source(path)]
    if path.suffix == ".mcap":
        return [_McapSource(path, scan, check)]
    try:
        with open(path, "rb") as f:
            head = f.read(len(_SQLITE_MAGIC))
    except OSError as err:
        raise BagError(f"{path}: cannot open: {err.strerror or err}") from err
    if head.startswith(MAGIC):
        return [_McapSource(path, scan, check)]
    if head == _SQLITE_MAGIC:
        raise BagError(f"{path}: an SQLite file; rosbag2 SQLite bags must be named *.db3")
    raise BagError(f"{path}: not a bag (neither MCAP nor rosbag2)")


class BagReader:
    """An open bag: one or more MCAP files (a split recording), a .db3 file or a rosbag2 directory.

    Opening reads the indexes (or scans damaged files), so errors surface here as BagError.
    `scan=True` ignores MCAP summaries and checks every chunk, salvaging damaged ones (for repair);
    `check=True` keeps the summaries but checks every chunk's CRC at open (one pass over the data), so
    `damage` and the message counts are known before reading.
    """

    def __init__(self, paths: PathArg | Sequence[PathArg], *, scan: bool = False, check: bool = False) -> None:
        items = [paths] if isinstance(paths, str | os.PathLike) else list(paths)
        if not items:
            raise BagError("no bag files given")
        self._sources: list[_Source] = []
        self._merge_warnings: list[str] = []
        self._closed_files: list[BagFile] = []
        try:
            for item in items:
                self._sources.extend(_open_source(Path(item), scan, check))
        except BaseException:
            self.close()
            raise
        self.topics: dict[str, TopicInfo] = {}
        self.metadata: list[tuple[str, dict[str, str]]] = []
        for source in self._sources:
            self.metadata.extend(source.metadata)
            for info in source.topics.values():
                _merge_topic(self.topics, info, source.file.path, self._merge_warnings)
        starts = [s.start_ns for s in self._sources if s.start_ns is not None]
        ends = [s.end_ns for s in self._sources if s.end_ns is not None]
        self.start_ns: int | None = min(starts) if starts else None
        self.end_ns: int | None = max(ends) if ends else None

    @property
    def warnings(self) -> list[str]:
        """What is wrong with the bag, one line each; grows when reading meets a damaged chunk."""
        return [w for s in self._sources for w in s.warnings] + self._merge_warnings

    @property
    def files(self) -> list[BagFile]:
        """The files, as found so far (and as they stood when the reader was closed)."""
        return [s.file for s in self._sources] if self._sources else list(self._closed_files)

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def duration_ns(self) -> int:
        if self.start_ns is None or self.end_ns is None:
            return 0
        return self.end_ns - self.start_ns

    @property
    def truncated(self) -> bool:
        """True when a file ended early and was read up to its last complete chunk only."""
        return any(f.truncated for f in self.files)

    @property
    def skipped_records(self) -> int:
        """Damaged records outside chunks that a scan left out (see `warnings`)."""
        return sum(f.skipped_records for f in self.files)

    @property
    def damage(self) -> list[Damage]:
        """Damaged chunks and regions found so far (at open, or since by reading), with what was saved."""
        return [d for f in self.files for d in f.damage]

    @property
    def damaged(self) -> bool:
        """Something could not be read back as written: messages may be lost (see `damage`)."""
        return any(f.damaged for f in self.files)

    @property
    def lost_messages(self) -> int:
        """Messages known to be lost so far (a lower bound where a damage is not exact)."""
        return sum(f.lost_messages for f in self.files)

    @property
    def recovered_messages(self) -> int:
        """Messages read out of damaged chunks so far."""
        return sum(d.recovered for d in self.damage)

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_offset_ns: int = 0,
        *,
        start_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages in log-time order; `topics` filters, `start_offset_ns` skips the bag's first
        nanoseconds (or `start_ns`, an absolute log time, skips everything before it).
        """
        wanted = None if topics is None else set(topics)
        if start_ns is None and start_offset_ns > 0 and self.start_ns is not None:
            start_ns = self.start_ns + start_offset_ns
        streams = [s.messages(wanted, start_ns) for s in self._sources]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=lambda m: m.log_time_ns)

    def close(self) -> None:
        if self._sources:  # what was found stays readable after closing
            self._merge_warnings = self.warnings
            self._closed_files = self.files
        for source in self._sources:
            source.close()
        self._sources = []

    def __enter__(self) -> BagReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
