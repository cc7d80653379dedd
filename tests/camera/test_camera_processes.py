"""The camera nodes as processes: --help, one-line start-up errors, the OAK without a device (real
depthai), depthai never imported by the other nodes, and camera.launch.yaml end to end over Zenoh."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from camhelpers import Collector, Spinner, frame_index

from physpose.camera import CameraError, OakSettings, OakSource
from physpose.interfaces import array_from_image, ns_from_time
from physpose.node import Context, ZenohSettings
from physpose.testing import wait_for


@pytest.mark.parametrize(
    ("executable", "expected"),
    [
        ("opencv_camera", ["source (str", "reconnect_min_s", "camera_info_url", "jpeg_quality", "loop (bool"]),
        ("oak_camera", ["device_id (str", "depth (bool", "search_timeout_s"]),
        ("image_folder", ["path (str", "rate_hz (float", "patterns (list[str]"]),
        ("image_decoder", ["encoding (str", "best_effort"]),
    ],
)
def test_run_help_lists_every_parameter_with_its_description(processes, executable: str, expected: list[str]) -> None:  # type: ignore[no-untyped-def]
    result = processes.run("run", executable, "--help")
    assert result.returncode == 0, result.stderr
    for text in expected:
        assert text in result.stdout
    lines = result.stdout.split("\nparameters:\n", 1)[1].splitlines()
    for i, line in enumerate(lines):
        if line.startswith("  ") and not line.startswith("      "):
            assert lines[i + 1].startswith("      "), f"{line.strip()} has no description"


def test_a_missing_video_file_ends_the_process_with_one_clear_line(
    processes, tmp_path: Path, zenoh_endpoint: str
) -> None:  # type: ignore[no-untyped-def]
    result = processes.run("run", "opencv_camera", "-p", f"source:={tmp_path}/gone.avi")
    assert result.returncode == 1
    errors = [line for line in result.stderr.splitlines() if "ERROR" in line or "Traceback" in line]
    assert errors == [
        f"[ERROR] [physpose.run] node opencv_camera (physpose/opencv_camera) could not start: "
        f"video file {tmp_path}/gone.avi does not exist"
    ]


def test_an_oak_without_a_device_fails_within_3_s_with_a_clear_message() -> None:
    source = OakSource(OakSettings())
    start = time.monotonic()
    with pytest.raises(CameraError, match="no Luxonis OAK device found") as info:
        source.open()
    assert time.monotonic() - start < 3.0  # depthai alone searches ~11 s before "No available devices"
    assert "plugged in" in str(info.value)


def test_the_oak_node_process_exits_promptly_without_a_device(processes, zenoh_endpoint: str) -> None:  # type: ignore[no-untyped-def]
    start = time.monotonic()
    result = processes.run("run", "oak_camera", timeout=20)
    took = time.monotonic() - start
    assert result.returncode == 1
    assert "could not start: no Luxonis OAK device found" in result.stderr
    assert took < 8.0, f"took {took:.1f} s"  # Python, Zenoh and depthai start-up included


def test_depthai_is_imported_only_when_an_oak_is_opened() -> None:
    code = "import sys, physpose.nodes.camera, physpose.cli.calibrate_cmd; print('depthai' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_camera_launch_file_publishes_raw_compressed_and_decoded_images(
    processes,
    zenoh_endpoint: str,
    demo_video: Path,
    camera_yaml: Path,  # type: ignore[no-untyped-def]
) -> None:
    with Context(ZenohSettings.from_env()) as context:  # hosts the rendezvous the launch joins
        got = Collector(
            context,
            {
                "/camera/image_raw": "sensor_msgs/msg/Image",
                "/camera/image_decoded": "sensor_msgs/msg/Image",
                "/camera/camera_info": "sensor_msgs/msg/CameraInfo",
            },
        )
        spinner = Spinner(got)
        launch = processes.start(
            "launch",
            "camera.launch.yaml",
            f"video:={demo_video}",
            "loop:=true",
            "compressed:=true",
            f"camera_info_url:={camera_yaml}",
            "--duration",
            "30",
        )
        try:
            assert wait_for(
                lambda: got.count("/camera/image_decoded") >= 10 and got.count("/camera/camera_info") >= 10,
                timeout=15,
            ), "decoded images and camera_info over Zenoh"
        finally:
            spinner.stop()
            launch.send_signal(signal.SIGINT)  # Ctrl-C: an orderly shutdown of both processes
        out, _ = launch.communicate(timeout=15)
    assert launch.returncode == 0, out
    assert "camera stopped" in out and "decoder stopped" in out
    raw, decoded = got.messages["/camera/image_raw"], got.messages["/camera/image_decoded"]
    by_stamp = {ns_from_time(m.header.stamp): m for m in raw}
    matched = [m for m in decoded if ns_from_time(m.header.stamp) in by_stamp]
    assert matched, "decoded images keep the stamps of the raw ones"
    for m in matched[:5]:
        assert frame_index(array_from_image(m)) == frame_index(array_from_image(by_stamp[ns_from_time(m.header.stamp)]))
    info = got.messages["/camera/camera_info"][0]
    assert info.header.frame_id == "camera_optical_frame" and info.k[0] == 600.0
