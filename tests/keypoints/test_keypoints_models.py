"""Each decoder end to end: real onnxruntime sessions on tiny ONNX files whose outputs encode known keypoints.

Bounds are in source pixels. A top-down crop of the whole 320x240 frame shrinks it about 2x into the
192x256 input (heatmap cells of 4 input pixels are then 8 source pixels; quarter refinement leaves up
to ~3); a tracked crop enlarges the person about 1.3x. Measured here: heatmap 2.7 / 1.6 px, SimCC 1.1 /
0.45 px (first frame / tracked frames, worst keypoint).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tiny_models import (
    PERSON,
    constant_model,
    detector_card,
    draw_people,
    heatmap_model,
    letterbox_to_input,
    person_at,
    pose_card,
    save,
    simcc_model,
)

from physpose.keypoints import EstimatorConfig, KeypointEstimator, KeypointsError, OnnxModel

BOUNDS = {"heatmap": (4.0, 2.0), "simcc": (2.0, 0.75)}  # worst keypoint error: whole-frame crop, tracked crop


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("models")


@pytest.fixture(scope="module")
def pose_models(folder: Path) -> dict[str, Path]:
    return {
        "heatmap": save(heatmap_model(), folder, "heatmap", pose_card({"type": "heatmap"})),
        "simcc": save(simcc_model(), folder, "simcc", pose_card({"type": "simcc", "split_ratio": 2.0})),
    }


def worst(found: np.ndarray, truth: np.ndarray) -> float:
    return float(np.linalg.norm(found[:, :2] - truth, axis=1).max())


@pytest.mark.parametrize("kind", ["heatmap", "simcc"])
def test_crop_tracker_follows_one_person(pose_models: dict[str, Path], kind: str) -> None:
    estimator = KeypointEstimator(OnnxModel(pose_models[kind]))
    first, tracked = BOUNDS[kind]
    truth = person_at(100, 15)
    result = estimator(draw_people(240, 320, [truth]))
    assert list(result.track_ids) == [1] and result.keypoints.shape == (1, 17, 3)
    assert worst(result.keypoints[0], truth) < first
    assert result.keypoints[0, :, 2].min() > 0.8 and result.scores[0] > 0.8
    for step in range(1, 5):  # walks right and down; the crop follows the keypoints
        truth = person_at(100 + 12 * step, 15 + 2 * step)
        result = estimator(draw_people(240, 320, [truth]))
        assert list(result.track_ids) == [1]
        assert worst(result.keypoints[0], truth) < tracked, f"step {step}"
    np.testing.assert_allclose(result.boxes[0], [148, 23, 268, 233], atol=tracked)  # the keypoints' bounds
    assert estimator(np.zeros((240, 320, 3), np.uint8)).keypoints.shape == (0, 17, 3)  # gone: nobody
    truth = person_at(40, 20)
    result = estimator(draw_people(240, 320, [truth]))  # back: found again from the whole frame, a new id
    assert list(result.track_ids) == [2] and worst(result.keypoints[0], truth) < first
    t = result.times
    assert t.preprocess_s > 0 and t.inference_s > 0 and t.decode_s > 0


def yolo_detector(folder: Path, name: str, boxes: list[tuple[float, ...]], image_wh: tuple[int, int]) -> Path:
    """A yolo detector (classes: person, other) returning `boxes` (u0, v0, u1, v1, class) of the source image."""
    rows = np.zeros((1, 6, 50), np.float32)
    for i, (u0, v0, u1, v1, cls) in enumerate(boxes):
        (a, b), (c, d) = letterbox_to_input(np.array([[u0, v0], [u1, v1]]), image_wh, (320, 320))
        rows[0, :4, i] = ((a + c) / 2, (b + d) / 2, c - a, d - b)
        rows[0, 4 + int(cls), i] = 0.9 - 0.1 * i
    return save(constant_model({"output0": rows}, 320, 320), folder, name, detector_card({"type": "yolo"}, 320, 320))


def people_boxes(people: list[np.ndarray], margin: float = 12.0) -> list[tuple[float, ...]]:
    return [(*(p.min(axis=0) - margin), *(p.max(axis=0) + margin), 0) for p in people]


@pytest.mark.parametrize("kind", ["heatmap", "simcc"])
def test_top_down_with_a_yolo_detector_finds_several_people(
    folder: Path, pose_models: dict[str, Path], kind: str
) -> None:
    people = [person_at(20, 100), person_at(480, 200), person_at(250, 20)]  # crops do not overlap
    boxes = [*people_boxes(people[:2]), (500, 10, 600, 100, 1)]  # a box of another class is not a person
    detector = OnnxModel(yolo_detector(folder, f"yolo_{kind}", boxes, (640, 480)))
    estimator = KeypointEstimator(OnnxModel(pose_models[kind]), detector)
    result = estimator(draw_people(480, 640, people))
    assert sorted(result.track_ids) == [1, 2]  # the third person has no detection yet
    for tid, truth in zip((1, 2), people[:2], strict=True):
        (i,) = np.flatnonzero(result.track_ids == tid)
        assert worst(result.keypoints[i], truth) < BOUNDS[kind][1]


def test_boxes_detector_with_labels_and_a_fixed_batch_pose_model(folder: Path) -> None:
    people = [person_at(30, 30), person_at(400, 200)]
    dets = np.zeros((1, 4, 5), np.float32)
    labels = np.array([[0, 0, 2, 0]], np.int64)
    for i, box in enumerate([*people_boxes(people), (0, 0, 100, 100, 0)]):
        dets[0, i, :4] = letterbox_to_input(np.array(box[:4]).reshape(2, 2), (640, 480), (256, 256)).reshape(-1)
        dets[0, i, 4] = (0.9, 0.8, 0.99, 0.1)[i]  # the third is not a person, the fourth below threshold
    detector = save(
        constant_model({"dets": dets, "labels": labels}, 256, 256),
        folder,
        "boxes",
        detector_card({"type": "boxes"}, 256, 256),
    )
    pose = OnnxModel(save(heatmap_model(batch=1), folder, "fixed", pose_card({"type": "heatmap"})))
    assert pose.batch_fixed
    result = KeypointEstimator(pose, OnnxModel(detector))(draw_people(480, 640, people))
    assert list(result.track_ids) == [1, 2]
    for i, truth in enumerate(people):
        assert worst(result.keypoints[i], truth) < BOUNDS["heatmap"][1]


def yolo_pose_output(people: list[np.ndarray], layout: str) -> np.ndarray:
    """Rows of a yolo-pose model for people given in source pixels of a 640x480 image, 640x640 input."""
    k = 17
    width = 6 + 3 * k if layout == "end_to_end" else 5 + 3 * k
    rows = np.zeros((100, width), np.float32)
    for i, truth in enumerate(people):
        points = letterbox_to_input(truth, (640, 480), (640, 640))
        (u0, v0), (u1, v1) = points.min(axis=0) - 5, points.max(axis=0) + 5
        score = 0.9 - 0.2 * i
        visibility = np.linspace(0.2, 1.0, k)
        keypoints = np.column_stack([points, visibility]).reshape(-1)
        if layout == "end_to_end":
            rows[i] = (u0, v0, u1, v1, score, 0, *keypoints)
        else:
            rows[i] = ((u0 + u1) / 2, (v0 + v1) / 2, u1 - u0, v1 - v0, score, *keypoints)
            rows[50 + i] = rows[i]
            rows[50 + i, :2] += 3  # a duplicate that suppression removes
            rows[50 + i, 4] = score - 0.05
    return rows[None] if layout != "channels_first" else rows.T[None].copy()


@pytest.mark.parametrize("layout", ["channels_first", "anchors_first", "end_to_end"])
def test_yolo_pose_people_map_back_through_the_letterbox(folder: Path, layout: str) -> None:
    people = [person_at(50, 60), person_at(400, 200)]
    path = save(
        constant_model({"output0": yolo_pose_output(people, layout)}, 640, 640),
        folder,
        f"yolo_pose_{layout}",
        pose_card({"type": "yolo_pose"}, 640, 640),
    )
    estimator = KeypointEstimator(OnnxModel(path), config=EstimatorConfig(score_threshold=0.5))
    image = draw_people(480, 640, people)
    result = estimator(image)
    assert list(result.track_ids) == [1, 2]
    np.testing.assert_allclose(result.scores, [0.9, 0.7], rtol=1e-6)
    for i, truth in enumerate(people):
        np.testing.assert_allclose(result.keypoints[i, :, :2], truth, atol=1e-3)
        np.testing.assert_allclose(result.keypoints[i, :, 2], np.linspace(0.2, 1.0, 17), rtol=1e-5)
        np.testing.assert_allclose(result.boxes[i], [*(truth.min(0) - 5), *(truth.max(0) + 5)], atol=1e-3)
    assert list(estimator(image).track_ids) == [1, 2]  # the same people keep their ids
    strict = KeypointEstimator(OnnxModel(path), config=EstimatorConfig(score_threshold=0.8))
    assert len(strict(image).scores) == 1


def test_mismatched_models_are_refused(folder: Path, pose_models: dict[str, Path]) -> None:
    detector = OnnxModel(yolo_detector(folder, "yolo_refuse", people_boxes([PERSON]), (640, 480)))
    yolo_pose = OnnxModel(
        save(
            constant_model({"output0": yolo_pose_output([PERSON], "anchors_first")}, 640, 640),
            folder,
            "yolo_pose_refuse",
            pose_card({"type": "yolo_pose"}, 640, 640),
        )
    )
    with pytest.raises(KeypointsError, match="a yolo_pose model finds people itself; no detector"):
        KeypointEstimator(yolo_pose, detector)
    with pytest.raises(KeypointsError, match="describes a yolo detector, not a pose model"):
        KeypointEstimator(detector)
    with pytest.raises(KeypointsError, match="is a heatmap pose model, not a detector"):
        KeypointEstimator(yolo_pose, OnnxModel(pose_models["heatmap"]))


def test_a_model_that_outputs_nan_is_a_decoding_error(folder: Path) -> None:
    path = save(heatmap_model(nan=True), folder, "nan", pose_card({"type": "heatmap"}))
    estimator = KeypointEstimator(OnnxModel(path))
    with pytest.raises(KeypointsError, match="model output heatmaps has 52224 non-finite values of 52224"):
        estimator(draw_people(240, 320, [person_at(100, 15)]))
