"""BlazePose (models/blazepose): anchors and regions, a real photo, the project's render, the node end to end.

The models are the committed ONNX conversions of MediaPipe's pose_detection and pose_landmark_full
(models/blazepose/README.md). The photo is scikit-image's `astronaut` (Eileen Collins, 512x512, facing
the camera, head and shoulders in the upper half); the render is recordings/demo_walk.mcap's cam0, whose
ground-truth keypoints are the humanoid's joint sites projected (shoulder = upper arm's frame, hip =
thigh's, ankle = foot's).
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pytest
import yaml
from physpose.nodes.keypoints import KeypointsNode

from physpose.bag import BagReader
from physpose.interfaces import decompress, deserialize, image_from_array, ns_from_time
from physpose.keypoints import COCO_17, HUMANOID_BODIES, EstimatorConfig, KeypointEstimator, KeypointsError, OnnxModel
from physpose.keypoints.blazepose import (
    BLAZEPOSE_33,
    NUM_ANCHORS,
    BlazePose,
    BlazePoseConfig,
    Roi,
    decode_detections,
    roi_from_points,
    ssd_anchors,
    weighted_nms,
)
from physpose.keypoints.card import load_card
from physpose.node import Context, NodeOptions
from physpose.resources import share_dir
from physpose.testing import NodeRig

MODELS = share_dir() / "models" / "blazepose"
LANDMARKS = MODELS / "pose_landmark_full.yaml"
DEMO = share_dir() / "recordings" / "demo_walk.mcap"
NOSE, L_EYE, R_EYE, L_SHOULDER, R_SHOULDER = 0, 2, 5, 11, 12
# ground-truth site of each BlazePose landmark compared on the render
SITES = {
    "shoulders": ((11, "left_upper_arm"), (12, "right_upper_arm")),
    "hips": ((23, "left_thigh"), (24, "right_thigh")),
    "ankles": ((27, "left_foot"), (28, "right_foot")),
}


def astronaut() -> npt.NDArray[np.uint8]:
    data = pytest.importorskip("skimage.data", reason="scikit-image (in the dev extra) has the astronaut photo")
    image: npt.NDArray[np.uint8] = np.ascontiguousarray(data.astronaut())
    return image


@pytest.fixture(scope="module")
def models() -> tuple[OnnxModel, OnnxModel]:
    landmarks = OnnxModel(LANDMARKS)
    assert landmarks.card.decoder.detector is not None
    return landmarks, OnnxModel(landmarks.card.decoder.detector)


def blazepose(models: tuple[OnnxModel, OnnxModel], **config: Any) -> BlazePose:
    return BlazePose(models[0], models[1], BlazePoseConfig(**config))


# -- geometry ---------------------------------------------------------------------------------------------


def test_anchors_are_mediapipes_2254_in_layer_order(models: tuple[OnnxModel, OnnxModel]) -> None:
    anchors = ssd_anchors()
    assert anchors.shape == (NUM_ANCHORS, 2)
    assert models[1].session.get_outputs()[0].shape[1] == NUM_ANCHORS  # one regressor row per anchor
    # stride 8: a 28x28 map, 2 anchors per cell; stride 16: 14x14 x 2; the three stride-32 layers: 7x7 x 6
    assert np.allclose(anchors[0], anchors[1]) and np.allclose(anchors[0], [0.5 / 28, 0.5 / 28])
    assert np.allclose(anchors[2], [1.5 / 28, 0.5 / 28])
    assert np.allclose(anchors[1568], [0.5 / 14, 0.5 / 14])
    assert np.allclose(anchors[1568 + 392 : 1568 + 392 + 6], [0.5 / 7, 0.5 / 7])
    assert np.allclose(anchors[-1], [6.5 / 7, 6.5 / 7])


def test_region_is_upright_for_a_standing_person_and_maps_back_exactly() -> None:
    hips, head = np.array([100.0, 200.0], np.float32), np.array([100.0, 120.0], np.float32)
    roi = roi_from_points(hips, head, 1.25)
    assert abs(roi.angle) < 1e-9 and math.isclose(roi.size, 2 * 80 * 1.25)
    lying = roi_from_points(hips, np.array([180.0, 200.0], np.float32), 1.25)  # head to the right
    assert math.isclose(lying.angle, math.pi / 2)
    for r in (roi, lying, Roi(50.0, 70.0, 64.0, 0.7)):
        m = r.warp(256).matrix()
        points = np.array([[r.cx, r.cy], [r.cx + 10, r.cy - 20], [3.0, 4.0]])
        crop = points @ m[:, :2].T + m[:, 2]  # source pixels → crop pixels (centres at integers)
        back = r.to_source((crop + 0.5).astype(np.float32), 256)  # crop's continuous coordinates → source
        assert np.allclose(back, points, atol=1e-3)
    # the head (up the body) is up in the lying person's crop
    m = lying.warp(256).matrix()
    head_in_crop = m[:, :2] @ np.array([180.0, 200.0]) + m[:, 2]
    assert head_in_crop[1] < 127.5 - 50 and abs(head_in_crop[0] - 127.5) < 1e-6


def test_weighted_nms_merges_overlaps_by_score() -> None:
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [50, 50, 60, 60]], np.float32)
    groups = weighted_nms(boxes, np.array([0.9, 0.6, 0.8], np.float32), 0.3, 8)
    assert [g.tolist() for g in groups] == [[0, 1], [2]]
    # decoding: two anchors voting for one box are averaged by score
    anchors = np.array([[0.25, 0.25], [0.25, 0.25], [0.75, 0.75]], np.float32)
    raw = np.zeros((1, 3, 12), np.float32)
    raw[0, :, 2:4] = 40.0  # 40 px wide and high
    raw[0, 1, 0] = 10.0  # the second anchor says 10 px further right
    raw[0, :, 4:12] = 5.0
    logits = np.array([[[3.0], [3.0], [-5.0]]], np.float32)
    found = decode_detections(raw, logits, anchors, 0.5)
    assert len(found) == 1
    assert np.allclose(found.boxes[0], [56 + 5 - 20, 56 - 20, 56 + 5 + 20, 56 + 20])
    assert np.allclose(found.keypoints[0, 0], [56 + 5, 56 + 5])  # keypoints are relative to the anchor too
    with pytest.raises(KeypointsError, match="Identity has shape"):
        decode_detections(raw[:, :2], logits, anchors, 0.5)


# -- a photo of a real person -----------------------------------------------------------------------------


def test_astronaut_is_found_with_her_face_above_her_shoulders(models: tuple[OnnxModel, OnnxModel]) -> None:
    image = astronaut()
    bp = blazepose(models)
    rois = bp.detect(image)
    assert len(rois) == 1 and rois[0][1] > 0.5
    result = bp(image)
    assert result.detected and result.track_ids == [1]
    (person,) = result.people
    assert person.presence > 0.8 and person.landmarks.shape == (len(BLAZEPOSE_33), 5)
    lm = person.landmarks
    nose, shoulders = lm[NOSE, :2], lm[[L_SHOULDER, R_SHOULDER], :2]
    # her face is in the upper middle of the photo (about u 160-270, v 60-190), her shoulders below it
    assert 160 < nose[0] < 270 and 60 < nose[1] < 190
    assert (shoulders[:, 1] > nose[1] + 40).all() and (shoulders[:, 1] < 400).all()
    assert shoulders[0, 0] - shoulders[1, 0] > 100  # facing the camera: her left shoulder on the image's right
    assert lm[L_EYE, 1] < nose[1] and lm[R_EYE, 1] < nose[1] and lm[L_EYE, 0] > lm[R_EYE, 0]
    assert (lm[[NOSE, L_SHOULDER, R_SHOULDER], 3] > 0.9).all()  # visible
    # world landmarks: metres around the hips, y down; the nose well above the hips, shoulders ~0.2-0.5 m apart
    world = person.world
    assert world.shape == (33, 3) and world[NOSE, 1] < -0.3
    assert 0.2 < np.linalg.norm(world[L_SHOULDER] - world[R_SHOULDER]) < 0.5
    # the next frame's region follows her from the landmarks
    again = bp(image)
    assert not again.detected and again.track_ids == [1]
    # face and shoulders within 20 px (measured 14: the tracked region is not the detected one)
    assert np.abs(again.people[0].landmarks[:13, :2] - lm[:13, :2]).max() < 20.0


def test_two_people_are_followed_with_their_own_ids(models: tuple[OnnxModel, OnnxModel]) -> None:
    photo = astronaut()
    two = np.ascontiguousarray(np.concatenate([photo, photo[:, ::-1]], axis=1))  # her and her mirror image
    bp = blazepose(models, max_people=4, detect_every=3)
    seen = [bp(two) for _ in range(4)]
    assert all(sorted(r.track_ids) == [1, 2] for r in seen)
    for r in seen:
        noses = {i: p.landmarks[NOSE, 0] for i, p in zip(r.track_ids, r.people, strict=True)}
        assert sorted(noses.values())[0] < 512 < sorted(noses.values())[1]
    first = {i: p.landmarks[NOSE, 0] for i, p in zip(seen[0].track_ids, seen[0].people, strict=True)}
    last = {i: p.landmarks[NOSE, 0] for i, p in zip(seen[-1].track_ids, seen[-1].people, strict=True)}
    assert all(abs(first[i] - last[i]) < 10 for i in first)  # ids stay with their person
    assert bp(np.zeros_like(two)).people == [] and bp.tracks == []  # a black frame: everyone lost


def test_a_newcomer_detected_in_the_background_joins_one_frame_later_the_same_way_each_run(
    models: tuple[OnnxModel, OnnxModel],
) -> None:
    photo = astronaut()
    alone = np.ascontiguousarray(np.concatenate([photo, np.zeros_like(photo)], axis=1))
    two = np.ascontiguousarray(np.concatenate([photo, photo[:, ::-1]], axis=1))  # her mirror image walks in
    frames = [alone, alone, two, two, two]

    def run(detect_async: bool) -> list[Any]:
        bp = blazepose(models, max_people=4, detect_every=2, detect_async=detect_async)
        try:
            return [bp(f) for f in frames]
        finally:
            bp.close()

    sync, a, b = run(False), run(True), run(True)
    assert [sorted(r.track_ids) for r in sync] == [[1], [1], [1, 2], [1, 2], [1, 2]]
    # the detection started on frame 2 runs beside that frame's landmarks and is merged on frame 3
    assert [sorted(r.track_ids) for r in a] == [[1], [1], [1], [1, 2], [1, 2]]
    assert [r.detected for r in a] == [True, False, False, True, False]
    for ra, rb in zip(a, b, strict=True):  # as deterministic as the synchronous way
        assert ra.track_ids == rb.track_ids
        for pa, pb in zip(ra.people, rb.people, strict=True):
            np.testing.assert_array_equal(pa.landmarks, pb.landmarks)


def test_estimator_publishes_coco17_from_the_card_mapping(models: tuple[OnnxModel, OnnxModel]) -> None:
    est = KeypointEstimator(models[0], models[1], EstimatorConfig(detect_every=10))
    result = est(astronaut())
    assert result.keypoints.shape == (1, 17, 3) and result.landmarks is not None and result.world is not None
    index = list(models[0].card.decoder.landmarks)
    assert [BLAZEPOSE_33[i] for i in index] == list(COCO_17)  # the card's mapping is name for name
    assert np.allclose(result.keypoints[0, :, :2], result.landmarks[0, index, :2])
    assert np.allclose(result.keypoints[0, :, 2], result.landmarks[0, index, 3])
    box = result.boxes[0]
    assert (box[:2] <= result.keypoints[0, :, :2].min(axis=0)).all()
    assert result.times.inference_s > 0 and list(result.track_ids) == [1]


# -- cards --------------------------------------------------------------------------------------------------


def card_copy(tmp_path: Path, edit: dict[str, Any]) -> Path:
    data = yaml.safe_load(LANDMARKS.read_text())
    data["model"] = str(MODELS / "pose_landmark_full.onnx")
    data["decoder"]["detector"] = str(MODELS / "pose_detection.yaml")
    for key, value in edit.items():
        section, _, field = key.partition(".")
        if value is None:
            (data[section] if field else data).pop(field or section)
        elif field:
            data[section][field] = value
        else:
            data[section] = value
    path = tmp_path / "card.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({"decoder.detector": None}, "decoder.detector: is required for blazepose"),
        ({"decoder.landmarks": [0, 2, 5]}, "decoder.landmarks: has 3 indices for 17 keypoints"),
        ({"decoder.landmarks": [40] * 17}, "decoder.landmarks: must be indices 0..32"),
        ({"decoder.type": "heatmap"}, "decoder: detector and landmarks are blazepose keys, not heatmap"),
    ],
)
def test_card_errors_name_the_field(tmp_path: Path, edit: dict[str, Any], message: str) -> None:
    with pytest.raises(KeypointsError, match=message):
        load_card(card_copy(tmp_path, edit))


def test_the_detector_alone_and_mismatched_pairs_are_refused(
    tmp_path: Path, models: tuple[OnnxModel, OnnxModel]
) -> None:
    assert load_card(card_copy(tmp_path, {})).decoder.landmarks == models[0].card.decoder.landmarks
    with pytest.raises(KeypointsError, match="needs its blazepose_detector"):
        KeypointEstimator(models[0], None)
    with pytest.raises(KeypointsError, match="describes a blazepose_detector detector, not a pose model"):
        KeypointEstimator(models[1], None)
    with pytest.raises(KeypointsError, match="is a blazepose pose model, not a detector"):
        KeypointEstimator(models[0], models[0])


# -- the project's render -----------------------------------------------------------------------------------


def demo_frames(count: int) -> Iterator[tuple[npt.NDArray[np.uint8], dict[str, npt.NDArray[np.float32]]]]:
    """The first `count` cam0 frames of the demo bag (RGB) with their ground-truth keypoints by site."""
    images: dict[int, npt.NDArray[np.uint8]] = {}
    truth: dict[int, dict[str, npt.NDArray[np.float32]]] = {}
    with BagReader(DEMO) as reader:
        for m in reader.messages(["/cam0/image_raw/compressed", "/cam0/keypoints"]):
            if m.topic.endswith("compressed"):
                msg = deserialize(m.data, "sensor_msgs/msg/CompressedImage")
                image, encoding = decompress(msg, "rgb8")
                assert encoding == "rgb8"
                images[ns_from_time(msg.header.stamp)] = np.asarray(image)
            else:
                msg = deserialize(m.data, "physpose_msgs/msg/Keypoints2D")
                names = list(msg.keypoint_names)
                points = np.asarray(msg.keypoints, np.float32).reshape(-1, len(names), 3)[0]
                truth[ns_from_time(msg.header.stamp)] = {n: points[i] for i, n in enumerate(names)}
    for stamp in sorted(images)[:count]:
        yield images[stamp], truth[stamp]


def test_the_rendered_humanoid_is_followed_within_a_few_pixels(models: tuple[OnnxModel, OnnxModel]) -> None:
    """10 s of the demo walk (300 frames, 320x240, the person 81-133 px tall), detector every 10 frames.

    Measured (300 frames): found in 300/300; median / 90th percentile error per joint shoulders 1.8 / 6.1 px,
    hips 1.5 / 3.9 px, ankles 3.6 / 8.9 px (all 601 frames: 601/601; 2.1 / 8.7, 1.8 / 4.5, 3.4 / 9.7 px)."""
    bp = blazepose(models, detect_every=10)
    errors: dict[str, list[float]] = {k: [] for k in SITES}
    found = frames = 0
    for image, truth in demo_frames(300):
        frames += 1
        result = bp(image)
        if not result.people:
            continue
        found += 1
        lm = result.people[0].landmarks
        for part, sides in SITES.items():
            errors[part] += [float(np.linalg.norm(lm[i, :2] - truth[site][:2])) for i, site in sides]
    medians = {k: float(np.median(v)) for k, v in errors.items()}
    p90 = {k: float(np.percentile(v, 90)) for k, v in errors.items()}
    print(f"\nfound {found}/{frames}; median px {medians}; p90 px {p90}")
    assert found >= 0.95 * frames
    assert medians["shoulders"] < 4.0 and medians["hips"] < 4.0 and medians["ankles"] < 6.0
    assert p90["hips"] < 10.0


# -- the node -----------------------------------------------------------------------------------------------


def test_node_runs_blazepose_from_its_card_alone(context: Context, tmp_path: Path) -> None:
    # the card names its detector: `model:=` is all the node needs (here a copy of the folder elsewhere)
    folder = tmp_path / "bp"
    shutil.copytree(MODELS, folder)
    node = KeypointsNode(
        NodeOptions(
            context=context,
            parameter_overrides={"model": str(folder / "pose_landmark_full.yaml"), "report_s": 0.0, "detect_every": 5},
        )
    )
    node.check_overrides()
    rig = NodeRig(
        node,
        inputs={"/image": "sensor_msgs/msg/Image"},
        outputs={"/keypoints": "physpose_msgs/msg/Keypoints2D", "/keypoints/bodies": "physpose_msgs/msg/Keypoints2D"},
    )
    image, truth = next(demo_frames(1))
    for i, frame in enumerate([astronaut(), image, image]):
        rig.send(image_from_array(frame, "rgb8", (i + 1) * 1_000_000, "cam"))
    people, bodies = rig.received["/keypoints"], rig.received["/keypoints/bodies"]
    assert len(people) == 3 and len(bodies) == 3
    assert all(m.keypoint_names == list(COCO_17) and m.num_people == 1 for m in people)
    photo = np.asarray(people[0].keypoints).reshape(17, 3)
    assert photo[0, 1] < photo[5, 1] and photo[0, 1] < photo[6, 1]  # nose above the shoulders
    render = np.asarray(people[2].keypoints).reshape(17, 3)
    hips = (render[11, :2] + render[12, :2]) / 2
    assert np.linalg.norm(hips - (truth["left_thigh"][:2] + truth["right_thigh"][:2]) / 2) < 5.0
    assert bodies[2].keypoint_names == list(HUMANOID_BODIES)
    pelvis = np.asarray(bodies[2].keypoints).reshape(15, 3)[0, :2]
    assert np.linalg.norm(pelvis - truth["pelvis"][:2]) < 5.0
    assert (people[2].image_width, people[2].image_height) == (320, 240)


def test_node_finds_the_packaged_card_by_its_relative_name(context: Context) -> None:
    node = KeypointsNode(
        NodeOptions(
            context=context,
            parameter_overrides={"model": "blazepose/pose_landmark_full.yaml", "report_s": 0.0},
        )
    )
    assert node.estimator.blazepose is not None
    assert node.estimator.blazepose.detector.card.name == "blazepose-detector"
