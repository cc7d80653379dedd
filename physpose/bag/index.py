"""The index of one MCAP file: from its summary section, or rebuilt by a linear scan.

A complete file is indexed from its summary (no data is read); `verify` then checks every chunk's
CRC when asked. A file without a usable summary — a recording killed by SIGKILL, a disk that filled
up, a copy cut short — is scanned record by record; every chunk is decompressed and CRC-checked on the
way. A damaged chunk (bad CRC, undecodable) or one cut off by the end of the file is salvaged record
by record (see `recovery`) and noted as a `Damage`; garbage between records is skipped up to the next
valid chunk. A damaged chunk met while reading an indexed file is salvaged the same way.
"""

from __future__ import annotations

import contextlib
import functools
import io
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Header, Message, Metadata, MetadataIndex, Schema, Statistics
from mcap.stream_reader import read_magic
from rosbags.typesys import Stores, get_typestore
from zstandard import ZstdError

from physpose.bag.definitions import definition_types
from physpose.bag.errors import BagError
from physpose.bag.model import Damage
from physpose.bag.records import RecordError, chunk_records, parse_message, parse_record, read_record
from physpose.bag.recovery import PayloadCheck, Salvage, decompress_prefix, parse_chunk_head, salvage_records

__all__ = ["Block", "McapIndex", "index_mcap", "read_block", "verify"]

MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")
_FOOTER_LENGTH = 8 + 8 + 4
_TAIL = 9 + _FOOTER_LENGTH + len(MAGIC)  # footer record + closing magic
# What a summary section holds: schemas, channels, chunk, attachment and metadata indexes, statistics,
# summary offsets, and records of the private range; any other record type there is damage.
_IN_SUMMARY = (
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
_DAMAGE = (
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
    from physpose.interfaces import typestore

    return typestore()


def _why(err: BaseException) -> str:
    return str(err) or type(err).__name__


def _read_header(f: BinaryIO, path: Path, size: int) -> Header:
    f.seek(0)
    try:
        read_magic(ReadDataStream(f))  # mcap's own check, so the error chains to what mcap says
    except (McapError, struct.error) as err:
        what = "empty" if size == 0 else "too short" if size < len(MAGIC) else "bad magic bytes"
        raise BagError(f"{path}: not an MCAP file ({what})") from err
    head = f.read(_RECORD_HEADER.size)
    if len(head) < _RECORD_HEADER.size:
        raise BagError(f"{path}: MCAP file ends before its header record")
    opcode, length = _RECORD_HEADER.unpack(head)
    if opcode != Opcode.HEADER or length > size:
        raise BagError(f"{path}: not a valid MCAP file (no header record after the magic bytes)")
    body = f.read(length)
    if len(body) < length:
        raise BagError(f"{path}: MCAP file ends inside its header record")
    try:
        return parse_record(Header, body, "the header record at byte 8")
    except RecordError as err:
        raise BagError(f"{path}: not a valid MCAP file (unreadable header record: {_why(err)})") from err


def _from_summary(f: BinaryIO, index: McapIndex, data_start: int) -> str:
    """Fills `index` from the summary; returns '' or the reason the summary cannot be used.

    Every record of the summary section must lie inside it, and every chunk and metadata index must
    point inside the data section (after the header, before the summary); anything else is damage, and
    the file is scanned instead.
    """
    if index.size < len(MAGIC) + _TAIL:
        return "file is too short to hold a footer"
    footer_at = index.size - _TAIL
    f.seek(footer_at)
    tail = f.read(_TAIL)
    opcode, length = _RECORD_HEADER.unpack_from(tail)
    if tail[-len(MAGIC) :] != MAGIC or opcode != Opcode.FOOTER or length != _FOOTER_LENGTH:
        return "no footer at the end of the file"
    summary_start = struct.unpack_from("<Q", tail, 9)[0]
    if summary_start == 0:
        return "the file has no summary section"
    if not data_start <= summary_start <= footer_at:
        raise RecordError(f"the footer points outside the file (summary at byte {summary_start})")
    index.summary_start = summary_start
    (summary_crc,) = struct.unpack_from("<I", tail, 9 + 16)
    if summary_crc:  # over the summary section and the footer up to this field (the MCAP spec)
        crc, pos = 0, summary_start
        f.seek(pos)
        while pos < footer_at + 9 + 16:
            piece = f.read(min(1 << 20, footer_at + 9 + 16 - pos))
            if not piece:
                break
            crc, pos = zlib.crc32(piece, crc), pos + len(piece)
        if crc != summary_crc:
            raise RecordError(f"the summary section (at byte {summary_start}) does not match its CRC")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    chunk_indexes: list[ChunkIndex] = []
    metadata_indexes: list[MetadataIndex] = []
    stats: Statistics | None = None
    pos = summary_start
    while pos < footer_at:
        opcode, body = read_record(f, pos, footer_at, "the summary record")
        what = f"the summary record at byte {pos}"
        if opcode == Opcode.SCHEMA:
            schema = parse_record(Schema, body, what)
            schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            channel = parse_record(Channel, body, what)
            channels[channel.id] = channel
        elif opcode == Opcode.CHUNK_INDEX:
            ci = parse_record(ChunkIndex, body, what)
            end = ci.chunk_start_offset + ci.chunk_length
            if ci.chunk_start_offset < data_start or ci.chunk_length < _RECORD_HEADER.size or end > summary_start:
                raise RecordError(
                    f"{what}: its chunk (at byte {ci.chunk_start_offset}, {ci.chunk_length} bytes) is not "
                    f"inside the data section (bytes {data_start}-{summary_start})"
                )
            if any(not end <= o < summary_start for o in ci.message_index_offsets.values()):
                raise RecordError(f"{what}: a message index offset points outside the data section")
            chunk_indexes.append(ci)
        elif opcode == Opcode.METADATA_INDEX:
            mi = parse_record(MetadataIndex, body, what)
            if mi.offset < data_start or mi.offset + mi.length > summary_start:
                raise RecordError(f"{what}: its metadata record (at byte {mi.offset}) is outside the data section")
            metadata_indexes.append(mi)
        elif opcode == Opcode.STATISTICS:
            stats = parse_record(Statistics, body, what)
        elif opcode not in _IN_SUMMARY:
            raise RecordError(f"{what}: a record of type {opcode:#04x} does not belong in a summary")
        pos += _RECORD_HEADER.size + len(body)
    if stats is None:
        return "the summary has no statistics"
    if stats.message_count and not chunk_indexes:
        return "the messages are not in indexed chunks"
    if stats.channel_count and not channels:
        return "the summary does not repeat the channels"
    metadata = []
    for mi in metadata_indexes:
        opcode, body = read_record(f, mi.offset, mi.offset + mi.length, "the metadata record")
        if opcode != Opcode.METADATA:
            raise RecordError(f"no metadata record at byte {mi.offset} where the summary says one is")
        metadata.append(parse_record(Metadata, body, f"the metadata record at byte {mi.offset}"))
    index.schemas = schemas
    index.channels = channels
    index.counts = {int(k): int(v) for k, v in stats.channel_message_counts.items()}
    index.blocks = [
        Block(
            offset=ci.chunk_start_offset,
            start_ns=ci.message_start_time,
            end_ns=ci.message_end_time,
            channel_ids=frozenset(ci.message_index_offsets) if ci.message_index_offsets else None,
            message_indexes=tuple(ci.message_index_offsets.values()),
            length=ci.chunk_length,
        )
        for ci in chunk_indexes
    ]
    index.compressions = {ci.compression for ci in chunk_indexes}
    if stats.message_count:
        index.start_ns, index.end_ns = stats.message_start_time, stats.message_end_time
    index.metadata = metadata
    index.indexed = index.complete = True
    index.usable_bytes = index.size
    return ""


def _note_message(index: McapIndex, message: Message) -> None:
    index.counts[message.channel_id] = index.counts.get(message.channel_id, 0) + 1
    t = message.log_time
    index.start_ns = t if index.start_ns is None else min(index.start_ns, t)
    index.end_ns = t if index.end_ns is None else max(index.end_ns, t)


def _valid_opcode(opcode: int) -> bool:
    """Opcodes of the MCAP spec (0x01-0x0F) and the private range (0x80-0xFF); the rest is garbage."""
    return 0x01 <= opcode <= 0x0F or opcode >= 0x80


def _message_index_offsets(f: BinaryIO, pos: int, size: int) -> tuple[int, ...]:
    """Offsets of the MessageIndex records that start at `pos` (they follow their chunk)."""
    found = []
    while pos + _RECORD_HEADER.size <= size:
        f.seek(pos)
        opcode, length = _RECORD_HEADER.unpack(f.read(_RECORD_HEADER.size))
        if opcode != Opcode.MESSAGE_INDEX or pos + _RECORD_HEADER.size + length > size:
            break
        found.append(pos)
        pos += _RECORD_HEADER.size + length
    return tuple(found)


def _expected_counts(f: BinaryIO, offsets: tuple[int, ...], size: int) -> dict[int, int] | None:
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


def _salvage_chunk(index: McapIndex, body: bytes) -> tuple[Salvage, str]:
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


def _note_damage(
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


def _looks_like_chunk(f: BinaryIO, pos: int, size: int) -> bool:
    f.seek(pos)
    head = f.read(_RECORD_HEADER.size + 64)
    if len(head) < _RECORD_HEADER.size or head[0] != Opcode.CHUNK:
        return False
    _, length = _RECORD_HEADER.unpack_from(head)
    if pos + _RECORD_HEADER.size + length > size:
        return False
    try:
        chunk = parse_chunk_head(head[_RECORD_HEADER.size :])
    except (ValueError, struct.error):
        return False
    fixed = 8 + 8 + 8 + 4 + 4 + len(chunk.compression) + 8
    return chunk.compression in ("", "zstd", "lz4") and fixed + chunk.records_length == length


def _next_chunk(f: BinaryIO, pos: int, size: int) -> int | None:
    """The offset of the next plausible chunk record after garbage at `pos`, or None."""
    window = 1 << 20
    at = pos + 1
    while at < size:
        f.seek(at)
        data = f.read(window)
        i = data.find(bytes([Opcode.CHUNK]))
        while i >= 0:
            if _looks_like_chunk(f, at + i, size):
                return at + i
            i = data.find(bytes([Opcode.CHUNK]), i + 1)
        at += len(data)
    return None


def _scan(f: BinaryIO, index: McapIndex, pos: int) -> None:
    """Walks the data section from `pos` (after the header) to DataEnd or the end of what is usable.

    A damaged chunk or record whose framing is intact is salvaged or skipped and noted; garbage is
    skipped up to the next valid chunk; a record cut off by the end of the file ends the scan (a cut
    chunk is salvaged first).
    """
    size = index.size
    index.schemas, index.channels, index.blocks, index.counts = {}, {}, [], {}
    index.start_ns = index.end_ns = None
    index.metadata, index.skipped, index.damage, index.salvaged = [], [], [], set()
    index.verified = True
    while True:
        index.usable_bytes = pos
        if pos == size:
            index.problem = f"the file ends after {size} bytes without a summary (recording cut short)"
            return
        f.seek(pos)
        if pos + _RECORD_HEADER.size > size:
            index.problem = f"the file ends inside the record at byte {pos} ({size} bytes)"
            opcode = f.read(1)[0]
            if opcode in (Opcode.CHUNK, Opcode.MESSAGE):
                kind = "chunk" if opcode == Opcode.CHUNK else "message record"
                index.damage.append(Damage(str(index.path), pos, f"{kind} cut off by the end of the file", 0, 1, False))
            return
        opcode, length = _RECORD_HEADER.unpack(f.read(_RECORD_HEADER.size))
        end = pos + _RECORD_HEADER.size + length
        if not _valid_opcode(opcode) or opcode in (Opcode.FOOTER, Opcode.HEADER):
            nxt = _next_chunk(f, pos, size)
            what = f"garbage at byte {pos} (record type {opcode:#04x})"
            if nxt is None:
                index.problem = what
                index.damage.append(Damage(str(index.path), pos, f"{what} up to the end", 0, 0, False))
                return
            index.damage.append(Damage(str(index.path), pos, f"{what}: {nxt - pos} bytes skipped", 0, 0, False))
            pos = nxt
            continue
        if end > size:
            nxt = _next_chunk(f, pos + _RECORD_HEADER.size - 1, size)  # after this record's header
            if nxt is not None:  # a damaged length field: go on with the next chunk
                what = f"the record at byte {pos} (type {opcode:#04x}): its length ({length}) runs past the file"
                if opcode == Opcode.CHUNK:
                    f.seek(pos + _RECORD_HEADER.size)
                    body = f.read(nxt - pos - _RECORD_HEADER.size)
                    _scan_chunk(f, index, pos, body, cut=True, framing=f"chunk damaged: {what}", room=nxt - pos)
                else:
                    index.damage.append(
                        Damage(
                            str(index.path),
                            pos,
                            f"{what}: {nxt - pos} bytes skipped",
                            0,
                            int(opcode == Opcode.MESSAGE),
                            opcode == Opcode.MESSAGE,
                        )
                    )
                pos = nxt
                continue
            index.problem = f"the record at byte {pos} is cut off by the end of the file ({size} bytes)"
            if opcode == Opcode.CHUNK:
                f.seek(pos + _RECORD_HEADER.size)
                _scan_chunk(f, index, pos, f.read(size - pos - _RECORD_HEADER.size), cut=True)
            elif opcode == Opcode.MESSAGE:
                index.damage.append(
                    Damage(str(index.path), pos, "message record cut off by the end of the file", 0, 1, True)
                )
            return
        if opcode == Opcode.DATA_END:
            index.complete = True
            index.usable_bytes = end
            return
        if opcode == Opcode.CHUNK:
            _scan_chunk(f, index, pos, f.read(length), cut=False)
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE, Opcode.METADATA):
            body = f.read(length)
            try:
                _scan_record(index, pos, opcode, body)
            except _DAMAGE as err:
                index.skipped.append(f"the record at byte {pos} is damaged ({_why(err)})")
        pos = end


def _scan_record(index: McapIndex, pos: int, opcode: int, body: bytes) -> None:
    what = f"the record at byte {pos}"
    if opcode == Opcode.SCHEMA:
        schema = parse_record(Schema, body, what)
        index.schemas[schema.id] = schema
    elif opcode == Opcode.CHANNEL:
        channel = parse_record(Channel, body, what)
        index.channels[channel.id] = channel
    elif opcode == Opcode.METADATA:
        index.metadata.append(parse_record(Metadata, body, what))
    else:
        message = parse_message(body, what)
        _note_message(index, message)
        index.blocks.append(
            Block(pos, message.log_time, message.log_time, frozenset({message.channel_id}), chunk=False)
        )


def _add_chunk_records(index: McapIndex, records: list[Schema | Channel | Message]) -> tuple[set[int], int, int]:
    ids: set[int] = set()
    start = end = -1
    for record in records:
        if isinstance(record, Schema):
            index.schemas[record.id] = record
        elif isinstance(record, Channel):
            index.channels[record.id] = record
        else:
            _note_message(index, record)
            ids.add(record.channel_id)
            start = record.log_time if start < 0 else min(start, record.log_time)
            end = record.log_time if end < 0 else max(end, record.log_time)
    return ids, start, end


def _scan_chunk(
    f: BinaryIO, index: McapIndex, pos: int, body: bytes, *, cut: bool, framing: str = "", room: int = 0
) -> None:
    """Reads a chunk during a scan (CRC-checked); a damaged or cut-off one is salvaged. `framing`: what
    is wrong with its record header (its length); `room`: the bytes it may take when that is not its length.
    """
    records: list[Any] | None = None
    if not cut:
        try:
            compression, found = chunk_records(body, f"the chunk at byte {pos}")
            records = list(found)
            index.compressions.add(compression)
        except _DAMAGE:
            records = None
    indexes: tuple[int, ...] = ()
    if records is None:
        salvage, problem = _salvage_chunk(index, body)
        records = [*salvage.schemas, *salvage.channels, *salvage.messages]
        end = pos + _RECORD_HEADER.size + len(body)
        indexes = () if cut else _message_index_offsets(f, end, index.size)
        _note_damage(index, pos, framing or problem, salvage, _expected_counts(f, indexes, index.size))
        with contextlib.suppress(ValueError):
            index.compressions.add(parse_chunk_head(body).compression)
        # schemas and channels first: a message is kept only when its channel is known
        records = sorted(records, key=lambda r: isinstance(r, Message))
    ids, start, end_ns = _add_chunk_records(index, records)
    if start >= 0:
        index.blocks.append(Block(pos, start, end_ns, frozenset(ids), cut=cut, message_indexes=indexes, length=room))


def index_mcap(f: BinaryIO, path: Path, *, scan: bool = False) -> McapIndex:
    """The index of the open MCAP file `f`; raises BagError when it is not an MCAP file at all.

    `scan` ignores the summary and checks every chunk (what a repair wants).
    """
    f.seek(0, io.SEEK_END)
    size = f.tell()
    header = _read_header(f, path, size)
    after_header = f.tell()
    index = McapIndex(path=path, size=size, profile=header.profile, library=header.library)
    if scan:
        _scan(f, index, after_header)
        return index
    damaged = ""
    try:
        reason = _from_summary(f, index, after_header)
    except _DAMAGE as err:
        damaged = _why(err)
        reason = f"the summary section is damaged ({damaged})"
    if reason:
        index.problem = reason
        _scan(f, index, after_header)
        if index.complete:  # all data is there; only the summary was missing or bad
            index.problem = f"{reason}; the data section is complete"
        if damaged:  # a summary that is there but wrong is damage (nothing lost when the data is complete)
            at = index.summary_start or index.size - _TAIL
            index.damage.append(Damage(str(path), at, f"summary section damaged: {damaged}", 0, 0, index.complete))
    return index


def _chunk_body(f: BinaryIO, index: McapIndex, block: Block) -> tuple[bytes, str]:
    """The body of a block's chunk record, as far as the index (or the file) leaves room for it, and ''
    or what is wrong with its length field."""
    path, offset = index.path, block.offset
    if not 0 <= offset <= index.size - _RECORD_HEADER.size:
        raise BagError(f"{path}: the chunk at byte {offset} is outside the file ({index.size} bytes)")
    f.seek(offset)
    opcode, length = _RECORD_HEADER.unpack(f.read(_RECORD_HEADER.size))
    if opcode != Opcode.CHUNK:
        raise BagError(f"{path}: no chunk at byte {offset} where the index says one is")
    room = index.size - offset
    if block.length:
        room = min(room, block.length)
    room -= _RECORD_HEADER.size
    if length <= room:
        return f.read(length), ""
    where = "the end of the file" if room == index.size - offset - _RECORD_HEADER.size else "its place in the index"
    return f.read(room), f"chunk damaged: its length ({length}) at byte {offset} runs past {where}"


def read_block(f: BinaryIO, index: McapIndex, block: Block) -> list[Message]:
    """The messages of one block, in file order. A damaged chunk is salvaged (and noted in
    `index.damage` the first time); raises BagError only when the file cannot be read at all.
    """
    path = index.path
    try:
        if not block.chunk:
            opcode, body = read_record(f, block.offset, index.size, "the message record")
            if opcode != Opcode.MESSAGE:
                raise BagError(f"{path}: no message at byte {block.offset} where the index says one is")
            return [parse_message(body, f"the message record at byte {block.offset}")]
        body, framing = _chunk_body(f, index, block)
        if not framing and block.offset not in index.salvaged and not block.cut:
            try:
                _, records = chunk_records(body, f"the chunk at byte {block.offset}")
                return [r for r in records if isinstance(r, Message)]
            except _DAMAGE:
                pass
        known = block.offset in index.salvaged
        salvage, problem = _salvage_chunk(index, body)
        if not known:
            _damaged_while_reading(f, index, block, framing or problem, salvage)
        return salvage.messages
    except BagError:
        raise
    except OSError as err:
        raise BagError(f"{path}: cannot read: {err.strerror or err}") from err
    except RecordError as err:
        raise BagError(f"{path}: {err}") from err
    except (struct.error, EOFError) as err:
        raise BagError(f"{path}: cannot read the record at byte {block.offset}: {_why(err)}") from err


def _damaged_while_reading(f: BinaryIO, index: McapIndex, block: Block, problem: str, salvage: Salvage) -> None:
    """Notes a damaged chunk of an indexed file and corrects the message counts by what it lost."""
    expected = _expected_counts(f, block.message_indexes, index.size)
    _note_damage(index, block.offset, problem, salvage, expected)
    if expected is not None:
        recovered: dict[int, int] = {}
        for message in salvage.messages:
            recovered[message.channel_id] = recovered.get(message.channel_id, 0) + 1
        for channel_id, n in expected.items():
            if channel_id in index.counts:
                index.counts[channel_id] = max(index.counts[channel_id] - n + recovered.get(channel_id, 0), 0)


def _chunk_sound(body: bytes, offset: int) -> bool:
    """The chunk decompresses to its declared size and matches its CRC."""
    try:
        chunk_records(body, f"the chunk at byte {offset}")
    except _DAMAGE:
        return False
    return True


def verify(f: BinaryIO, index: McapIndex) -> None:
    """Checks every chunk's CRC once (one pass over the file); damaged ones are salvaged and noted,
    and the message counts corrected by what they lost. A scanned index is already verified.
    """
    if index.verified:
        return
    try:
        for block in index.blocks:
            if not block.chunk or block.offset in index.salvaged:
                continue
            body, framing = _chunk_body(f, index, block)
            if not framing and _chunk_sound(body, block.offset):
                continue
            salvage, problem = _salvage_chunk(index, body)
            _damaged_while_reading(f, index, block, framing or problem, salvage)
    except OSError as err:
        raise BagError(f"{index.path}: cannot read: {err.strerror or err}") from err
    except struct.error as err:
        raise BagError(f"{index.path}: cannot read a chunk: {_why(err)}") from err
    index.verified = True
