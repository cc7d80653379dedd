"""OpenCVCamera on a real video file: pacing and stamps, camera_info, loop, resize, encodings, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from camhelpers import FPS, Collector, Spinner, frame_index
from physpose.nodes.camera import OpenCVCamera

from physpose.camera import CameraError, CaptureSettings, OpenCVSource, parse_source
from physpose.interfaces import array_from_image, ns_from_time
from physpose.node import Context, NodeOptions
from physpose.testing import wait_for

TOPICS = {
    "/cam/image_raw": "sensor_msgs/msg/Image",
    "/cam/camera_info": "sensor_msgs/msg/CameraInfo",
    "/node_status": "physpose_msgs/msg/NodeStatus",
}


def start(context: Context, **params: object) -> tuple[OpenCVCamera, Collector, Spinner]:
    collector = Collector(context, TOPICS)
    camera = OpenCVCamera(NodeOptions(context=context, namespace="/cam", parameter_overrides=params))
    return camera, collector, Spinner(camera, collector)


def test_a_video_file_plays_at_its_own_pace_with_stamps_from_its_timeline(
    context: Context, demo_video: Path, camera_yaml: Path
) -> None:
    camera, got, spinner = start(
        context, source=str(demo_video), camera_info_url=f"file://{camera_yaml}", frame_id="cam_optical"
    )
    try:
        assert camera.finished.wait(5.0), "45 frames at 30 Hz should end within 5 s"
        assert wait_for(lambda: got.count("/cam/camera_info") == 45), "all camera_info"
    finally:
        spinner.stop()
        camera.destroy_node()
    images, infos = got.messages["/cam/image_raw"], got.messages["/cam/camera_info"]
    assert [frame_index(array_from_image(m)) for m in images] == list(range(45))
    stamps = np.array([ns_from_time(m.header.stamp) for m in images])
    assert np.allclose(np.diff(stamps), 1e9 / FPS, atol=1e3)  # the file's own timestamps, 33.3 ms apart
    arrivals = np.array(got.arrivals["/cam/image_raw"])
    lateness_ms = (arrivals - stamps) / 1e6
    assert np.median(lateness_ms) < 15 and lateness_ms.min() > -1, "published at the stamped moment, not ahead"
    assert [ns_from_time(m.header.stamp) for m in infos] == stamps.tolist()
    assert {m.header.frame_id for m in images + infos} == {"cam_optical"}
    info = infos[0]
    assert (info.width, info.height, info.distortion_model) == (640, 480, "plumb_bob")
    assert info.k.tolist() == [600.0, 0, 321.0, 0, 602.0, 239.0, 0, 0, 1]
    assert images[0].encoding == "bgr8" and images[0].data.size == 640 * 480 * 3
    ended = [m for m in got.messages["/node_status"] if m.message == "end of video file"]
    assert ended and ended[0].node == "/cam/camera"


def test_loop_continues_the_timeline_and_resize_scales_camera_info(
    context: Context, demo_video: Path, camera_yaml: Path
) -> None:
    camera, got, spinner = start(
        context,
        source=str(demo_video),
        loop=True,
        fps=120.0,
        width=320,
        height=240,
        camera_info_url=str(camera_yaml),
        encoding="rgb8",
    )
    try:
        assert wait_for(lambda: got.count("/cam/image_raw") >= 100, timeout=5.0), "100 frames"
    finally:
        spinner.stop()
        camera.destroy_node()
    images = got.messages["/cam/image_raw"][:100]
    assert [frame_index(array_from_image(m)) for m in images] == [i % 45 for i in range(100)]
    stamps = np.array([ns_from_time(m.header.stamp) for m in images])
    assert np.allclose(np.diff(stamps), 1e9 / 120.0, atol=1e3), "fps overrides the file's rate, across loops"
    first = array_from_image(images[0])
    assert first.shape == (240, 320, 3)
    assert first[75, 10].tolist() == pytest.approx([255, 0, 0], abs=40), "rgb8: red first"
    assert first[75, -10].tolist() == pytest.approx([0, 0, 255], abs=40)
    info = got.messages["/cam/camera_info"][0]
    assert (info.width, info.height) == (320, 240)
    assert info.k[0] == pytest.approx(300.0) and info.k[4] == pytest.approx(301.0)
    assert info.k[2] == pytest.approx((321.0 + 0.5) * 0.5 - 0.5) and info.k[5] == pytest.approx(119.25)


def test_without_calibration_camera_info_is_the_uncalibrated_all_zero_one(context: Context, demo_video: Path) -> None:
    camera, got, spinner = start(context, source=str(demo_video), fps=200.0, encoding="mono8")
    try:
        assert wait_for(lambda: got.count("/cam/camera_info") >= 3), "camera_info"
    finally:
        spinner.stop()
        camera.destroy_node()
    info = got.messages["/cam/camera_info"][0]
    assert (info.width, info.height) == (640, 480) and not info.k.any() and info.distortion_model == ""
    image = got.messages["/cam/image_raw"][0]
    assert image.encoding == "mono8" and array_from_image(image).shape == (480, 640)


def test_a_missing_file_or_device_is_one_clear_error(context: Context, tmp_path: Path) -> None:
    with pytest.raises(CameraError, match=r"video file .*missing\.avi does not exist"):
        OpenCVCamera(NodeOptions(context=context, parameter_overrides={"source": str(tmp_path / "missing.avi")}))
    with pytest.raises(CameraError, match=r"V4L2 device /dev/video9 does not exist"):
        OpenCVCamera(NodeOptions(context=context, parameter_overrides={"source": "9"}))


def test_files_that_are_not_video_are_refused_at_open(tmp_path: Path) -> None:
    empty = tmp_path / "empty.avi"
    empty.write_bytes(b"")
    text = tmp_path / "notes.avi"
    text.write_text("this is not a video\n" * 100)
    for path in (empty, text):
        source = OpenCVSource(parse_source(str(path)))
        with pytest.raises(CameraError, match=r"cannot open video file|no frame could be decoded"):
            source.open()
            source.read()
        source.close()


def test_a_video_cut_short_plays_what_it_has_and_ends(tmp_path: Path, demo_video: Path) -> None:
    data = demo_video.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])  # a recording that was killed halfway
    source = OpenCVSource(parse_source(str(cut)), CaptureSettings(fps=1000.0))
    source.open()
    frames = []
    while (frame := source.read()) is not None:
        frames.append(frame_index(frame.image))
    source.close()
    assert 10 < len(frames) < 45 and frames == list(range(len(frames)))


def test_bad_parameters_are_refused_with_the_reason(context: Context, demo_video: Path) -> None:
    for params, match in (
        ({"encoding": "yuv422"}, "encoding must be one of bgr8, rgb8, mono8"),
        ({"width": 320}, "width and height must both be 0 or both positive"),
        ({"jpeg_quality": 0}, "jpeg_quality"),
        ({"publish_raw": False}, "needs compressed:=true"),
        ({"fourcc": "MJPEG"}, "fourcc must have 4 characters"),
        ({"source": ""}, "no source given"),
    ):
        with pytest.raises((ValueError, CameraError), match=match):
            OpenCVCamera(NodeOptions(context=context, parameter_overrides={"source": str(demo_video), **params}))
