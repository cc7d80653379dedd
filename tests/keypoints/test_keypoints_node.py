"""The keypoint node in-process (messages, bodies, bad input) and as a process (CLI errors, launch file)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from physpose.nodes.keypoints import KeypointsNode
from tiny_models import K as COCO_K
from tiny_models import draw_people, heatmap_model, person_at, pose_card, save

from physpose.interfaces import image_from_array, msg_class, ns_from_time
from physpose.keypoints import COCO_17, HUMANOID_BODIES, KeypointsError
from physpose.node import Context, NodeOptions, params_of
from physpose.testing import NodeRig

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("node_models")
    return save(heatmap_model(), folder, "pose", pose_card({"type": "heatmap"}))


PEOPLE, BODIES = "/keypoints", "/keypoints/bodies"
OUTPUTS = {PEOPLE: "physpose_msgs/msg/Keypoints2D", BODIES: "physpose_msgs/msg/Keypoints2D"}


def keypoints_rig(context: Context, model: Path, **params: Any) -> NodeRig:
    overrides = {"model": str(model), "report_s": 0.0, **params}
    return NodeRig.of(KeypointsNode, context, {"/image": "sensor_msgs/msg/Image"}, OUTPUTS, **overrides)


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "mono8", "rgba8"])
def test_keypoints_and_bodies_are_published(context: Context, model: Path, encoding: str) -> None:
    rig = keypoints_rig(context, model)
    truth = person_at(100, 15)
    rgb = draw_people(240, 320, [truth])  # grey dots: every channel order reads the same
    frame = {"mono8": rgb[..., 0], "rgba8": np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])}.get(encoding, rgb)
    rig.send(image_from_array(frame, encoding, 5_000_000, "cam"))
    (msg,) = rig.received[PEOPLE]
    assert msg.keypoint_names == list(COCO_17) and msg.num_people == 1
    assert ns_from_time(msg.header.stamp) == 5_000_000 and msg.header.frame_id == "cam"
    assert (msg.image_width, msg.image_height) == (320, 240)
    points = np.asarray(msg.keypoints).reshape(1, COCO_K, 3)
    assert np.linalg.norm(points[0, :, :2] - truth, axis=1).max() < 4.0
    assert list(msg.track_ids) == [1] and len(msg.boxes) == 4 and len(msg.scores) == 1
    (bodies,) = rig.received[BODIES]
    assert bodies.keypoint_names == list(HUMANOID_BODIES) and bodies.num_people == 1
    body = np.asarray(bodies.keypoints).reshape(1, 15, 3)
    pelvis = (truth[11] + truth[12]) / 2  # between the hips
    assert np.linalg.norm(body[0, 0, :2] - pelvis) < 4.0
    assert list(bodies.track_ids) == [1] and np.allclose(bodies.boxes, msg.boxes)
    if encoding == "rgb8":  # people per frame since the last diagnostics, then counted afresh
        values = rig.node.diagnostic_values()
        assert values == {"people per frame": 1.0, "with keypoints per frame": 1.0}
        assert rig.node.diagnostic_values() == {}


def test_nobody_is_an_empty_message(context: Context, model: Path) -> None:
    rig = keypoints_rig(context, model, publish_bodies=False)
    rig.send(image_from_array(np.zeros((240, 320, 3), np.uint8), "rgb8", 1))
    (msg,) = rig.received[PEOPLE]
    assert msg.num_people == 0 and len(msg.keypoints) == 0 and len(msg.track_ids) == 0
    assert rig.received[BODIES] == []
    assert rig.node.diagnostic_values() == {"people per frame": 0.0, "with keypoints per frame": 0.0}


def bad_images() -> dict[str, tuple[Any, str]]:
    Image = msg_class("sensor_msgs/msg/Image")
    good = image_from_array(np.zeros((240, 320, 3), np.uint8), "rgb8", 0)
    return {
        "empty": (
            Image(
                header=good.header,
                height=0,
                width=0,
                encoding="rgb8",
                is_bigendian=0,
                step=0,
                data=np.zeros(0, np.uint8),
            ),
            "empty image",
        ),
        "unknown encoding": (
            Image(
                header=good.header,
                height=2,
                width=2,
                encoding="nv12",
                is_bigendian=0,
                step=2,
                data=np.zeros(6, np.uint8),
            ),
            "unsupported image encoding 'nv12'",
        ),
        "depth": (image_from_array(np.zeros((240, 320), np.float32), "32FC1", 0), "encoding '32FC1' is not an image"),
    }


@pytest.mark.parametrize("case", list(bad_images()))
def test_bad_images_are_counted_logged_and_reported(
    context: Context, model: Path, case: str, caplog: pytest.LogCaptureFixture
) -> None:
    rig = keypoints_rig(context, model)
    msg, message = bad_images()[case]
    with caplog.at_level(logging.WARNING):
        for _ in range(3):
            rig.send(msg)
    rig.send(image_from_array(draw_people(240, 320, [person_at(100, 15)]), "rgb8", 1))
    assert rig.node.skipped == {"bad_image": 3} and rig.node.callback_errors == 0
    assert [m.num_people for m in rig.received[PEOPLE]] == [1]
    assert caplog.text.count("skipped frame (bad_image") == 1 and message in caplog.text
    assert rig.statuses[-1].level == 1 and message in rig.statuses[-1].message


def test_nan_model_output_is_counted_not_raised(context: Context, tmp_path: Path) -> None:
    path = save(heatmap_model(nan=True), tmp_path, "nan", pose_card({"type": "heatmap"}))
    rig = keypoints_rig(context, path)
    for stamp in (1, 2):
        rig.send(image_from_array(draw_people(240, 320, [person_at(100, 15)]), "rgb8", stamp))
    assert rig.received[PEOPLE] == [] and rig.node.skipped == {"bad_output": 2} and rig.node.callback_errors == 0
    assert "non-finite values" in rig.statuses[-1].message


def test_a_missing_model_stops_the_node_with_one_error(context: Context, tmp_path: Path) -> None:
    with pytest.raises(KeypointsError, match="parameter model is required"):
        KeypointsNode(NodeOptions(context=context))
    with pytest.raises(KeypointsError, match=r"model card .*absent.yaml not found"):
        KeypointsNode(NodeOptions(context=context, parameter_overrides={"model": str(tmp_path / "absent.onnx")}))


def test_cli_reports_a_bad_model_and_exits_1(processes: Any, zenoh_endpoint: str, tmp_path: Path) -> None:
    path = save(heatmap_model(96, 128), tmp_path, "small", pose_card({"type": "heatmap"}))  # card says 192x256
    result = processes.run("run", "keypoints", "-p", f"model:={path}", timeout=30)
    assert result.returncode == 1
    assert "could not start" in result.stderr and "the card says NCHW [N, 3, 256, 192]" in result.stderr
    assert "Traceback" not in result.stderr


def test_help_lists_every_parameter(processes: Any) -> None:
    result = processes.run("run", "keypoints", "--help")
    assert result.returncode == 0
    for d in params_of(KeypointsNode):
        assert f"  {d.name} ({d.type_name}, default {d.default!r})" in result.stdout
        assert d.description and d.description in result.stdout


def test_launch_file_runs_the_node_on_the_test_camera(processes: Any, zenoh_endpoint: str, model: Path) -> None:
    result = processes.run(
        "launch",
        str(ROOT / "launch" / "keypoints.launch.yaml"),
        f"model:={model}",
        "report_s:=1.0",
        "--duration",
        "3.5",
        timeout=30,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "keypoints from pose (heatmap, 192x256, Apache-2.0)" in output
    assert "frames/s; ms per frame: preprocess" in output
