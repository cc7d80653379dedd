"""COBS, CRC and frames: published vectors, the reference decoder against the library, and resynchronization."""

from __future__ import annotations

import random

import pytest

from physpose.serial_bridge import (
    MAX_ENCODED,
    MAX_PAYLOAD,
    FrameDecoder,
    SerialBridgeError,
    cobs_decode,
    cobs_encode,
    crc16,
    decode_frame,
    encode_frame,
    max_encoded_size,
    reference,
)

R254 = bytes(range(1, 255))
# (data, encoding without the 0x00 delimiter): the examples of the COBS article (Cheshire & Baker, Wikipedia)
VECTORS = [
    (b"\x00", b"\x01\x01"),
    (b"\x00\x00", b"\x01\x01\x01"),
    (b"\x00\x11\x00", b"\x01\x02\x11\x01"),
    (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
    (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
    (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
    (R254, b"\xff" + R254),
    (b"\x00" + R254, b"\x01\xff" + R254),
    (R254 + b"\xff", b"\xff" + R254 + b"\x02\xff"),
    (bytes(range(2, 256)) + b"\x00", b"\xff" + bytes(range(2, 256)) + b"\x01\x01"),
    (bytes(range(3, 256)) + b"\x00\x01", b"\xfe" + bytes(range(3, 256)) + b"\x02\x01"),
]


@pytest.mark.parametrize(("data", "encoded"), VECTORS)
def test_cobs_vectors(data: bytes, encoded: bytes) -> None:
    assert cobs_encode(data) == encoded
    assert cobs_decode(encoded) == data
    assert len(encoded) <= max_encoded_size(len(data))


def test_cobs_refuses_zeros_and_truncation() -> None:
    with pytest.raises(SerialBridgeError, match="zero byte inside the run at offset 0") as info:
        cobs_decode(b"\x03\x11\x00")
    assert info.value.reason == "cobs"
    with pytest.raises(SerialBridgeError, match="zero byte at offset 2"):
        cobs_decode(b"\x02\x11\x00")
    with pytest.raises(SerialBridgeError, match="passes the end"):
        cobs_decode(b"\x05\x11\x22")


def test_crc_check_value() -> None:
    assert crc16(b"123456789") == 0x29B1  # CRC-16/CCITT-FALSE's catalogue check value
    assert reference.crc16_ccitt_false(b"123456789", 9) == 0x29B1


def random_payload(rng: random.Random, size: int) -> bytes:
    return bytes(rng.choice([0, 0, 1, 0xFF, rng.randrange(256)]) for _ in range(size))


def test_frames_round_trip_and_match_the_reference() -> None:
    rng = random.Random(3)
    for size in [0, 1, 245, 246, 247, 253, 254, 255, 500, 1016, 1017, MAX_PAYLOAD]:
        for _ in range(4):
            payload = random_payload(rng, size)
            kind, seq = rng.randrange(256), rng.randrange(256)
            wire = encode_frame(kind, seq, payload)
            assert wire.endswith(b"\x00") and b"\x00" not in wire[:-1] and len(wire) - 1 <= MAX_ENCODED
            assert reference.encode(kind, seq, payload) == wire
            frame = decode_frame(wire[:-1])
            assert (frame.type, frame.sequence, frame.payload) == (kind, seq, payload)
            assert reference.decode(wire[:-1]) == (kind, seq, payload)


def test_oversized_payloads_are_refused() -> None:
    with pytest.raises(SerialBridgeError, match="over the 1024-byte limit"):
        encode_frame(1, 0, bytes(MAX_PAYLOAD + 1))
    assert reference.encode(1, 0, bytes(MAX_PAYLOAD + 1)) is None


def test_every_damaged_frame_is_rejected_by_both_decoders() -> None:
    rng = random.Random(4)
    wire = encode_frame(0x20, 9, random_payload(rng, 48))[:-1]
    damaged = [wire[:n] for n in range(len(wire))]  # truncations
    for i in range(len(wire)):
        for bit in range(8):
            flipped = bytearray(wire)
            flipped[i] ^= 1 << bit
            damaged.append(bytes(flipped))
    rejected = 0
    for data in damaged:
        try:
            decode_frame(data)
            ours = True
        except SerialBridgeError:
            ours = False
        assert ours == (reference.decode(data) is not None), data.hex()
        rejected += not ours
    assert rejected == len(damaged)  # CRC-16 catches every single-bit error and every truncation here


def test_header_errors_have_reasons() -> None:
    raw = bytes([2, 0x20, 0, 0, 0, 0])  # version 2
    wire = cobs_encode(raw + crc16(raw).to_bytes(2, "little"))
    with pytest.raises(SerialBridgeError, match="frame version 2") as info:
        decode_frame(wire)
    assert info.value.reason == "version"
    raw = bytes([1, 0x20, 0, 0, 5, 0]) + b"abc"  # says 5 payload bytes, has 3
    with pytest.raises(SerialBridgeError, match="header says 5 payload bytes, frame has 3") as info:
        decode_frame(cobs_encode(raw + crc16(raw).to_bytes(2, "little")))
    assert info.value.reason == "length"
    with pytest.raises(SerialBridgeError, match="shorter than a header") as info:
        decode_frame(cobs_encode(b"\x01\x02\x03"))
    assert info.value.reason == "short"


def test_stream_decoder_resynchronizes_after_garbage_and_partial_frames() -> None:
    rng = random.Random(5)
    frames = [encode_frame(0x20, i, random_payload(rng, 48)) for i in range(7)]
    stream = (
        b"\x13\x37noise"
        + frames[0]  # noise without a delimiter merges with the next frame: both lost
        + frames[1]
        + frames[2][:20]
        + b"\x00"  # the device reset halfway through a frame and sent 0x00 on booting
        + frames[3]
        + bytes(rng.randrange(1, 256) for _ in range(3000))
        + b"\x00\x00\x00"  # a burst without delimiters
        + frames[4][:-1]
        + frames[5]  # frame 4 lost its delimiter: it merges with 5 and both fail
        + frames[6]
    )
    decoder = FrameDecoder()
    got = []
    cuts = sorted(rng.sample(range(1, len(stream)), 40))
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):  # the port returns arbitrary pieces
        got += decoder.feed(stream[a:b])
    assert [f.sequence for f in got] == [1, 3, 6]
    assert decoder.frames == 3
    assert decoder.errors["too_long"] == 1  # the burst, dropped once, up to its delimiter
    assert sum(decoder.errors.values()) == 4  # noise + 0, the partial 2, the burst, 4 + 5
    assert decoder.lost == 3  # 2 between 1 and 3, 4 and 5 between 3 and 6


def test_byte_at_a_time_and_sequence_wrap() -> None:
    decoder = FrameDecoder()
    got = []
    for seq in (254, 255, 0, 3):
        for byte in encode_frame(0x01, seq, b"\x00\x00\x00\x00\x00\x00\x00\x01"):
            got += decoder.feed(bytes([byte]))
    assert [f.sequence for f in got] == [254, 255, 0, 3]
    assert decoder.lost == 2 and not decoder.errors
    decoder.reset()
    got = decoder.feed(encode_frame(0x01, 100, b""))
    assert len(got) == 1 and decoder.lost == 2  # after a reset the next sequence starts afresh
