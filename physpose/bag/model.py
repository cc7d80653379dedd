"""The values the bag library hands out: messages, topics, compression and split settings.

Stamps are int nanoseconds throughout (MCAP log and publish times are unsigned 64-bit ns).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field

from physpose.qos import QoS

__all__ = ["BagFile", "BagMessage", "Compression", "Damage", "SplitPolicy", "TopicInfo"]


class Compression(enum.Enum):
    """MCAP chunk compression: the two the MCAP registry defines, or none."""

    NONE = "none"
    ZSTD = "zstd"
    LZ4 = "lz4"

    @classmethod
    def parse(cls, text: str) -> Compression:
        """From a command-line or MCAP chunk value ('' means none)."""
        value = text.strip().lower() or "none"
        for member in cls:
            if member.value == value:
                return member
        choices = ", ".join(m.value for m in cls)
        raise ValueError(f"unknown compression {text!r} (choose one of {choices})")


@dataclass(frozen=True)
class SplitPolicy:
    """When the writer starts the next file: after `max_bytes` or after `max_duration_ns` of log time.

    With either limit set, files are named `<stem>_<index><suffix>` (rosbag2's `name_0.mcap` scheme)
    so a set sorts and globs naturally; without, the output is exactly the path given. Sizes are
    checked against what is on disk, so a file may exceed `max_bytes` by up to one chunk.
    """

    max_bytes: int | None = None
    max_duration_ns: int | None = None

    def __post_init__(self) -> None:
        if self.max_bytes is not None and self.max_bytes <= 0:
            raise ValueError(f"split size must be positive, not {self.max_bytes}")
        if self.max_duration_ns is not None and self.max_duration_ns <= 0:
            raise ValueError(f"split duration must be positive, not {self.max_duration_ns}")

    @property
    def active(self) -> bool:
        return self.max_bytes is not None or self.max_duration_ns is not None


@dataclass(frozen=True)
class TopicInfo:
    """One recorded topic: its type, definition, offered QoS and how many messages the bag holds."""

    topic: str
    type_name: str
    message_count: int = 0
    offered_qos: tuple[QoS, ...] = ()
    msgdef: str = ""  # the schema text, with dependencies
    msgdef_encoding: str = "ros2msg"  # 'ros2msg' or 'ros2idl' (or '' when the bag carries none)
    message_encoding: str = "cdr"  # only cdr topics can be played to ROS 2 subscribers
    metadata: Mapping[str, str] = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class Damage:
    """A part of an MCAP file that did not read back as written, and what was saved from it.

    A chunk whose CRC does not match, that does not decompress, or that the end of the file cuts off
    (or a region of garbage, or a message record cut off) is read record by record: every record
    whose framing is complete and whose channel is known is kept; where the CRC failed, a message is
    kept only if its CDR payload also deserializes as its channel's type (a flipped bit inside a
    payload that still deserializes cannot be found: MCAP has no per-message checksum).
    """

    path: str
    offset: int  # of the damaged record (or region) in the file
    problem: str  # what is wrong: 'CRC mismatch', 'cut off by the end of the file', ...
    recovered: int  # messages read out of it
    lost: int  # messages left out; a lower bound when `exact` is False
    exact: bool  # `lost` is exact (the chunk's message index said how many it held)

    def describe(self) -> str:
        lost = f"{self.lost} lost" if self.exact else f"at least {self.lost} lost"
        return f"{self.path}: byte {self.offset}: {self.problem}; {self.recovered} messages recovered, {lost}"


class DamageSummary:
    """What a damaged bag lost, for the records that carry `damage` and `skipped_records`."""

    damage: tuple[Damage, ...]
    skipped_records: int

    @property
    def damaged(self) -> bool:
        """Something could not be read or copied as written (messages may be lost)."""
        return bool(self.damage) or self.skipped_records > 0

    @property
    def lost_messages(self) -> int:
        """Messages known to be lost (a lower bound where a damage is not `exact`)."""
        return sum(d.lost for d in self.damage)


@dataclass(frozen=True)
class BagFile(DamageSummary):
    """One file (or rosbag2 directory) of a bag, as found on disk."""

    path: str
    storage: str  # 'mcap', 'sqlite3' or 'rosbag2' (a directory with metadata.yaml)
    size_bytes: int
    message_count: int
    profile: str = ""
    library: str = ""
    compression: tuple[str, ...] = ()
    truncated: bool = False  # data is missing at the end: read up to the last complete chunk
    problem: str = ""  # what is wrong with it, '' for a sound file
    skipped_records: int = 0  # damaged records outside chunks (schema, channel, metadata) left out
    damage: tuple[Damage, ...] = ()  # damaged chunks and regions found so far, with what was saved


@dataclass(frozen=True, slots=True)
class BagMessage:
    """One message as stored: raw CDR bytes, never deserialized by the bag library."""

    topic: str
    type_name: str
    log_time_ns: int
    data: bytes | memoryview
    publish_time_ns: int
