"""Salvaging a damaged or cut-off MCAP chunk: every record in it that can be trusted.

A chunk is one CRC over all of its records, so a single flipped bit or a file cut short would lose
all of them. Instead, the chunk's records are decompressed as far as the codec allows (a truncated
lz4 frame yields its complete 64 KiB blocks, a truncated zstd frame its complete blocks) and walked
one by one:

- a record is kept when its framing (opcode, length) is complete and consistent, and a message's
  channel is known;
- where the chunk's CRC failed (the bytes themselves are suspect), a message must also lie within the
  chunk's time range and its CDR payload must deserialize as its channel's type. A flipped bit that
  leaves a payload deserializable cannot be found (MCAP has no per-message checksum); such a message is
  kept, and the chunk is still reported as damaged;
- after a record that fails, reading resumes at the next position where a valid record starts.

Nothing here raises on bad bytes: what cannot be used is counted instead.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from mcap.opcode import Opcode
from mcap.records import Channel, Message, Schema

from physpose.bag.records import decompress_bounded, parse_message, parse_record

__all__ = ["ChunkHead", "PayloadCheck", "Salvage", "decompress_prefix", "parse_chunk_head", "salvage_records"]

_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_CHUNK_TIMES = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_PIECE = 16 * 1024  # compressed bytes fed to a decoder at a time: an error loses at most this much output
_IN_CHUNK = (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE)


@dataclass(frozen=True)
class ChunkHead:
    """The fixed fields of a chunk record, and the compressed bytes present (all, or a prefix)."""

    start_ns: int
    end_ns: int
    uncompressed_size: int
    uncompressed_crc: int
    compression: str
    records_length: int  # compressed bytes the chunk declares
    data: bytes  # the compressed bytes present: `records_length` of them, or fewer when cut off

    @property
    def cut(self) -> bool:
        return len(self.data) < self.records_length


def parse_chunk_head(body: bytes) -> ChunkHead:
    """The chunk record body `body` (possibly cut short); raises ValueError when even its header is cut."""
    if len(body) < _CHUNK_TIMES.size + 4:
        raise ValueError("the chunk's header is cut off")
    start, end, size, crc = _CHUNK_TIMES.unpack_from(body)
    pos = _CHUNK_TIMES.size
    (name_length,) = struct.unpack_from("<I", body, pos)
    pos += 4
    if name_length > 16 or pos + name_length + 8 > len(body):
        raise ValueError("the chunk's header is cut off or damaged")
    compression = body[pos : pos + name_length].decode("ascii", "replace")
    pos += name_length
    (records_length,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    return ChunkHead(start, end, size, crc, compression, records_length, body[pos : pos + records_length])


def decompress_prefix(compression: str, data: bytes, size: int) -> tuple[bytes, str]:
    """As many of a chunk's uncompressed bytes as decode (at most `size`, and at most the decompressed
    size limit), and '' or why it stopped; output is produced a piece at a time, never sized by `size`."""
    return decompress_bounded(compression, data, size, step=_PIECE)


class PayloadCheck:
    """Whether a message's bytes deserialize as its channel's type (CDR channels only).

    The type comes from the bag's own schema (so a foreign definition is checked as written); where
    that does not build, from the process's type store; a channel with neither is not checked.
    """

    def __init__(self, build: Callable[[Schema], Any | None], fallback: Callable[[], Any]) -> None:
        self._build = build  # schema -> a rosbags type store holding its type, or None
        self._fallback = fallback  # -> the process's rosbags type store (built on first use)
        self._by_channel: dict[int, tuple[Any, str] | None] = {}

    def _for(self, channel: Channel, schemas: Mapping[int, Schema]) -> tuple[Any, str] | None:
        if channel.id in self._by_channel:
            return self._by_channel[channel.id]
        found: tuple[Any, str] | None = None
        schema = schemas.get(channel.schema_id)
        if channel.message_encoding == "cdr" and schema is not None:
            store = self._build(schema)
            if store is None and schema.name in self._fallback().types:
                store = self._fallback()
            found = (store, schema.name) if store is not None else None
        self._by_channel[channel.id] = found
        return found

    def __call__(self, channel: Channel, schemas: Mapping[int, Schema], data: bytes) -> bool:
        target = self._for(channel, schemas)
        if target is None:
            return True  # nothing to check it against
        store, name = target
        from physpose.interfaces.typestore import decode_cdr  # trailing bytes allowed, as rclpy allows them

        try:
            decode_cdr(store, data, name)
        except Exception:  # rosbags raises struct, index, value and its own errors on bad bytes
            return False
        return True


@dataclass
class Salvage:
    """What a walk over a chunk's records kept, and what it could not use."""

    schemas: list[Schema] = field(default_factory=list)
    channels: list[Channel] = field(default_factory=list)
    messages: list[Message] = field(default_factory=list)
    rejected: int = 0  # message records whose framing parsed but whose content failed a check
    skipped_bytes: int = 0  # bytes of records that could not be used
    cut: bool = False  # the bytes end inside a record
    cut_message: bool = False  # ... and that record is a message


def _parse(opcode: int, body: bytes) -> Schema | Channel | Message:
    if opcode == Opcode.MESSAGE:
        return parse_message(body, "message record")
    if opcode == Opcode.SCHEMA:
        return parse_record(Schema, body, "record", exact=True)
    return parse_record(Channel, body, "record", exact=True)


class _Walk:
    def __init__(
        self,
        data: bytes,
        *,
        suspect: bool,
        channels: Mapping[int, Channel],
        schemas: Mapping[int, Schema],
        time_range: tuple[int, int] | None,
        check: PayloadCheck | None,
    ) -> None:
        self.data = data
        self.suspect = suspect
        self.channels = dict(channels)
        self.schemas = dict(schemas)
        self.time_range = time_range if time_range and time_range[0] <= time_range[1] else None
        self.check = check

    def record_at(self, pos: int, resyncing: bool = False) -> tuple[Schema | Channel | Message, int] | None:
        """The trusted record starting at `pos` and its end, or None. A position found by searching
        (`resyncing`) must also be followed by another record or by the end of the data.
        """
        data = self.data
        if pos + _RECORD.size > len(data):
            return None
        opcode, length = _RECORD.unpack_from(data, pos)
        end = pos + _RECORD.size + length
        if opcode not in _IN_CHUNK or end > len(data):
            return None
        if opcode == Opcode.MESSAGE:
            if length < _MESSAGE.size:
                return None
            channel_id, _, log_time, _ = _MESSAGE.unpack_from(data, pos + _RECORD.size)
            channel = self.channels.get(channel_id)
            if channel is None:
                return None
            if self.suspect:
                if self.time_range is not None and not self.time_range[0] <= log_time <= self.time_range[1]:
                    return None
                payload = data[pos + _RECORD.size + _MESSAGE.size : end]
                if self.check is not None and not self.check(channel, self.schemas, payload):
                    return None
        try:
            record = _parse(opcode, data[pos + _RECORD.size : end])
        except Exception:  # struct, unicode, EndOfFile: not a record after all
            return None
        if resyncing and end < len(data) and data[end] not in _IN_CHUNK:
            return None
        return record, end

    def resync(self, pos: int) -> int:
        """The next position after `pos` where a trusted record starts (or the end of the data)."""
        data = self.data
        candidates = [i for i in (data.find(bytes([op]), pos) for op in _IN_CHUNK) if i >= 0]
        while candidates:
            i = min(candidates)
            if self.record_at(i, resyncing=True) is not None:
                return i
            candidates = [c for c in candidates if c != i]
            nxt = data.find(data[i : i + 1], i + 1)
            if nxt >= 0:
                candidates.append(nxt)
        return len(data)


def salvage_records(
    data: bytes,
    *,
    complete: bool,
    suspect: bool,
    channels: Mapping[int, Channel],
    schemas: Mapping[int, Schema],
    time_range: tuple[int, int] | None = None,
    check: PayloadCheck | None = None,
) -> Salvage:
    """Walks a chunk's uncompressed records `data`.

    `complete`: `data` is all of the chunk (else it ends where the decoder or the file stopped, and a
    record running past it is the one cut off). `suspect`: the bytes failed their CRC, so messages are
    checked (time range, payload) before they are kept. Schemas and channels found are used for the
    records after them.
    """
    walk = _Walk(data, suspect=suspect, channels=channels, schemas=schemas, time_range=time_range, check=check)
    out = Salvage()
    pos, n = 0, len(data)
    while pos < n:
        found = walk.record_at(pos)
        if found is None:
            if pos + _RECORD.size > n or _RECORD.unpack_from(data, pos)[1] + pos + _RECORD.size > n:
                if not complete and (not suspect or data[pos] in _IN_CHUNK):
                    out.cut = True  # the end of what decoded cuts this record off
                    out.cut_message = data[pos] == Opcode.MESSAGE
                    out.skipped_bytes += n - pos
                    break
            elif data[pos] == Opcode.MESSAGE:
                out.rejected += 1
            nxt = walk.resync(pos + 1)
            out.skipped_bytes += nxt - pos
            pos = nxt
            continue
        record, end = found
        if isinstance(record, Schema):
            walk.schemas[record.id] = record
            out.schemas.append(record)
        elif isinstance(record, Channel):
            walk.channels[record.id] = record
            out.channels.append(record)
        else:
            out.messages.append(record)
        pos = end
    return out
