"""MCAP records read with every length, offset and count checked before it is used.

A length field is 64 bits (a record, a chunk's data, its uncompressed size) or 32 bits (a string, a map,
a byte array); in a damaged or hostile file it can say anything. Nothing here hands such a number to
`read`, `seek`, a decompressor or an allocation before comparing it with what holds it: the file (or the
section of it), the record's body, or the chunk's decompressed size limit. What does not fit raises
`RecordError` (a ValueError, so the callers' damage handling takes it) naming the record and its offset.

Decompression is bounded too: a chunk's declared uncompressed size is checked against
`MAX_CHUNK_UNCOMPRESSED`, and the output is produced in steps, so that memory follows what the data
really decompresses to, never what a field claims.
"""

from __future__ import annotations

import struct
import zlib
from typing import IO, Any, BinaryIO, TypeVar, cast

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Schema

from physpose.bag.errors import BagError

__all__ = [
    "MAX_CHUNK_UNCOMPRESSED",
    "BoundedBytes",
    "RecordError",
    "chunk_records",
    "decompress_bounded",
    "parse_message",
    "parse_record",
    "read_record",
]

# The decompressed size limit of one chunk. Writers close a chunk at a few MiB (rosbag2 768 KiB, the mcap
# CLI 4 MiB) or after one larger message; a chunk declaring more than this is treated as damaged.
MAX_CHUNK_UNCOMPRESSED = 1 << 30
_STEP = 1 << 20  # decompressed bytes produced at a time
_RECORD = struct.Struct("<BQ")
_MESSAGE_HEAD = 2 + 4 + 8 + 8
_CHUNK_FIXED = struct.Struct("<QQQI")  # start, end, uncompressed size, uncompressed crc
_IN_CHUNK = (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE)

R = TypeVar("R")


class RecordError(BagError, ValueError):
    """A record whose length, offset or count does not fit what holds it (a ValueError too, so the callers'
    damage handling takes it)."""


class BoundedBytes:
    """A record body read as a stream: a read of more than what is left raises before it is made."""

    def __init__(self, data: bytes, what: str) -> None:
        self._data = memoryview(data)
        self._pos = 0
        self._what = what

    def read(self, n: int = -1) -> bytes:
        left = len(self._data) - self._pos
        if n is None or n < 0:
            n = left
        if n > left:
            raise RecordError(f"{self._what}: a length field ({n}) runs past the record ({left} bytes left)")
        out = bytes(self._data[self._pos : self._pos + n])
        self._pos += n
        return out


def _stream(body: bytes, what: str) -> ReadDataStream:
    return ReadDataStream(cast(IO[bytes], BoundedBytes(body, what)))


def parse_record(cls: type[R], body: bytes, what: str, *, exact: bool = False) -> R:
    """`cls.read` (an mcap record class) over `body`, each of its length fields bounded by the body;
    `exact`: the fields must fill the body (else later fields, which newer writers may add, are ignored)."""
    stream = _stream(body, what)
    try:
        record = cast(R, cast(Any, cls).read(stream))
    except RecordError:
        raise
    except (McapError, struct.error, UnicodeDecodeError, EOFError) as err:
        raise RecordError(f"{what}: unreadable ({err or type(err).__name__})") from err
    if exact and stream.count != len(body):
        raise RecordError(f"{what}: its length does not match its fields")
    return record


def parse_message(body: bytes, what: str) -> Message:
    if len(body) < _MESSAGE_HEAD:
        raise RecordError(f"{what}: a message record of {len(body)} bytes is too short")
    try:
        return cast(Message, Message.read(_stream(body, what), len(body)))
    except (McapError, struct.error, EOFError) as err:
        raise RecordError(f"{what}: unreadable ({err or type(err).__name__})") from err


def read_record(f: BinaryIO, pos: int, end: int, what: str) -> tuple[int, bytes]:
    """The opcode and body of the record at byte `pos`, which must end by byte `end` (the end of the
    file or of its section)."""
    if pos < 0 or pos + _RECORD.size > end:
        raise RecordError(f"{what} at byte {pos}: outside the {end} bytes that can hold it")
    f.seek(pos)
    head = f.read(_RECORD.size)
    if len(head) < _RECORD.size:
        raise RecordError(f"{what} at byte {pos}: the file ends inside its header")
    opcode, length = _RECORD.unpack(head)
    if length > end - pos - _RECORD.size:
        raise RecordError(f"{what} at byte {pos}: its length ({length}) runs past byte {end}")
    body = f.read(length)
    if len(body) < length:
        raise RecordError(f"{what} at byte {pos}: the file ends inside it")
    return opcode, body


def decompress_bounded(compression: str, data: bytes, size: int, *, step: int = _STEP) -> tuple[bytes, str]:
    """At most `size` (capped at MAX_CHUNK_UNCOMPRESSED) decompressed bytes of `data`, produced a step at
    a time (`step`: an error loses at most that much), and '' or why decoding stopped. More output than
    `size` is cut off (and reported, except for uncompressed data)."""
    limit = min(size, MAX_CHUNK_UNCOMPRESSED)
    if compression == "":
        return data[:limit], ""
    out = bytearray()
    try:
        if compression == "zstd":
            reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
            while len(out) <= limit:
                piece = reader.read(min(limit + 1 - len(out), step))
                if not piece:
                    break
                out += piece
        elif compression == "lz4":
            decoder = lz4.frame.LZ4FrameDecompressor()
            feed = data
            while len(out) <= limit and not decoder.eof:
                piece = decoder.decompress(feed, max_length=min(limit + 1 - len(out), step))
                feed = b""
                out += piece
                if decoder.needs_input:
                    break
        else:
            return b"", f"unknown compression {compression!r}"
    except (zstandard.ZstdError, RuntimeError, ValueError, EOFError) as err:
        return bytes(out[:limit]), f"{compression} data undecodable after {len(out)} bytes ({err})"
    if len(out) > limit:
        what = "the limit" if size > MAX_CHUNK_UNCOMPRESSED else "its declared size"
        return bytes(out[:limit]), f"{compression} data decompresses past {what} ({limit} bytes)"
    return bytes(out), ""


def _chunk_fields(body: bytes, what: str) -> tuple[int, int, str, bytes]:
    """uncompressed size, crc, compression and records of a complete chunk record body."""
    if len(body) < _CHUNK_FIXED.size + 4:
        raise RecordError(f"{what}: the chunk's header is cut off")
    _, _, size, crc = _CHUNK_FIXED.unpack_from(body)
    pos = _CHUNK_FIXED.size
    (name_length,) = struct.unpack_from("<I", body, pos)
    pos += 4
    if name_length > len(body) - pos - 8:
        raise RecordError(f"{what}: its compression name ({name_length} bytes) runs past the record")
    compression = body[pos : pos + name_length].decode("ascii", "replace")
    pos += name_length
    (records_length,) = struct.unpack_from("<Q", body, pos)
    pos += 8
    if records_length > len(body) - pos:
        raise RecordError(f"{what}: its records ({records_length} bytes) run past the record ({len(body) - pos})")
    if size > MAX_CHUNK_UNCOMPRESSED:
        raise RecordError(f"{what}: its uncompressed size ({size}) is over the limit ({MAX_CHUNK_UNCOMPRESSED})")
    return size, crc, compression, body[pos : pos + records_length]


def chunk_records(body: bytes, what: str) -> tuple[str, list[Schema | Channel | Message]]:
    """The compression and the schema, channel and message records of a complete, sound chunk record;
    raises RecordError when anything in it is damaged (then the caller salvages it)."""
    size, crc, compression, data = _chunk_fields(body, what)
    if compression == "" and len(data) != size:
        raise RecordError(f"{what}: {len(data)} bytes of records where {size} are declared")
    records, problem = decompress_bounded(compression, data, size)
    if problem:
        raise RecordError(f"{what}: {problem}")
    if len(records) != size:
        raise RecordError(f"{what}: {len(records)} of its {size} bytes decompress")
    if crc and zlib.crc32(records) != crc:
        raise RecordError(f"{what}: CRC mismatch")
    out: list[Schema | Channel | Message] = []
    pos, n = 0, len(records)
    while pos < n:
        if pos + _RECORD.size > n:
            raise RecordError(f"{what}: a record at byte {pos} of its data is cut off")
        opcode, length = _RECORD.unpack_from(records, pos)
        if length > n - pos - _RECORD.size:
            raise RecordError(f"{what}: the record at byte {pos} of its data runs past it ({length} bytes)")
        inner = records[pos + _RECORD.size : pos + _RECORD.size + length]
        where = f"{what}, record at byte {pos} of its data"
        if opcode == Opcode.MESSAGE:
            out.append(parse_message(inner, where))
        elif opcode == Opcode.SCHEMA:
            out.append(parse_record(Schema, inner, where))
        elif opcode == Opcode.CHANNEL:
            out.append(parse_record(Channel, inner, where))
        pos += _RECORD.size + length
    return compression, out
