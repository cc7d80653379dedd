"""ImageFolder replay and the ImageDecoder (CompressedImage -> Image), with their bad inputs."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from camhelpers import Collector, Spinner, frame_index, frame_pattern
from physpose.nodes.camera import ImageDecoder, ImageFolder

from physpose.camera import CameraError
from physpose.interfaces import array_from_image, compress, msg_class, ns_from_time
from physpose.node import Context, Node, NodeOptions
from physpose.qos import SENSOR_DATA
from physpose.testing import wait_for

STATUS = "physpose_msgs/msg/NodeStatus"


def folder_of_frames(root: Path, count: int) -> Path:
    root.mkdir()
    for i in range(count):
        cv2.imwrite(str(root / f"frame_{i}.png"), frame_pattern(i, 160, 120))
    return root


def test_a_folder_plays_in_natural_order_at_the_rate_skipping_broken_files(context: Context, tmp_path: Path) -> None:
    folder = folder_of_frames(tmp_path / "seq", 12)  # frame_10 after frame_9, not after frame_1
    (folder / "frame_5.png").write_bytes(b"\x89PNG broken")  # replaces a good one: unreadable
    (folder / "frame_7.png").write_bytes(b"")
    (folder / "notes.txt").write_text("not an image, not matched")
    got = Collector(
        context,
        {
            "/f/image_raw": "sensor_msgs/msg/Image",
            "/f/image_raw/compressed": "sensor_msgs/msg/CompressedImage",
            "/node_status": STATUS,
        },
    )
    node = ImageFolder(
        NodeOptions(
            context=context,
            namespace="/f",
            parameter_overrides={"path": str(folder), "rate_hz": 50.0, "compressed": True},
        )
    )
    spinner = Spinner(node, got)
    try:
        assert node.finished.wait(3.0)
        assert wait_for(lambda: got.count("/f/image_raw") == 10), "10 images"
    finally:
        spinner.stop()
        node.destroy_node()
    images = got.messages["/f/image_raw"]
    assert [frame_index(array_from_image(m)) for m in images] == [0, 1, 2, 3, 4, 6, 8, 9, 10, 11]
    stamps = np.array([ns_from_time(m.header.stamp) for m in images], dtype=float)
    assert np.median(np.diff(stamps)) / 1e6 == pytest.approx(20.0, abs=4.0)  # 50 Hz on the node clock
    assert len(got.messages["/f/image_raw/compressed"]) == 10
    warnings = [m.message for m in got.messages["/node_status"] if m.level == 1]
    assert any("frame_5.png" in w and "not an image" in w for w in warnings)
    assert any("frame_7.png" in w and "empty" in w for w in warnings)
    assert node.skipped == ["frame_5.png", "frame_7.png"]


def test_a_missing_or_empty_folder_is_one_clear_error(context: Context, tmp_path: Path) -> None:
    with pytest.raises(CameraError, match="does not exist"):
        ImageFolder(NodeOptions(context=context, parameter_overrides={"path": str(tmp_path / "nope")}))
    (tmp_path / "empty").mkdir()
    with pytest.raises(CameraError, match="no images in"):
        ImageFolder(NodeOptions(context=context, parameter_overrides={"path": str(tmp_path / "empty")}))
    with pytest.raises(ValueError, match="parameter path"):
        ImageFolder(NodeOptions(context=context))


def test_the_decoder_decodes_and_survives_garbage(context: Context) -> None:
    source = Node("jpeg_source", NodeOptions(context=context))
    pub = source.create_publisher("sensor_msgs/msg/CompressedImage", "/d/image_raw/compressed", SENSOR_DATA)
    got = Collector(context, {"/d/image": "sensor_msgs/msg/Image", "/node_status": STATUS})
    decoder = ImageDecoder(NodeOptions(context=context, namespace="/d"))
    spinner = Spinner(decoder, got)
    cls = msg_class("sensor_msgs/msg/CompressedImage")
    good = compress(frame_pattern(7), "bgr8", 5_000_000_123, "cam_optical")
    try:
        pub.publish(good)
        pub.publish(cls(header=good.header, format="jpeg", data=np.zeros(0, np.uint8)))  # empty frame
        pub.publish(cls(header=good.header, format="jpeg", data=np.frombuffer(b"garbage" * 50, np.uint8)))
        pub.publish(cls(header=good.header, format="bgr8; jpeg compressed bgr8", data=good.data[: good.data.size // 3]))
        pub.publish(good)
        assert wait_for(lambda: decoder.decoded + decoder.failed == 5), "five messages handled"
        assert wait_for(lambda: got.count("/d/image") >= 2), "two decoded images"
    finally:
        spinner.stop()
        decoder.destroy_node()
    out = got.messages["/d/image"][0]
    assert (out.encoding, out.header.frame_id, ns_from_time(out.header.stamp)) == ("bgr8", "cam_optical", 5_000_000_123)
    assert frame_index(array_from_image(out)) == 7
    assert decoder.failed >= 2  # empty and garbage; a truncated JPEG may decode partially (libjpeg pads it)
    messages = [m.message for m in got.messages["/node_status"]]
    assert any("no data" in m for m in messages) and any("cannot decode" in m for m in messages)


def test_the_decoder_refuses_an_unknown_output_encoding(context: Context) -> None:
    with pytest.raises(ValueError, match="encoding must be"):
        ImageDecoder(NodeOptions(context=context, parameter_overrides={"encoding": "yuv422"}))
