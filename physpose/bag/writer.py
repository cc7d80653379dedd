"""Writing MCAP bags with the `ros2` profile, as rosbag2's MCAP storage plugin does.

Channels carry `cdr` messages with `ros2msg` schemas holding the full definition (dependencies
included), so any MCAP/ROS 2 tool decodes physpose's own types; channel metadata holds
`offered_qos_profiles` and `topic_type_hash` like rosbag2 (Jazzy). Messages are written as the raw CDR
bytes they arrived as. Chunks are compressed (zstd, lz4 or none), CRC-protected and written through an
unbuffered file, so after a SIGKILL everything up to the last complete chunk is on disk; chunks are
also closed at least every `chunk_interval_ns` so a slow topic does not sit in memory.

Like rosbag2's MCAP plugin, each file carries a Metadata record named `rosbag2` whose
`serialized_metadata` is the YAML of rosbag2's BagMetadata (version 9: topics with counts and offered
QoS, files, duration, starting time): one when the file is opened, and the final one when it is
closed (rosbag2's readers take the last). Its content depends only on what was written, so the same
messages give the same file. The folder of the output must exist (it is never created).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import TracebackType
from typing import IO, cast

import yaml
from mcap.writer import CompressionType, Writer

from physpose import __version__
from physpose.bag.errors import BagError
from physpose.bag.model import Compression, SplitPolicy
from physpose.bag.qos_profiles import format_offered_qos
from physpose.interfaces import InterfaceError, msgdef, type_hash, type_name
from physpose.qos import QoS

__all__ = ["PROFILE", "ROSBAG2_METADATA", "BagWriter", "WriterOptions", "split_path"]

PROFILE = "ros2"
MESSAGE_ENCODING = "cdr"
ROSBAG2_METADATA = "rosbag2"  # the Metadata record rosbag2_storage_mcap writes and reads
ROSBAG2_VERSION = 9  # rosbag2's BagMetadata version (Humble to Jazzy and later)
ROS_DISTRO = "jazzy"  # the distribution of the standard definitions in physpose's type store
_NO_START_NS = 2**63 - 1  # rosbag2's starting time before the first message

_COMPRESSION = {
    Compression.NONE: CompressionType.NONE,
    Compression.ZSTD: CompressionType.ZSTD,
    Compression.LZ4: CompressionType.LZ4,
}


def _library() -> str:
    try:
        mcap_version = version("mcap")
    except PackageNotFoundError:  # pragma: no cover - mcap is a dependency
        mcap_version = "unknown"
    return f"physpose-{__version__}; mcap-python-{mcap_version}"


@dataclass(frozen=True)
class WriterOptions:
    """How a bag is written. A chunk is closed at `chunk_size` bytes or `chunk_interval_ns` of wall time."""

    compression: Compression = Compression.NONE
    chunk_size: int = 1024 * 1024
    split: SplitPolicy = field(default_factory=SplitPolicy)
    chunk_interval_ns: int | None = 1_000_000_000
    overwrite: bool = False

    def __post_init__(self) -> None:
        if self.chunk_size < 1:
            raise ValueError(f"chunk size must be positive, not {self.chunk_size}")


@dataclass
class _Span:
    """Messages, first and last log time: of a file, or of the whole bag."""

    count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None

    def add(self, log_time_ns: int) -> None:
        self.count += 1
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = log_time_ns if self.end_ns is None else max(self.end_ns, log_time_ns)

    def times(self) -> tuple[dict[str, int], dict[str, int]]:
        """rosbag2's `starting_time` and `duration` nodes."""
        if self.start_ns is None or self.end_ns is None:
            return {"nanoseconds_since_epoch": _NO_START_NS}, {"nanoseconds": 0}
        return {"nanoseconds_since_epoch": self.start_ns}, {"nanoseconds": self.end_ns - self.start_ns}


@dataclass(frozen=True)
class _Channel:
    topic: str
    type_name: str
    msgdef: str
    msgdef_encoding: str
    metadata: Mapping[str, str]
    message_encoding: str = MESSAGE_ENCODING


class _FileSink:
    """An unbuffered, position-counting file: each write reaches the OS at once (SIGKILL-safe)."""

    def __init__(self, path: Path, overwrite: bool) -> None:
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
        self.path = path
        self._fd = os.open(path, flags, 0o644)
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data).cast("B")
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
            self._pos += written
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing is buffered here; the mcap writer calls this after its own buffers."""

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def split_path(path: Path, index: int) -> Path:
    """The name of the `index`-th file of a split recording: `out.mcap` -> `out_3.mcap`."""
    suffix = path.suffix or ".mcap"
    return path.with_name(f"{path.stem}_{index}{suffix}")


class BagWriter:
    """Writes one bag (or a split set of files). Use as a context manager; `close()` finishes the file."""

    def __init__(self, path: str | os.PathLike[str], options: WriterOptions | None = None) -> None:
        self.options = options or WriterOptions()
        self.path = Path(path)
        self._channels: dict[str, _Channel] = {}
        self._ids: dict[str, int] = {}  # topic -> channel id in the current file
        self._schema_ids: dict[tuple[str, str, str], int] = {}  # in the current file
        self._sequence: dict[str, int] = {}
        self._paths: list[Path] = []
        self._mcap: Writer | None = None
        self._sink: _FileSink | None = None
        self._file_messages = 0
        self._file_start_ns: int | None = None
        self._closed = False
        self._flushed_pos = 0
        self._chunk_started: int | None = None
        self.message_count = 0
        self._bytes_closed = 0  # bytes of files already finished
        self._topic_counts: dict[str, int] = {}
        self._bag_span = _Span()
        self._file_spans: list[_Span] = []
        self._open_file()

    # -- files -------------------------------------------------------------------------------------

    @property
    def paths(self) -> list[Path]:
        """The files written so far, in order."""
        return list(self._paths)

    @property
    def bytes_written(self) -> int:
        """Bytes on disk so far (the chunk in progress is not counted until it is written)."""
        return self._bytes_closed + (self._sink.tell() if self._sink else 0)

    def _open_file(self) -> None:
        index = len(self._paths)
        path = split_path(self.path, index) if self.options.split.active else self.path
        folder = path.parent
        if not folder.is_dir():
            what = "is not a folder" if folder.exists() else "does not exist"
            raise BagError(f"{path}: cannot create the bag: the folder {folder} {what}")
        try:
            sink = _FileSink(path, self.options.overwrite)
        except FileExistsError as err:
            raise BagError(f"{path}: already exists (not overwriting it)") from err
        except OSError as err:
            raise BagError(f"{path}: cannot create the bag: {err.strerror or err}") from err
        self._sink = sink
        self._paths.append(path)
        self._file_spans.append(_Span())
        self._mcap = Writer(
            cast("IO[bytes]", sink),  # write/tell/flush is all the mcap writer uses
            chunk_size=self.options.chunk_size,
            compression=_COMPRESSION[self.options.compression],
        )
        self._ids = {}
        self._schema_ids = {}
        self._file_messages = 0
        self._file_start_ns = None
        self._chunk_started = None
        try:
            self._mcap.start(profile=PROFILE, library=_library())
            self._mcap.add_metadata(ROSBAG2_METADATA, self._rosbag2_metadata())
            for channel in self._channels.values():
                self._register(channel)
            self._flushed_pos = sink.tell()
        except OSError as err:
            raise BagError(f"{path}: cannot write: {err.strerror or err}") from err

    def _finish_file(self) -> None:
        mcap, sink = self._mcap, self._sink
        self._mcap = self._sink = None
        if mcap is None or sink is None:
            return
        try:
            mcap.flush()  # type: ignore[no-untyped-call]  # the last chunk, then the final metadata
            mcap.add_metadata(ROSBAG2_METADATA, self._rosbag2_metadata())
            mcap.finish()  # type: ignore[no-untyped-call]
        except OSError as err:
            raise BagError(f"{sink.path}: cannot finish the bag: {err.strerror or err}") from err
        finally:
            self._bytes_closed += sink.tell()
            sink.close()

    def _register(self, channel: _Channel) -> None:
        assert self._mcap is not None
        key = (channel.type_name, channel.msgdef_encoding, channel.msgdef)
        schema_id = self._schema_ids.get(key)
        if schema_id is None:
            schema_id = self._mcap.register_schema(channel.type_name, channel.msgdef_encoding, channel.msgdef.encode())
            self._schema_ids[key] = schema_id
        self._ids[channel.topic] = self._mcap.register_channel(
            channel.topic, channel.message_encoding, schema_id, dict(channel.metadata)
        )

    # -- channels and messages ---------------------------------------------------------------------

    def add_channel(
        self,
        topic: str,
        msg_type: str,
        qos: QoS | Sequence[QoS] = (),
        *,
        definition: str | None = None,
        definition_encoding: str = "ros2msg",
        metadata: Mapping[str, str] | None = None,
        message_encoding: str = MESSAGE_ENCODING,
    ) -> None:
        """Declares a topic. Without `definition`, the type must be in the type store (its full
        msgdef is written); with one (copying a foreign bag), the type may be unknown here.
        `metadata` adds channel metadata (a given `offered_qos_profiles` is kept when `qos` is empty).
        """
        self._check_open()
        if topic in self._channels:
            if self._channels[topic].type_name != msg_type and definition is None:
                raise BagError(
                    f"{self.path}: topic {topic} is already recorded as {self._channels[topic].type_name}, "
                    f"not {msg_type}"
                )
            return
        meta: dict[str, str] = dict(metadata or {})
        profiles = (qos,) if isinstance(qos, QoS) else tuple(qos)
        if profiles or "offered_qos_profiles" not in meta:
            meta["offered_qos_profiles"] = format_offered_qos(profiles)
        if definition is None:
            try:
                name = type_name(msg_type)
                definition = msgdef(name)
            except InterfaceError as err:
                raise BagError(f"{self.path}: cannot record {topic}: {err}") from err
            msg_type = name
        if "topic_type_hash" not in meta:
            with contextlib.suppress(InterfaceError):  # a foreign type unknown here: no hash to claim
                meta["topic_type_hash"] = type_hash(msg_type)
        channel = _Channel(topic, msg_type, definition, definition_encoding, meta, message_encoding)
        self._channels[topic] = channel
        self._sequence[topic] = 0
        try:
            self._register(channel)
        except OSError as err:
            raise BagError(f"{self._paths[-1]}: cannot write: {err.strerror or err}") from err

    @property
    def topics(self) -> dict[str, str]:
        """topic -> type name of the declared channels."""
        return {t: c.type_name for t, c in self._channels.items()}

    def write(
        self,
        topic: str,
        log_time_ns: int,
        data: bytes | bytearray | memoryview,
        publish_time_ns: int | None = None,
    ) -> None:
        """Appends one message (raw CDR bytes) to the declared `topic`."""
        self._check_open()
        channel_id = self._ids.get(topic)
        if channel_id is None:
            raise BagError(f"{self.path}: topic {topic} was not added to the bag")
        if log_time_ns < 0:
            raise BagError(f"{self.path}: negative log time {log_time_ns} on {topic}")
        self._maybe_split(log_time_ns)
        assert self._mcap is not None and self._sink is not None
        channel_id = self._ids[topic]
        sequence = self._sequence[topic]
        self._sequence[topic] = (sequence + 1) & 0xFFFFFFFF
        try:
            self._mcap.add_message(
                channel_id,
                log_time=log_time_ns,
                data=data,  # type: ignore[arg-type]  # mcap accepts any buffer
                publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                sequence=sequence,
            )
        except OSError as err:
            raise BagError(f"{self._sink.path}: cannot write: {err.strerror or err}") from err
        self.message_count += 1
        self._file_messages += 1
        self._topic_counts[topic] = self._topic_counts.get(topic, 0) + 1
        self._bag_span.add(log_time_ns)
        self._file_spans[-1].add(log_time_ns)
        if self._file_start_ns is None:
            self._file_start_ns = log_time_ns
        self._maybe_flush_chunk()

    def _rosbag2_metadata(self) -> dict[str, str]:
        """rosbag2's BagMetadata of the bag so far, as its MCAP plugin serializes it."""
        topics = []
        for channel in self._channels.values():
            try:
                offered = yaml.safe_load(channel.metadata.get("offered_qos_profiles", "")) or []
            except yaml.YAMLError:
                offered = []
            topics.append(
                {
                    "topic_metadata": {
                        "name": channel.topic,
                        "type": channel.type_name,
                        "serialization_format": channel.message_encoding,
                        "offered_qos_profiles": offered,
                        "type_description_hash": channel.metadata.get("topic_type_hash", ""),
                    },
                    "message_count": self._topic_counts.get(channel.topic, 0),
                }
            )
        files = []
        for path, span in zip(self._paths, self._file_spans, strict=True):
            start, duration = span.times()
            files.append({"path": path.name, "starting_time": start, "duration": duration, "message_count": span.count})
        start, duration = self._bag_span.times()
        metadata = {
            "version": ROSBAG2_VERSION,
            "storage_identifier": "mcap",
            "duration": duration,
            "starting_time": start,
            "message_count": self._bag_span.count,
            "topics_with_message_count": topics,
            "compression_format": "",  # chunk compression is MCAP's, not rosbag2's
            "compression_mode": "",
            "relative_file_paths": [p.name for p in self._paths],
            "files": files,
            "custom_data": {},
            "ros_distro": ROS_DISTRO,
        }
        return {"serialized_metadata": yaml.safe_dump(metadata, sort_keys=False, default_flow_style=False)}

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """A Metadata record (key/value strings) in the current file."""
        self._check_open()
        assert self._mcap is not None and self._sink is not None
        try:
            self._mcap.add_metadata(name, dict(data))
        except OSError as err:
            raise BagError(f"{self._sink.path}: cannot write: {err.strerror or err}") from err

    def _maybe_split(self, log_time_ns: int) -> None:
        split = self.options.split
        if not split.active or self._file_messages == 0 or self._sink is None:
            return
        too_big = split.max_bytes is not None and self._sink.tell() >= split.max_bytes
        too_long = (
            split.max_duration_ns is not None
            and self._file_start_ns is not None
            and log_time_ns - self._file_start_ns >= split.max_duration_ns
        )
        if too_big or too_long:
            self._finish_file()
            self._open_file()

    def _maybe_flush_chunk(self) -> None:
        interval = self.options.chunk_interval_ns
        if interval is None or self._sink is None:
            return
        now = time.monotonic_ns()
        if self._sink.tell() != self._flushed_pos:  # the mcap writer closed a chunk by size
            self._flushed_pos = self._sink.tell()
            self._chunk_started = now
            return
        if self._chunk_started is None:
            self._chunk_started = now
        elif now - self._chunk_started >= interval:
            self.flush()

    def flush(self) -> None:
        """Closes the chunk in progress and hands it to the OS (it survives a SIGKILL from here on)."""
        if self._mcap is None or self._sink is None:
            return
        try:
            self._mcap.flush()  # type: ignore[no-untyped-call]
        except OSError as err:
            raise BagError(f"{self._sink.path}: cannot write: {err.strerror or err}") from err
        self._flushed_pos = self._sink.tell()
        self._chunk_started = None

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"{self.path}: the bag writer is closed")

    def close(self) -> None:
        """Writes the summary (indexes, statistics) and closes the file; the bag is then complete."""
        if self._closed:
            return
        self._closed = True
        self._finish_file()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
