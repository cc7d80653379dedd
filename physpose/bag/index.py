"""The index of one MCAP file: from its summary section, or rebuilt by a linear scan.

A complete file is indexed from its summary (no data is read); `verify` then checks every chunk's
CRC when asked. A file without a usable summary — a recording killed by SIGKILL, a disk that filled
up, a copy cut short — is scanned record by record; every chunk is decompressed and CRC-checked on the
way. A damaged chunk (bad CRC, undecodable) or one cut off by the end of the file is salvaged record
by record (see `recovery`) and noted as a `Damage`; garbage between records is skipped up to the next
valid chunk. A damaged chunk met while reading an indexed file is salvaged the same way.

The parts: `index_model` (Block, McapIndex, record framing, salvaging), `scan` (the linear scan); this
module reads the summary, and reads and verifies blocks.
"""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path
from typing import BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Header, Message, Metadata, MetadataIndex, Schema, Statistics
from mcap.stream_reader import read_magic

from physpose.bag.errors import BagError
from physpose.bag.index_model import (
    DAMAGE,
    FOOTER_LENGTH,
    IN_SUMMARY,
    MAGIC,
    RECORD_HEADER,
    TAIL,
    Block,
    McapIndex,
    expected_counts,
    note_damage,
    salvage_chunk,
    why,
)
from physpose.bag.model import Damage
from physpose.bag.records import RecordError, chunk_records, parse_message, parse_record, read_record
from physpose.bag.recovery import Salvage
from physpose.bag.scan import scan_data

__all__ = ["MAGIC", "Block", "McapIndex", "index_mcap", "read_block", "verify"]


def _read_header(f: BinaryIO, path: Path, size: int) -> Header:
    f.seek(0)
    try:
        read_magic(ReadDataStream(f))  # mcap's own check, so the error chains to what mcap says
    except (McapError, struct.error) as err:
        what = "empty" if size == 0 else "too short" if size < len(MAGIC) else "bad magic bytes"
        raise BagError(f"{path}: not an MCAP file ({what})") from err
    head = f.read(RECORD_HEADER.size)
    if len(head) < RECORD_HEADER.size:
        raise BagError(f"{path}: MCAP file ends before its header record")
    opcode, length = RECORD_HEADER.unpack(head)
    if opcode != Opcode.HEADER or length > size:
        raise BagError(f"{path}: not a valid MCAP file (no header record after the magic bytes)")
    body = f.read(length)
    if len(body) < length:
        raise BagError(f"{path}: MCAP file ends inside its header record")
    try:
        return parse_record(Header, body, "the header record at byte 8")
    except RecordError as err:
        raise BagError(f"{path}: not a valid MCAP file (unreadable header record: {why(err)})") from err


def _from_summary(f: BinaryIO, index: McapIndex, data_start: int) -> str:
    """Fills `index` from the summary; returns '' or the reason the summary cannot be used.

    Every record of the summary section must lie inside it, and every chunk and metadata index must
    point inside the data section (after the header, before the summary); anything else is damage, and
    the file is scanned instead.
    """
    if index.size < len(MAGIC) + TAIL:
        return "file is too short to hold a footer"
    footer_at = index.size - TAIL
    f.seek(footer_at)
    tail = f.read(TAIL)
    opcode, length = RECORD_HEADER.unpack_from(tail)
    if tail[-len(MAGIC) :] != MAGIC or opcode != Opcode.FOOTER or length != FOOTER_LENGTH:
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
            if ci.chunk_start_offset < data_start or ci.chunk_length < RECORD_HEADER.size or end > summary_start:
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
        elif opcode not in IN_SUMMARY:
            raise RecordError(f"{what}: a record of type {opcode:#04x} does not belong in a summary")
        pos += RECORD_HEADER.size + len(body)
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
        scan_data(f, index, after_header)
        return index
    damaged = ""
    try:
        reason = _from_summary(f, index, after_header)
    except DAMAGE as err:
        damaged = why(err)
        reason = f"the summary section is damaged ({damaged})"
    if reason:
        index.problem = reason
        scan_data(f, index, after_header)
        if index.complete:  # all data is there; only the summary was missing or bad
            index.problem = f"{reason}; the data section is complete"
        if damaged:  # a summary that is there but wrong is damage (nothing lost when the data is complete)
            at = index.summary_start or index.size - TAIL
            index.damage.append(Damage(str(path), at, f"summary section damaged: {damaged}", 0, 0, index.complete))
    return index


def _chunk_body(f: BinaryIO, index: McapIndex, block: Block) -> tuple[bytes, str]:
    """The body of a block's chunk record, as far as the index (or the file) leaves room for it, and ''
    or what is wrong with its length field."""
    path, offset = index.path, block.offset
    if not 0 <= offset <= index.size - RECORD_HEADER.size:
        raise BagError(f"{path}: the chunk at byte {offset} is outside the file ({index.size} bytes)")
    f.seek(offset)
    opcode, length = RECORD_HEADER.unpack(f.read(RECORD_HEADER.size))
    if opcode != Opcode.CHUNK:
        raise BagError(f"{path}: no chunk at byte {offset} where the index says one is")
    room = index.size - offset
    if block.length:
        room = min(room, block.length)
    room -= RECORD_HEADER.size
    if length <= room:
        return f.read(length), ""
    where = "the end of the file" if room == index.size - offset - RECORD_HEADER.size else "its place in the index"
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
            except DAMAGE:
                pass
        known = block.offset in index.salvaged
        salvage, problem = salvage_chunk(index, body)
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
        raise BagError(f"{path}: cannot read the record at byte {block.offset}: {why(err)}") from err


def _damaged_while_reading(f: BinaryIO, index: McapIndex, block: Block, problem: str, salvage: Salvage) -> None:
    """Notes a damaged chunk of an indexed file and corrects the message counts by what it lost."""
    expected = expected_counts(f, block.message_indexes, index.size)
    note_damage(index, block.offset, problem, salvage, expected)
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
    except DAMAGE:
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
            salvage, problem = salvage_chunk(index, body)
            _damaged_while_reading(f, index, block, framing or problem, salvage)
    except OSError as err:
        raise BagError(f"{index.path}: cannot read: {err.strerror or err}") from err
    except struct.error as err:
        raise BagError(f"{index.path}: cannot read a chunk: {why(err)}") from err
    index.verified = True
