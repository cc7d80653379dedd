"""The generated CDR of the flat loanable types (physpose.interfaces.flatcdr) against rosbags: the same messages
from the same bytes, the same prefix bytes, and malformed bytes refused as rosbags refuses them."""

from __future__ import annotations

import random
import struct
from typing import Any

import numpy as np
import pytest

from physpose.interfaces import InterfaceError, deserialize, msg_class, serialize, time_from_ns
from physpose.interfaces.flatcdr import flat_decoder, flat_prefix_encoder, write_prefix
from physpose.interfaces.loaned import loan_layout
from physpose.interfaces.typestore import decode_cdr, typestore

FLAT = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage", "physpose_msgs/msg/OpticalFlow")
WORDS = ["", "a", "ab", "abc", "cam0_optical_frame", "bgr8", "jpeg", "dis", "Zürich ✓", "x" * 37]


def header(rng: random.Random) -> Any:
    stamp = time_from_ns(rng.randrange(0, 2**31 * 10**9))
    return msg_class("std_msgs/msg/Header")(stamp=stamp, frame_id=rng.choice(WORDS))


def sample(type_name: str, rng: random.Random, count: int) -> Any:
    if type_name == "sensor_msgs/msg/Image":
        return msg_class(type_name)(
            header=header(rng),
            height=rng.randrange(2**32),
            width=rng.randrange(2**32),
            encoding=rng.choice(WORDS),
            is_bigendian=rng.randrange(256),
            step=rng.randrange(2**32),
            data=np.frombuffer(rng.randbytes(count), np.uint8),
        )
    if type_name == "sensor_msgs/msg/CompressedImage":
        return msg_class(type_name)(
            header=header(rng), format=rng.choice(WORDS), data=np.frombuffer(rng.randbytes(count), np.uint8)
        )
    return msg_class(type_name)(
        header=header(rng),
        previous_stamp=time_from_ns(rng.randrange(2**31 * 10**9)),
        image_width=rng.randrange(2**32),
        image_height=rng.randrange(2**32),
        grid_width=rng.randrange(2**32),
        grid_height=rng.randrange(2**32),
        method=rng.choice(WORDS),
        flow=np.array([rng.uniform(-9, 9) for _ in range(count)], np.float32),
    )


def rosbags_encode(msg: Any, type_name: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, type_name))


def rosbags_decode(data: bytes, type_name: str) -> Any:
    """rosbags' generated decoder; bytes after the message are ignored, as rclpy ignores them (issue 23)."""
    return decode_cdr(typestore(), memoryview(data), type_name)


def same(a: Any, b: Any) -> bool:
    if hasattr(a, "__dataclass_fields__"):
        return type(a) is type(b) and all(same(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b)
    return type(a) is type(b) and a == b


@pytest.mark.parametrize("type_name", FLAT)
def test_the_generated_code_agrees_with_rosbags(type_name: str) -> None:
    assert flat_decoder(type_name) is not None and flat_prefix_encoder(type_name) is not None
    rng = random.Random(7)
    layout = loan_layout(type_name)
    assert layout is not None
    for _ in range(200):
        count = rng.choice([0, 1, 2, 3, 5, 64, 1001])
        msg = sample(type_name, rng, count)
        data = bytes(serialize(msg, type_name))
        assert data == rosbags_encode(msg, type_name)
        ours = deserialize(data, type_name)
        assert same(ours, rosbags_decode(data, type_name)) and same(ours, msg)
        assert not getattr(ours, layout.field).flags.writeable  # a view of the bytes, as rosbags gives
        # the prefix, written into a loan-like buffer, ends where the array begins and is rosbags' bytes
        empty = type(msg)(
            **{f: getattr(msg, f) for f in msg.__dataclass_fields__ if f != layout.field},
            **{layout.field: np.empty(0, layout.dtype)},
        )
        expected = rosbags_encode(empty, type_name)[:-4] + struct.pack("<I", count)
        out = np.zeros(layout.buffer_bytes(count), np.uint8)
        start = write_prefix(out, empty, layout, count)
        assert bytes(out[start : layout.reserve]) == expected
        out[layout.reserve :] = np.frombuffer(getattr(msg, layout.field).tobytes(), np.uint8)
        assert bytes(out[start:]) == data  # the whole loan is the message's CDR


@pytest.mark.parametrize("type_name", FLAT)
def test_malformed_bytes_are_refused_as_rosbags_refuses_them(type_name: str) -> None:
    rng = random.Random(3)
    data = bytes(serialize(sample(type_name, rng, 9), type_name))
    cases = [data[:n] for n in range(4, len(data))]  # every truncation
    cases += [data + b"\0" * 4, data[:8] + b"\xff\xff\xff\x7f" + data[12:]]  # trailing bytes; a huge length
    flipped = bytearray(data)
    flipped[len(data) - 9 - 4 - 1] ^= 0xFF  # around the last string's terminator and the length
    cases.append(bytes(flipped))
    for case in cases:
        try:
            expected: Any = rosbags_decode(case, type_name)
        except Exception:
            expected = None
        if expected is None:
            with pytest.raises(InterfaceError):
                deserialize(case, type_name)
        else:
            assert same(deserialize(case, type_name), expected)


def test_serialize_takes_any_array_rosbags_takes() -> None:
    """Not a 1-D array of the field's dtype (a strided view, another dtype): the same bytes as rosbags."""
    rng = random.Random(5)
    msg = sample(FLAT[0], rng, 16)
    msg.data = np.arange(32, dtype=np.uint8)[::2]  # not contiguous
    assert bytes(serialize(msg, FLAT[0])) == rosbags_encode(msg, FLAT[0])
    flow = sample(FLAT[2], rng, 6)
    flow.flow = np.arange(6, dtype=np.float64)  # rosbags casts, or refuses: both paths alike
    try:
        expected: Any = rosbags_encode(flow, FLAT[2])
    except Exception:
        expected = None
    if expected is None:
        with pytest.raises(InterfaceError):
            serialize(flow, FLAT[2])
    else:
        assert bytes(serialize(flow, FLAT[2])) == expected


def test_types_that_are_not_flat_keep_rosbags() -> None:
    assert flat_decoder("sensor_msgs/msg/CameraInfo") is None  # arrays before its end
    assert flat_decoder("std_msgs/msg/String") is None  # no array at its end
    assert flat_decoder("no_such/msg/Type") is None
    big_endian = bytearray(serialize(sample(FLAT[0], random.Random(1), 4), FLAT[0]))
    big_endian[1] = 0  # rosbags reads it (as big endian); the generated code is little endian only
    with pytest.raises(InterfaceError):
        deserialize(bytes(big_endian), FLAT[0])  # little-endian bytes read as big endian: garbage lengths


def test_a_bad_field_is_an_interface_error() -> None:
    msg = sample(FLAT[0], random.Random(2), 4)
    layout = loan_layout(FLAT[0])
    assert layout is not None
    msg.height = -1
    with pytest.raises(InterfaceError, match="cannot serialize"):
        write_prefix(np.zeros(layout.buffer_bytes(4), np.uint8), msg, layout, 4)
    msg.height, msg.encoding = 1, "e" * 600  # longer than a loan's reserve
    with pytest.raises(InterfaceError, match="more than a loan"):
        write_prefix(np.zeros(layout.buffer_bytes(4), np.uint8), msg, layout, 4)


@pytest.mark.parametrize(
    "type_name",
    ["physpose_msgs/msg/PoseForecast", "physpose_msgs/msg/AgentTrajectories", "physpose_msgs/msg/SafetyDecision"],
)
def test_loanable_types_that_are_not_flat_write_rosbags_prefix(type_name: str) -> None:
    """write_prefix's rosbags branch: the loan of a type with sequences before its last array."""
    layout = loan_layout(type_name)
    assert layout is not None and flat_prefix_encoder(type_name) is None
    msg = layout.new_message(np.empty(0, layout.dtype))
    if hasattr(msg, "header"):
        msg.header.frame_id = "odd_len"
    expected = rosbags_encode(msg, type_name)[:-4] + struct.pack("<I", 7)
    out = np.full(layout.buffer_bytes(7), 0xAB, np.uint8)  # garbage where the padding goes: zeroed
    start = write_prefix(out, msg, layout, 7)
    assert bytes(out[start : layout.reserve]) == expected
