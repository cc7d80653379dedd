import struct

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from physpose import interfaces as I
from physpose.resources import share_dir


def _cdr_string(text: str) -> bytes:
    raw = text.encode() + b"\0"
    return struct.pack("<I", len(raw)) + raw


def _pad(buf: bytes, align: int) -> bytes:
    return buf + b"\0" * (-(len(buf) - 4) % align)  # alignment counts from after the 4-byte header


def test_std_string_matches_hand_packed_cdr() -> None:
    msg = I.msg_class("std_msgs/msg/String")(data="hi")
    assert bytes(I.serialize(msg)) == b"\x00\x01\x00\x00" + _cdr_string("hi")


def test_custom_type_matches_hand_packed_cdr() -> None:
    flow = np.arange(12, dtype=np.float32)
    msg = I.msg_class("physpose_msgs/msg/OpticalFlow")(
        header=I.header(5_000_000_123, "cam"),
        previous_stamp=I.time_from_ns(4_966_666_790),
        image_width=640,
        image_height=480,
        grid_width=3,
        grid_height=2,
        method="dis_fast",
        flow=flow,
    )
    expected = b"\x00\x01\x00\x00" + struct.pack("<iI", 5, 123) + _cdr_string("cam")
    expected = _pad(expected, 4) + struct.pack("<iI", 4, 966_666_790) + struct.pack("<4I", 640, 480, 3, 2)
    expected += _cdr_string("dis_fast")
    expected = _pad(expected, 4) + struct.pack("<I", 12) + flow.tobytes()
    assert bytes(I.serialize(msg)) == expected


def test_custom_types_equal_an_independently_built_store() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    path = share_dir() / "msgs" / "HumanPose.msg"
    store.register(get_types_from_msg(path.read_text(), "physpose_msgs/msg/HumanPose"))
    ours = I.msg_class("physpose_msgs/msg/HumanPose")
    theirs = store.types["physpose_msgs/msg/HumanPose"]
    fields = {
        "joint_names": ["a"],
        "qpos": np.ones(8),
        "qvel": np.zeros(7),
        "body_names": ["pelvis"],
        "body_positions": np.ones(3),
        "value": 0.5,
        "fail_safe": True,
        "resets": 2,
        "failing": True,
    }
    pose = I.message_from_dict("geometry_msgs/msg/Pose", {"position": {"z": 0.9}, "orientation": {"w": 1.0}})
    wrench = I.message_from_dict("geometry_msgs/msg/Wrench", {"force": {"z": 50.0}, "torque": {"x": -3.0}})
    a = ours(header=I.header(1, "world"), root_pose=pose, residual=wrench, **fields)
    theirs_pose = store.types["geometry_msgs/msg/Pose"](
        position=store.types["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.9),
        orientation=store.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    theirs_header = store.types["std_msgs/msg/Header"](
        stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=1), frame_id="world"
    )
    vec = store.types["geometry_msgs/msg/Vector3"]
    theirs_wrench = store.types["geometry_msgs/msg/Wrench"](
        force=vec(x=0.0, y=0.0, z=50.0), torque=vec(x=-3.0, y=0.0, z=0.0)
    )
    b = theirs(header=theirs_header, root_pose=theirs_pose, residual=theirs_wrench, **fields)
    assert bytes(I.serialize(a)) == bytes(store.serialize_cdr(b, "physpose_msgs/msg/HumanPose"))
    assert I.type_hash("physpose_msgs/msg/HumanPose") == store.hash_rihs01("physpose_msgs/msg/HumanPose")


@pytest.mark.parametrize(
    "name", ["Keypoints2D", "OpticalFlow", "HumanPose", "PoseForecast", "AgentTrajectories", "NodeStatus"]
)
def test_every_custom_type_round_trips(name: str) -> None:
    msg = I.message_from_dict(f"physpose_msgs/msg/{name}", {"header": {"frame_id": "f"}})
    data = I.serialize(msg)
    back = I.deserialize(data, f"physpose_msgs/msg/{name}")
    assert bytes(I.serialize(back)) == bytes(data)
    assert I.dds_type_name(name.join(["physpose_msgs/", ""])) == f"physpose_msgs::msg::dds_::{name}_"


def test_golden_type_hash() -> None:
    # published value (REP 2016) quoted in the rmw_zenoh notes
    assert I.type_hash("std_msgs/msg/String") == (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )


def test_images_decode_as_zero_copy_views() -> None:
    frame = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    buffer = bytes(I.serialize(I.image_from_array(frame, "rgb8", 10, "cam")))
    msg = I.deserialize(buffer, "sensor_msgs/msg/Image")
    view = I.array_from_image(msg)
    assert view.shape == (480, 640, 3) and np.array_equal(view, frame)
    assert np.shares_memory(view, np.frombuffer(buffer, dtype=np.uint8))


def test_image_with_row_padding_and_16_bit() -> None:
    depth = np.arange(12, dtype=np.uint16).reshape(3, 4)
    msg = I.image_from_array(depth, "16UC1", 0)
    msg.step = 10
    msg.data = np.concatenate([np.pad(r, (0, 2)) for r in depth.view(np.uint8).reshape(3, 8)]).astype(np.uint8)
    assert np.array_equal(I.array_from_image(msg), depth)


@pytest.mark.parametrize("data", [b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00\xff\xff\xff\x7f", b"garbage!"])
def test_malformed_bytes_raise_interface_error(data: bytes) -> None:
    with pytest.raises(I.InterfaceError, match="malformed sensor_msgs/msg/Image"):
        I.deserialize(data, "sensor_msgs/msg/Image")


def test_bad_images_and_types_are_clear_errors() -> None:
    with pytest.raises(I.InterfaceError, match="unknown message type"):
        I.type_name("sensor_msgs/msg/Nope")
    with pytest.raises(I.InterfaceError, match="does not fit encoding"):
        I.image_from_array(np.zeros((4, 4), np.uint8), "rgb8", 0)
    short = I.image_from_array(np.zeros((4, 4, 3), np.uint8), "rgb8", 0)
    short.data = short.data[:10]
    with pytest.raises(I.InterfaceError, match="too short"):
        I.array_from_image(short)
    with pytest.raises(I.InterfaceError, match="no field"):
        I.message_from_dict("std_msgs/msg/String", {"text": "x"})
    with pytest.raises(I.InterfaceError, match="must be a string"):
        I.message_from_dict("std_msgs/msg/String", {"data": 3})


def test_msgdef_carries_dependencies_for_ros2msg_schemas() -> None:
    text = I.msgdef("physpose_msgs/msg/HumanPose")
    assert "MSG: geometry_msgs/Pose" in text and "MSG: std_msgs/Header" in text
    assert "builtin_interfaces/Time stamp" in text
