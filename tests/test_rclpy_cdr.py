"""physpose's CDR against real ROS 2's: what rclpy's `serialize_message` produced decodes to the same fields.

tests/fixtures/rclpy/messages.jsonl was written by tests/fixtures/rclpy/rclpy_messages.py with the Kilted
rclpy wheels from PyPI (Fast DDS): 20 messages of each of 24 types (the first of each all defaults, so empty
sequences, which rclpy pads to 8 bytes), and the RIHS01 hashes of ROS 2's type description files. The live
test regenerates them with another seed where a Python with rclpy is given (PHYSPOSE_RCLPY_PYTHON, or rclpy
importable here) and skips with a message otherwise.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from physpose.interfaces import InterfaceError, deserialize, msg_class, serialize, type_hash, typestore
from physpose.interfaces.dicts import message_to_dict

FIXTURES = Path(__file__).parent / "fixtures" / "rclpy"
GENERATOR = FIXTURES / "rclpy_messages.py"
TYPES = 24  # message types the generator writes


def _lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _same(ours: Any, theirs: Any) -> bool:
    if isinstance(theirs, dict):
        if not isinstance(ours, dict):
            return False
        mine = {k.rstrip("_"): v for k, v in ours.items() if not k.isupper()}  # rosbags lists constants too
        return mine.keys() == theirs.keys() and all(_same(mine[k], v) for k, v in theirs.items())
    if isinstance(theirs, list):
        return isinstance(ours, list) and len(ours) == len(theirs) and all(map(_same, ours, theirs))
    if isinstance(theirs, float):
        return isinstance(ours, int | float) and (ours == theirs or (math.isnan(ours) and math.isnan(theirs)))
    if isinstance(theirs, bool):
        return ours is theirs or ours == theirs
    return bool(ours == theirs)


def _check_messages(lines: list[dict[str, Any]]) -> int:
    checked = 0
    for line in lines:
        if "type" not in line:
            continue
        data = bytes.fromhex(line["cdr"])
        msg = deserialize(data, line["type"])
        fields = message_to_dict(msg, max_items=None)
        assert _same(fields, line["fields"]), (line["type"], fields, line["fields"])
        again = deserialize(serialize(msg, line["type"]), line["type"])  # and physpose's own bytes say the same
        assert _same(message_to_dict(again, max_items=None), line["fields"]), line["type"]
        checked += 1
    return checked


def _check_hashes(lines: list[dict[str, Any]]) -> int:
    known = typestore().types
    pairs = [(x["hash_of"], x["rihs01"]) for x in lines if "hash_of" in x and x["hash_of"] in known]
    wrong = [name for name, digest in pairs if type_hash(name) != digest]
    assert not wrong, f"RIHS01 hashes that differ from ROS 2's: {wrong}"
    return len(pairs)


def test_every_message_rclpy_serialized_decodes_to_the_same_fields() -> None:
    lines = _lines(FIXTURES / "messages.jsonl")
    assert _check_messages(lines) == TYPES * 20


def test_type_hashes_are_those_of_ros2_type_descriptions() -> None:
    assert _check_hashes(_lines(FIXTURES / "messages.jsonl")) >= 100  # Char among them
    assert type_hash("std_msgs/msg/Char") == "RIHS01_3ad2d04dd29ba19d04b16659afa3ccaedd691914b02a64e82e252f2fa6a586a9"


def test_trailing_bytes_after_a_complete_message_are_ignored_as_rclpy_ignores_them() -> None:
    # what serialize_message gives for an empty Float64MultiArray: the empty sequence padded to 8 bytes
    empty = bytes.fromhex("0001000000000000000000000000000079000000")
    assert deserialize(empty, "std_msgs/msg/Float64MultiArray").data.size == 0
    # a JointState whose reported size runs 4-8 bytes past the content (the padding left as rclpy leaves it)
    state = msg_class("sensor_msgs/msg/JointState")(
        header=msg_class("std_msgs/msg/Header")(
            stamp=msg_class("builtin_interfaces/msg/Time")(sec=1, nanosec=2), frame_id="f"
        ),
        name=["a"],
        position=np.array([1.5]),
        velocity=np.array([], dtype=np.float64),
        effort=np.array([], dtype=np.float64),
    )
    data = serialize(state)
    for extra in range(1, 9):
        got = deserialize(data + bytes([0x6A]) * extra, "sensor_msgs/msg/JointState")
        assert got.name == ["a"] and got.position.tolist() == [1.5] and got.effort.size == 0
    with pytest.raises(InterfaceError):  # a message cut short is still refused
        deserialize(data[:-5], "sensor_msgs/msg/JointState")


def test_byte_is_unsigned_both_ways() -> None:
    status = msg_class("diagnostic_msgs/msg/DiagnosticStatus")
    msg = status(level=200, name="n", message="", hardware_id="", values=[])
    data = serialize(msg)
    assert data[4] == 200 and deserialize(data, "diagnostic_msgs/msg/DiagnosticStatus").level == 200
    for value in (0x80, 0xFF):
        raw = bytes([0, 1, 0, 0, value])
        assert deserialize(raw, "std_msgs/msg/Byte").data == value
    array = msg_class("std_msgs/msg/ByteMultiArray")(
        layout=msg_class("std_msgs/msg/MultiArrayLayout")(dim=[], data_offset=0), data=np.array([0, 200, 255], np.uint8)
    )
    back = deserialize(serialize(array), "std_msgs/msg/ByteMultiArray")
    assert back.data.tolist() == [0, 200, 255]
    with pytest.raises(InterfaceError):
        serialize(status(level=-1, name="", message="", hardware_id="", values=[]))


def _rclpy_python() -> str | None:
    given = os.environ.get("PHYSPOSE_RCLPY_PYTHON")
    if given:
        return given
    return sys.executable if importlib.util.find_spec("rclpy") is not None else None


def test_fresh_rclpy_output_decodes_to_the_same_fields(tmp_path: Path) -> None:
    python = _rclpy_python()
    if python is None:
        pytest.skip(
            "rclpy is not installed here: set PHYSPOSE_RCLPY_PYTHON to a Python with the ROS 2 wheels "
            "(pip install ros-kilted-rclpy ros-kilted-sensor-msgs ros-kilted-diagnostic-msgs "
            "ros-kilted-visualization-msgs ros-kilted-rmw-fastrtps-cpp) to check against fresh rclpy output"
        )
    out = tmp_path / "fresh.jsonl"
    subprocess.run([python, str(GENERATOR), str(out), "--seed", "7"], check=True, timeout=120)
    lines = _lines(out)
    assert _check_messages(lines) == TYPES * 20 and _check_hashes(lines) >= 100
