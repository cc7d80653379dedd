"""Sample messages for the bag tests: real CDR of standard and physpose_msgs types."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from physpose.bag import BagWriter, WriterOptions
from physpose.interfaces import human_pose, image_from_array, msg_class, serialize
from physpose.qos import DEFAULT, SENSOR_DATA, TRANSIENT_LOCAL, QoS

TOPICS: dict[str, tuple[str, QoS]] = {
    "/chatter": ("std_msgs/msg/String", DEFAULT),
    "/camera/image": ("sensor_msgs/msg/Image", SENSOR_DATA),
    "/pose": ("physpose_msgs/msg/HumanPose", TRANSIENT_LOCAL),
}


@dataclass(frozen=True)
class Sample:
    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


def string_msg(text: str) -> bytes:
    return bytes(serialize(msg_class("std_msgs/msg/String")(data=text)))


def image_msg(i: int, stamp_ns: int, size: tuple[int, int] = (24, 32)) -> bytes:
    h, w = size
    img = ((np.arange(h * w * 3, dtype=np.uint32).reshape(h, w, 3) + i * 7) % 251).astype(np.uint8)
    return bytes(serialize(image_from_array(img, "rgb8", stamp_ns, "camera")))


def pose_msg(i: int, stamp_ns: int) -> bytes:
    msg = human_pose(
        stamp_ns,
        "world",
        ["hip", "knee"],
        np.array([float(i), -1.5, 0.25, 1.0, 0.0, 0.0, 0.0, 0.1 * i, -0.2], dtype=np.float64),
        np.zeros(8, dtype=np.float64),
        ["pelvis"],
        np.array([0.0, 0.0, 1.0], dtype=np.float64),
        value=0.5 * i,
        fail_safe=i % 2 == 1,
        resets=i,
    )
    return bytes(serialize(msg))


def samples(
    count: int = 30,
    start_ns: int = 1_700_000_000_000_000_000,
    period_ns: int = 10_000_000,
    image_size: tuple[int, int] = (24, 32),
) -> list[Sample]:
    """`count` messages per topic, interleaved in time (image and pose slightly after the string)."""
    out: list[Sample] = []
    for i in range(count):
        t = start_ns + i * period_ns
        out.append(Sample("/chatter", TOPICS["/chatter"][0], t, string_msg(f"hello {i}")))
        out.append(Sample("/camera/image", TOPICS["/camera/image"][0], t + 1000, image_msg(i, t, image_size)))
        out.append(Sample("/pose", TOPICS["/pose"][0], t + 2000, pose_msg(i, t)))
    return out


def write_samples(path: Path, items: list[Sample], options: WriterOptions | None = None) -> BagWriter:
    with BagWriter(path, options) as writer:
        for topic, (type_name, qos) in TOPICS.items():
            writer.add_channel(topic, type_name, qos)
        for s in items:
            writer.write(s.topic, s.log_time_ns, s.data, s.log_time_ns + 5)
    return writer


@dataclass(frozen=True)
class RecordSpan:
    """Where one record of an uncompressed chunk lies in the file."""

    opcode: int
    start: int  # file offset of its opcode byte
    end: int  # file offset just past it


def chunk_records(path: Path) -> list[RecordSpan]:
    """The records inside the (uncompressed) chunks of a complete bag, with their file offsets."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
        assert summary is not None
        data = path.read_bytes()
    spans = []
    for ci in summary.chunk_indexes:
        assert ci.compression == ""
        pos = ci.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4 + 8  # record header, fields, records length
        stop = pos + ci.uncompressed_size
        while pos < stop:
            opcode, length = struct.unpack_from("<BQ", data, pos)
            spans.append(RecordSpan(opcode, pos, pos + 9 + length))
            pos += 9 + length
    return spans


def complete_messages(path: Path, cut: int) -> int:
    """How many message records of an uncompressed bag lie wholly within its first `cut` bytes."""
    return sum(1 for r in chunk_records(path) if r.opcode == 0x05 and r.end <= cut)
