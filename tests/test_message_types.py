"""The typed message classes: generated from msgs/, committed, and the classes the type store decodes into."""

from __future__ import annotations

import dataclasses
from importlib import import_module

import numpy as np
import pytest
from rosbags.typesys import get_types_from_msg

import physpose.interfaces.messages as messages
from physpose.interfaces import InterfaceError, deserialize, msg_class, serialize, typestore
from physpose.interfaces.generate import PACKAGE, STANDARD_TYPES, generate, main, project_types
from physpose.interfaces.messages import Header, HumanPoses, Image, Keypoints2D, Time
from physpose.interfaces.typestore import Ros2Typestore, _use_generated_classes


def test_regenerating_gives_the_committed_package() -> None:
    files = generate()
    assert sorted(path.name for path in PACKAGE.glob("*.py")) == sorted(files), "a file is missing or not generated"
    for name, text in files.items():
        assert (PACKAGE / name).read_text() == text, f"{name}: run python -m physpose.interfaces.generate"
    assert main(["--check"]) == 0


def test_the_package_is_one_module_per_ros_package_each_under_600_lines() -> None:
    packages = {name.split("/", 1)[0] for name in project_types()}
    assert set(generate()) == {"__init__.py", *(f"{package}.py" for package in packages)}
    for path in PACKAGE.glob("*.py"):
        assert len(path.read_text().splitlines()) < 600, path.name
    assert messages.Keypoints2D.__module__ == "physpose.interfaces.messages.physpose_msgs"


def test_every_type_of_msgs_and_every_standard_type_used_has_a_class_with_its_name() -> None:
    names = set(project_types()) | set(STANDARD_TYPES)
    for name in names:
        cls = getattr(messages, name.rsplit("/", 1)[-1])
        assert isinstance(cls, type) and dataclasses.is_dataclass(cls) and getattr(cls, "__msgtype__", None) == name
        assert msg_class(name) is cls  # the store decodes into the generated class


def test_a_typed_message_round_trips_through_cdr_as_its_class() -> None:
    stamp = Time(sec=3, nanosec=5)
    msg = Keypoints2D(
        header=Header(stamp=stamp, frame_id="cam"),
        keypoint_names=["nose"],
        num_people=1,
        keypoints=np.zeros(3, np.float32),
        boxes=np.zeros(4, np.float32),
        scores=np.ones(1, np.float32),
        track_ids=np.array([7], np.int32),
        image_width=640,
        image_height=480,
    )
    back = deserialize(serialize(msg), "physpose_msgs/msg/Keypoints2D")
    assert isinstance(back, Keypoints2D) and back.header.frame_id == "cam" and list(back.track_ids) == [7]
    assert msg_class("sensor_msgs/msg/Image") is Image
    assert HumanPoses.__msgtype__ == "physpose_msgs/msg/HumanPoses"


def test_a_definition_that_differs_from_the_generated_module_is_refused() -> None:
    store = Ros2Typestore(import_module("rosbags.typesys.stores.ros2_jazzy"))
    types = dict(project_types())
    types.update(get_types_from_msg("std_msgs/Header header\nstring method\n", "physpose_msgs/msg/OpticalFlow"))
    store.register(types)
    with pytest.raises(InterfaceError, match=r"messages/ is stale for physpose_msgs/msg/OpticalFlow"):
        _use_generated_classes(store)
    assert typestore().types["physpose_msgs/msg/OpticalFlow"] is messages.OpticalFlow
