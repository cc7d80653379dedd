"""The linear scan of an MCAP file whose summary cannot be used: record by record from the header to
DataEnd or to the end of what is usable, every chunk decompressed and CRC-checked on the way.

A damaged chunk or record whose framing is intact is salvaged or skipped and noted; garbage between
records is skipped up to the next plausible chunk; a record cut off by the end of the file ends the scan.
"""

from __future__ import annotations

import contextlib
import struct
from typing import Any, BinaryIO

from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema

from physpose.bag.index_model import (
    DAMAGE,
    RECORD_HEADER,
    Block,
    McapIndex,
    expected_counts,
    note_damage,
    note_message,
    salvage_chunk,
    why,
)
from physpose.bag.model import Damage
from physpose.bag.records import chunk_records, parse_message, parse_record
from physpose.bag.recovery import parse_chunk_head

__all__ = ["message_index_offsets", "scan_data"]


def _valid_opcode(opcode: int) -> bool:
    """Opcodes of the MCAP spec (0x01-0x0F) and the private range (0x80-0xFF); the rest is garbage."""
    return 0x01 <= opcode <= 0x0F or opcode >= 0x80


def message_index_offsets(f: BinaryIO, pos: int, size: int) -> tuple[int, ...]:
    """Offsets of the MessageIndex records that start at `pos` (they follow their chunk)."""
    found = []
    while pos + RECORD_HEADER.size <= size:
        f.seek(pos)
        opcode, length = RECORD_HEADER.unpack(f.read(RECORD_HEADER.size))
        if opcode != Opcode.MESSAGE_INDEX or pos + RECORD_HEADER.size + length > size:
            break
        found.append(pos)
        pos += RECORD_HEADER.size + length
    return tuple(found)


def _looks_like_chunk(f: BinaryIO, pos: int, size: int) -> bool:
    f.seek(pos)
    head = f.read(RECORD_HEADER.size + 64)
    if len(head) < RECORD_HEADER.size or head[0] != Opcode.CHUNK:
        return False
    _, length = RECORD_HEADER.unpack_from(head)
    if pos + RECORD_HEADER.size + length > size:
        return False
    try:
        chunk = parse_chunk_head(head[RECORD_HEADER.size :])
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


def scan_data(f: BinaryIO, index: McapIndex, pos: int) -> None:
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
        if pos + RECORD_HEADER.size > size:
            index.problem = f"the file ends inside the record at byte {pos} ({size} bytes)"
            opcode = f.read(1)[0]
            if opcode in (Opcode.CHUNK, Opcode.MESSAGE):
                kind = "chunk" if opcode == Opcode.CHUNK else "message record"
                index.damage.append(Damage(str(index.path), pos, f"{kind} cut off by the end of the file", 0, 1, False))
            return
        opcode, length = RECORD_HEADER.unpack(f.read(RECORD_HEADER.size))
        end = pos + RECORD_HEADER.size + length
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
            nxt = _next_chunk(f, pos + RECORD_HEADER.size - 1, size)  # after this record's header
            if nxt is not None:  # a damaged length field: go on with the next chunk
                what = f"the record at byte {pos} (type {opcode:#04x}): its length ({length}) runs past the file"
                if opcode == Opcode.CHUNK:
                    f.seek(pos + RECORD_HEADER.size)
                    body = f.read(nxt - pos - RECORD_HEADER.size)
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
                f.seek(pos + RECORD_HEADER.size)
                _scan_chunk(f, index, pos, f.read(size - pos - RECORD_HEADER.size), cut=True)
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
            except DAMAGE as err:
                index.skipped.append(f"the record at byte {pos} is damaged ({why(err)})")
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
        note_message(index, message)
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
            note_message(index, record)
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
        except DAMAGE:
            records = None
    indexes: tuple[int, ...] = ()
    if records is None:
        salvage, problem = salvage_chunk(index, body)
        records = [*salvage.schemas, *salvage.channels, *salvage.messages]
        end = pos + RECORD_HEADER.size + len(body)
        indexes = () if cut else message_index_offsets(f, end, index.size)
        note_damage(index, pos, framing or problem, salvage, expected_counts(f, indexes, index.size))
        with contextlib.suppress(ValueError):
            index.compressions.add(parse_chunk_head(body).compression)
        # schemas and channels first: a message is kept only when its channel is known
        records = sorted(records, key=lambda r: isinstance(r, Message))
    ids, start, end_ns = _add_chunk_records(index, records)
    if start >= 0:
        index.blocks.append(Block(pos, start, end_ns, frozenset(ids), cut=cut, message_indexes=indexes, length=room))
