"""Decoders, preprocessing, tracking and the body map on arrays written by hand."""

from __future__ import annotations

import numpy as np
import pytest

from physpose.keypoints import (
    BODY_SOURCES,
    COCO_17,
    HUMANOID_BODIES,
    BodyMap,
    InputSpec,
    KeypointsError,
    Tracker,
    crop_for_box,
    decode_boxes,
    decode_heatmap,
    decode_simcc,
    decode_yolo,
    decode_yolo_pose,
    letterbox,
    make_input,
    nms,
)


def test_heatmap_peak_quarter_refinement_and_stride() -> None:
    maps = np.zeros((2, 3, 8, 6), np.float32)
    maps[0, 0, 2, 3] = 0.9  # isolated peak: no refinement
    maps[0, 1, 5, 1], maps[0, 1, 5, 2] = 0.8, 0.5  # right neighbour higher than the left: +0.25 in u
    maps[0, 1, 4, 1] = 0.4  # upper neighbour higher than the lower: -0.25 in v
    maps[1, 2, 0, 5] = 1.7  # on the border: no refinement; confidence clipped to 1
    out = decode_heatmap(maps, input_width=24, input_height=32)  # stride 4
    np.testing.assert_allclose(out[0, 0], [12, 8, 0.9], rtol=1e-6)
    np.testing.assert_allclose(out[0, 1], [(1.25) * 4, (4.75) * 4, 0.8], rtol=1e-6)
    np.testing.assert_allclose(out[1, 2], [20, 0, 1.0], rtol=1e-6)
    assert out[1, 0, 2] == 0.0  # an all-zero map has confidence 0


def test_simcc_argmax_split_ratio_and_lower_confidence() -> None:
    x = np.zeros((1, 2, 20), np.float32)
    y = np.zeros((1, 2, 30), np.float32)
    x[0, 0, 7], y[0, 0, 12] = 0.9, 0.6
    x[0, 1, 19], y[0, 1, 0] = 0.3, 0.95
    out = decode_simcc(x, y, split_ratio=2.0)
    np.testing.assert_allclose(out[0], [[3.5, 6.0, 0.6], [9.5, 0.0, 0.3]], rtol=1e-6)
    with pytest.raises(KeypointsError, match=r"simcc_y has shape \[1, 3, 30\]"):
        decode_simcc(x, np.zeros((1, 3, 30), np.float32), 2.0)


def test_non_finite_outputs_are_refused() -> None:
    maps = np.zeros((1, 17, 4, 4), np.float32)
    maps[0, 3, 1, 1] = np.nan
    with pytest.raises(KeypointsError, match="model output heatmaps has 1 non-finite values of 272"):
        decode_heatmap(maps, 16, 16)


def pose_rows(k: int) -> np.ndarray:
    """(A, 5+3k) rows: two overlapping candidates of one person, a second person, one below threshold."""
    rows = np.zeros((6, 5 + 3 * k), np.float32)
    rows[0, :5] = (100, 100, 40, 80, 0.9)
    rows[1, :5] = (102, 101, 40, 80, 0.8)  # suppressed by row 0
    rows[2, :5] = (300, 150, 50, 100, 0.7)
    rows[3, :5] = (500, 150, 50, 100, 0.2)  # below the score threshold
    for r in range(4):
        rows[r, 5:] = np.column_stack([np.arange(k) + 10 * r, np.arange(k) + 100, np.full(k, 0.5)]).reshape(-1)
    return rows


@pytest.mark.parametrize("channels_first", [True, False])
def test_yolo_pose_raw_layouts(channels_first: bool) -> None:
    rows = pose_rows(17)
    output = rows.T[None] if channels_first else rows[None]
    found = decode_yolo_pose(output, 17, score_threshold=0.3, iou_threshold=0.45, max_people=8)
    assert len(found) == 2
    np.testing.assert_allclose(found.scores, [0.9, 0.7])
    np.testing.assert_allclose(found.boxes, [[80, 60, 120, 140], [275, 100, 325, 200]])
    assert found.keypoints is not None and found.keypoints.shape == (2, 17, 3)
    np.testing.assert_allclose(found.keypoints[1, 4], [24, 104, 0.5])
    assert len(decode_yolo_pose(output, 17, 0.3, 0.45, max_people=1)) == 1


def test_yolo_pose_end_to_end_layout() -> None:
    rows = np.zeros((5, 6 + 3 * 17), np.float32)
    rows[0, :6] = (10, 20, 50, 120, 0.4, 0)
    rows[1, :6] = (200, 20, 260, 140, 0.95, 0)
    rows[1, 6:] = np.tile([1.0, 2.0, 0.7], 17)
    found = decode_yolo_pose(rows[None], 17, 0.3, 0.45, 8)
    np.testing.assert_allclose(found.scores, [0.95, 0.4])  # best first, not suppressed again
    np.testing.assert_allclose(found.boxes[0], [200, 20, 260, 140])
    assert found.keypoints is not None
    np.testing.assert_allclose(found.keypoints[0, 16], [1.0, 2.0, 0.7])


def test_yolo_pose_wrong_width() -> None:
    with pytest.raises(KeypointsError, match=r"output0 has shape \[1, 40, 100\]; the decoder expects \(1, 56"):
        decode_yolo_pose(np.zeros((1, 40, 100), np.float32), 17, 0.3, 0.45, 8)


def test_yolo_detection_picks_the_person_class() -> None:
    rows = np.zeros((12, 4 + 3), np.float32)  # three classes, people are class 0; more anchors than channels
    rows[0] = (50, 50, 20, 40, 0.8, 0.1, 0.0)
    rows[1] = (150, 50, 20, 40, 0.1, 0.9, 0.0)  # a confident non-person
    rows[2] = (51, 50, 20, 40, 0.6, 0.0, 0.0)  # the same person again
    rows[3] = (250, 80, 30, 60, 0.5, 0.0, 0.2)
    found = decode_yolo(rows.T[None], person_class=0, score_threshold=0.3, iou_threshold=0.45, max_people=8)
    np.testing.assert_allclose(found.scores, [0.8, 0.5])
    np.testing.assert_allclose(found.boxes, [[40, 30, 60, 70], [235, 50, 265, 110]])
    assert found.keypoints is None
    other = decode_yolo(rows[None], person_class=1, score_threshold=0.3, iou_threshold=0.45, max_people=8)
    np.testing.assert_allclose(other.scores, [0.9])


def test_end_to_end_boxes_with_labels() -> None:
    dets = np.array([[[0, 0, 10, 20, 0.9], [5, 5, 30, 40, 0.95], [1, 1, 2, 2, 0.1]]], np.float32)
    labels = np.array([[0, 3, 0]], np.int64)
    found = decode_boxes(dets, labels, person_class=0, score_threshold=0.3, max_people=8)
    np.testing.assert_allclose(found.boxes, [[0, 0, 10, 20]])
    found = decode_boxes(dets, None, person_class=0, score_threshold=0.3, max_people=8)
    np.testing.assert_allclose(found.scores, [0.95, 0.9])
    with pytest.raises(KeypointsError, match=r"dets has shape \[1, 3, 4\]"):
        decode_boxes(dets[..., :4], None, 0, 0.3, 8)


def test_nms_keeps_the_best_of_overlapping_boxes() -> None:
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [20, 20, 30, 30], [0, 0, 10, 10]], np.float32)
    scores = np.array([0.5, 0.9, 0.3, 0.1], np.float32)
    assert list(nms(boxes, scores, 0.5, 10)) == [1, 2]
    assert list(nms(boxes, scores, 0.95, 10)) == [1, 0, 2]


def test_letterbox_and_crop_transforms() -> None:
    t = letterbox(640, 480, 320, 320)  # half size, 40 rows of padding above and below
    np.testing.assert_allclose(t.matrix(), [[0.5, 0, -0.25], [0, 0.5, 39.75]])
    corners = np.array([[-0.5, -0.5], [639.5, 479.5]], np.float32)
    np.testing.assert_allclose(t.to_source(np.array([[-0.5, 39.5], [319.5, 279.5]], np.float32)), corners)
    c = crop_for_box((100, 50, 200, 250), 192, 256, padding=1.25)  # 125 x 250 → widened to 187.5 x 250
    assert c.scale == pytest.approx(256 / 250)
    np.testing.assert_allclose(c.to_source(np.array([[95.5, 127.5]], np.float32)), [[150, 150]], atol=1e-4)


def test_make_input_normalizes_and_lays_out() -> None:
    image = np.zeros((4, 6, 3), np.uint8)
    image[..., 0], image[..., 1], image[..., 2] = 10, 20, 30
    spec = InputSpec(width=6, height=4, mean=(10, 0, 0), std=(1, 2, 3), pad_value=0)
    t = letterbox(6, 4, 6, 4)
    nchw = make_input(image, [t, t], spec)
    assert nchw.shape == (2, 3, 4, 6) and nchw.dtype == np.float32
    np.testing.assert_allclose(nchw[1, :, 2, 3], [0, 10, 10])
    bgr = make_input(image, [t], InputSpec(width=6, height=4, layout="NHWC", channels="BGR", dtype="uint8"))
    assert bgr.shape == (1, 4, 6, 3) and bgr.dtype == np.uint8 and list(bgr[0, 1, 1]) == [30, 20, 10]
    wide = make_input(image, [letterbox(6, 4, 6, 6)], InputSpec(width=6, height=6, dtype="uint8", pad_value=114))
    assert list(wide[0, 0, 0, :]) == [114] * 6 and wide[0, 0, 3, 3] == 10  # NCHW, padded top row
    with pytest.raises(KeypointsError, match="must be"):
        make_input(image[..., 0], [t], spec)


def test_body_map_follows_the_humanoid_frames() -> None:
    body = BodyMap.for_keypoints(COCO_17)
    assert body.body_names == HUMANOID_BODIES and len(HUMANOID_BODIES) == 15
    points = np.zeros((1, 17, 3), np.float32)
    index = {n: i for i, n in enumerate(COCO_17)}
    for name, uv in {
        "left_hip": (110, 200),
        "right_hip": (90, 200),
        "left_shoulder": (120, 100),
        "right_shoulder": (80, 100),
        "right_elbow": (60, 140),
    }.items():
        points[0, index[name], :2] = uv
    points[..., 2] = 0.9
    points[0, index["left_hip"], 2] = 0.2
    out = body.apply(points)
    by_name = {n: out[0, i] for i, n in enumerate(body.body_names)}
    np.testing.assert_allclose(by_name["pelvis"], [100, 200, 0.2], rtol=1e-6)  # lowest source confidence
    np.testing.assert_allclose(by_name["torso"], [100, 150, 0.2], rtol=1e-6)
    np.testing.assert_allclose(by_name["head"], [100, 100, 0.9], rtol=1e-6)
    np.testing.assert_allclose(by_name["right_lower_arm"], [60, 140, 0.9], rtol=1e-6)
    assert set(BODY_SOURCES) == set(HUMANOID_BODIES)
    with pytest.raises(KeypointsError, match="no left_ankle, right_ankle"):
        BodyMap.for_keypoints(COCO_17[:15])


def test_tracker_keeps_ids_by_overlap() -> None:
    tracker = Tracker(max_people=3, match_iou=0.3)
    scores = np.ones(2, np.float32)
    first = tracker.assign(np.array([[0, 0, 10, 10], [50, 50, 60, 60]], np.float32), scores)
    second = tracker.assign(np.array([[51, 50, 61, 60], [1, 0, 11, 10]], np.float32), scores)
    assert list(first) == [1, 2] and list(second) == [2, 1]
    third = tracker.assign(np.array([[100, 100, 110, 110]], np.float32), scores[:1])
    assert list(third) == [3]
    tracker.seed(
        np.array([[100, 101, 110, 111], [0, 0, 5, 5], [200, 0, 210, 5], [300, 0, 310, 5]], np.float32),
        np.array([0.9, 0.8, 0.7, 0.6], np.float32),
    )
    assert [t.id for t in tracker.tracks] == [3, 4, 5]  # matched one, started two, max_people reached


def test_body_names_are_the_humanoid_models() -> None:
    from physpose.humanoid.model import BODY_NAMES  # the MJCF's bodies; imported here for mujoco's import time

    assert BODY_NAMES == HUMANOID_BODIES
