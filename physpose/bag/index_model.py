"""What the index of an MCAP file holds (`Block`, `McapIndex`), the framing of MCAP records, and how a
damaged chunk is salvaged and noted: what reading by the summary (`index`) and the linear scan (`scan`)
share.
"""

from __future__ import annotations

import functools
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema
from rosbags.typesys import Stores, get_typestore
from zstandard import ZstdError

from physpose.bag.definitions import definition_types
from physpose.bag.model import Damage
from physpose.bag.records import RecordError, read_record
from physpose.bag.recovery import PayloadCheck, Salvage, decompress_prefix, parse_chunk_head, salvage_records
from physpose.interfaces import typestore

__all__ = [
    "DAMAGE",
    "FOOTER_LENGTH",
    "IN_SUMMARY",
    "MAGIC",
    "RECORD_HEADER",
    "TAIL",
    "Block",
    "McapIndex",
    "expected_counts",
    "note_damage",
    "note_message",
    "salvage_chunk",
    "why",
]

MAGIC = b"\x89MCAP0\r\n"
RECORD_HEADER = struct.Struct("<BQ")
FOOTER_LENGTH = 8 + 8 + 4
TAIL = 9 + FOOTER_LENGTH + len(MAGIC)  # footer record + closing magic
# What a summary section holds: schemas, channels, chunk, attachment and metadata indexes, statistics,
# summary offsets, and records of the private range; any other record type there is damage.
IN_SUMMARY = (
    Opcode.SCHEMA,
    Opcode.CHANNEL,
    Opcode.CHUNK_INDEX,
    Opcode.ATTACHMENT_INDEX,
    Opcode.STATISTICS,
    Opcode.METADATA_INDEX,
    Opcode.SUMMARY_OFFSET,
    *range(0x80, 0x100),
)
# What damaged bytes raise inside mcap, struct, zstandard and lz4 (RuntimeError).
DAMAGE = (
    McapError,
    ZstdError,
    struct.error,
    UnicodeDecodeError,
    ValueError,
    RuntimeError,
    EOFError,
    KeyError,
)


@dataclass(frozen=True)
class Block:
    """A chunk record, or one message record outside chunks; the unit the reader loads."""

    offset: int  # of the record's opcode byte
    start_ns: int
    end_ns: int
    channel_ids: frozenset[int] | None  # channels with messages in it; None when unknown
    chunk: bool = True
    cut: bool = False  # the end of the file cuts the chunk off: salvaged from what is there
    message_indexes: tuple[int, ...] = ()  # offsets of the chunk's MessageIndex records
    length: int = 0  # bytes the record may take, header included (from its chunk index); 0: to the end


@dataclass
class McapIndex:
    path: Path
    size: int
    profile: str = ""
    library: str = ""
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    blocks: list[Block] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)  # channel id -> messages
    start_ns: int | None = None
    end_ns: int | None = None
    compressions: set[str] = field(default_factory=set)
    metadata: list[Metadata] = field(default_factory=list)
    indexed: bool = False  # from the summary
    complete: bool = False  # the data section ends properly (DataEnd present and reached)
    usable_bytes: int = 0  # bytes up to the end of the last complete record read
    problem: str = ""  # why the summary was not used, or where reading stopped
    skipped: list[str] = field(default_factory=list)  # records outside chunks a scan could not use
    damage: list[Damage] = field(default_factory=list)  # damaged chunks and regions, with what was saved
    salvaged: set[int] = field(default_factory=set)  # offsets of chunks read by salvaging
    verified: bool = False  # every chunk's CRC has been checked (by a scan or `verify`)
    summary_start: int = 0  # where the footer says the summary section starts (0: none)
    _check: PayloadCheck | None = None

    def payload_check(self) -> PayloadCheck:
        if self._check is None:
            self._check = PayloadCheck(_schema_store, _process_store)
        return self._check


def _schema_store(schema: Schema) -> Any | None:
    """A rosbags type store holding the type of a bag's schema, or None when it does not build (kept for
    the schemas met again: each file of a split bag, each mutant of a fuzzing run, repeats them)."""
    return _schema_store_of(schema.name, schema.encoding, bytes(schema.data))


@functools.lru_cache(maxsize=64)
def _schema_store_of(name: str, encoding: str, data: bytes) -> Any | None:
    schema = Schema(id=0, name=name, encoding=encoding, data=data)
    try:
        text = schema.data.decode("utf-8")
        store = get_typestore(Stores.EMPTY)
        store.register(definition_types(schema.name, text, schema.encoding))
        store.get_msgdef(schema.name)  # every dependency is there
    except Exception:  # a bad or foreign definition: rosbags raises many kinds of errors
        return None
    return store


def _process_store() -> Any:
    return typestore()


def why(err: BaseException) -> str:
    return str(err) or type(err).__name__


def note_message(index: McapIndex, message: Message) -> None:
    index.counts[message.channel_id] = index.counts.get(message.channel_id, 0) + 1
    t = message.log_time
    index.start_ns = t if index.start_ns is None else min(index.start_ns, t)
    index.end_ns = t if index.end_ns is None else max(index.end_ns, t)


def expected_counts(f: BinaryIO, offsets: tuple[int, ...], size: int) -> dict[int, int] | None:
    """channel id -> messages, from a chunk's MessageIndex records; None when they are unreadable."""
    if not offsets:
        return None
    counts: dict[int, int] = {}
    for offset in offsets:
        try:
            opcode, body = read_record(f, offset, size, "message index")
        except RecordError:
            return None
        if opcode != Opcode.MESSAGE_INDEX or len(body) < 6:
            return None
        channel_id, entries_length = struct.unpack_from("<HI", body)
        if entries_length % 16 or entries_length + 6 != len(body):
            return None
        counts[channel_id] = counts.get(channel_id, 0) + entries_length // 16
    return counts


def salvage_chunk(index: McapIndex, body: bytes) -> tuple[Salvage, str]:
    """What can be trusted of a chunk record's body (complete or cut off), and what is wrong with it."""
    try:
        head = parse_chunk_head(body)
    except ValueError as err:
        return Salvage(cut=True, skipped_bytes=len(body)), str(err)
    data, undecodable = decompress_prefix(head.compression, head.data, head.uncompressed_size)
    whole = len(data) == head.uncompressed_size
    if head.cut:
        problem = f"chunk cut off by the end of the file ({len(head.data)} of its {head.records_length} bytes)"
    elif undecodable:
        problem = f"chunk damaged: {undecodable}"
    elif not whole:
        problem = f"chunk damaged: {len(data)} of its {head.uncompressed_size} bytes decompress"
    elif head.uncompressed_crc and zlib.crc32(data) != head.uncompressed_crc:
        problem = "chunk CRC mismatch (a kept message may still hold a damaged byte)"
    else:
        problem = "chunk damaged: its records do not parse"
    salvage = salvage_records(
        data,
        complete=whole,
        suspect=not head.cut,  # cut off: what is there is as written; otherwise the bytes are suspect
        channels=index.channels,
        schemas=index.schemas,
        time_range=(head.start_ns, head.end_ns),
        check=index.payload_check(),
    )
    return salvage, problem


def note_damage(
    index: McapIndex, offset: int, problem: str, salvage: Salvage, expected: dict[int, int] | None
) -> Damage:
    recovered = len(salvage.messages)
    if expected is not None:
        lost, exact = max(sum(expected.values()) - recovered, 0), True
    else:
        lost, exact = salvage.rejected + int(salvage.cut_message), False
    damage = Damage(str(index.path), offset, problem, recovered, lost, exact)
    index.damage.append(damage)
    index.salvaged.add(offset)
    return damage
