"""Everyone in the picture: NanoDet's decoder, the box tracker, and the crowd pipeline on real footage."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from physpose.keypoints import EstimatorConfig, KeypointEstimator, KeypointsError, OnnxModel
from physpose.keypoints.boxtrack import BoxTracker, BoxTrackerConfig
from physpose.keypoints.decoders import decode_nanodet
from physpose.resources import share_dir

ROOT = share_dir()
REAL = Path(os.environ.get("PHYSPOSE_DATA", ROOT.parent / "shared" / "data")) / "real"


def _level(cells: int, classes: int = 80, bins: int = 11) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros((1, cells, classes), np.float32), np.zeros((1, cells, 4 * bins), np.float32)


def test_nanodet_decoder_reads_a_box_from_its_cell_and_distributions() -> None:
    # a 64x64 input: strides 8, 16, 32 -> 64, 16 and 4 cells
    levels = [_level(64), _level(16), _level(4)]
    cls, reg = levels[0]
    cell = 3 * 8 + 5  # x 5, y 3: centre (5.5 * 8, 3.5 * 8) = (44, 28)
    cls[0, cell, 0] = 0.9  # a person
    cls[0, cell + 1, 2] = 0.95  # a car next to it: not a person
    dist = reg[0, cell].reshape(4, 11)
    dist[:] = -50.0
    dist[0, 2], dist[1, 4], dist[2, 1], dist[3, 3] = 50.0, 50.0, 50.0, 50.0  # left 2, top 4, right 1, bottom 3 strides
    found = decode_nanodet([lv[0] for lv in levels], [lv[1] for lv in levels], 64, 64, 0, 0.5, 0.5, 10)
    assert len(found) == 1
    np.testing.assert_allclose(found.boxes[0], [44 - 16, 28 - 32, 44 + 8, 28 + 24], atol=1e-3)
    assert found.scores[0] == pytest.approx(0.9)
    with pytest.raises(KeypointsError, match="grid"):
        decode_nanodet([np.zeros((1, 63, 80), np.float32)], [np.zeros((1, 63, 44), np.float32)], 64, 64, 0, 0.5, 0.5, 5)


def test_box_tracker_keeps_ids_through_a_gap_and_weak_detections() -> None:
    tracker = BoxTracker(BoxTrackerConfig(high_score=0.5, low_score=0.2, max_age=10))
    a = np.array([[10, 10, 40, 100]], np.float32)
    b = np.array([[200, 10, 230, 100]], np.float32)
    first = tracker.step(np.concatenate([a, b]), np.array([0.9, 0.9], np.float32))
    ids = {int(t.box[0] // 100): t.id for t in first}
    assert len(ids) == 2  # the first frame's people are reported at once
    for k in range(1, 6):  # both walk right 4 px a frame; b is occluded (no detection) in frames 2-4
        step = np.array([4 * k, 0, 4 * k, 0], np.float32)
        moved_a, moved_b = a + step, b + step
        if 2 <= k <= 4:
            out = tracker.step(moved_a, np.array([0.9], np.float32))
        elif k == 5:  # b comes back, half hidden: a weak detection keeps its track
            out = tracker.step(np.concatenate([moved_a, moved_b]), np.array([0.9, 0.3], np.float32))
        else:
            out = tracker.step(np.concatenate([moved_a, moved_b]), np.array([0.9, 0.9], np.float32))
    assert sorted(t.id for t in out) == sorted(ids.values())  # no new id for b, no track lost
    b_track = next(t for t in out if t.id == ids[2])
    assert b_track.age == 0 and abs(float(b_track.box[0]) - (200 + 20)) < 6
    # a weak detection alone does not start anyone
    assert len(tracker.step(np.array([[400, 10, 430, 100]], np.float32), np.array([0.3], np.float32))) == 2
    with pytest.raises(ValueError):
        BoxTrackerConfig(high_score=0.2, low_score=0.4)


def test_nanodet_card_and_the_crowd_pipeline_on_a_render() -> None:
    """The rendered walker of the demo bag is a person to NanoDet too, and gets BlazePose's landmarks."""
    from physpose.bag import BagReader
    from physpose.interfaces import decompress, deserialize

    landmarks = OnnxModel(ROOT / "models" / "blazepose" / "pose_landmark_full.yaml")
    detector = OnnxModel(ROOT / "models" / "nanodet" / "nanodet.yaml")
    est = KeypointEstimator(landmarks, detector, EstimatorConfig(detect_every=3, score_threshold=0.45))
    assert est.crowd is not None
    found = 0
    try:
        with BagReader(ROOT / "recordings" / "demo_walk.mcap") as r:
            for k, m in enumerate(r.messages(["/cam0/image_raw/compressed"])):
                image, _ = decompress(deserialize(m.data, "sensor_msgs/msg/CompressedImage"), "rgb8")
                res = est(np.asarray(image))
                found += int(len(res.keypoints) > 0 and bool((res.keypoints[..., 2] > 0.3).any()))
                if k == 59:
                    break
    finally:
        est.close()
    assert found >= 45, found  # of 60 frames (48 measured; BlazePose's own detector: 60)


@pytest.mark.skipif(not (REAL / "tud").is_dir(), reason="no real/ footage in PHYSPOSE_DATA (CI has it)")
def test_the_crowd_detector_finds_more_people_on_real_footage_than_blazeposes_own() -> None:
    from physpose.evaluation.tracking import TrackingOptions, evaluate_tracking

    seq = REAL / "tud" / "TUD-Campus"
    opts = {"video": str(seq / "TUD-Campus.mp4"), "gt": str(seq / "gt" / "gt.txt"), "max_frames": 45}
    crowd = evaluate_tracking(TrackingOptions(**opts))
    alone = evaluate_tracking(TrackingOptions(**opts, detector=None))
    assert crowd["recall"] > alone["recall"] + 0.2, (crowd["recall"], alone["recall"])
    assert crowd["recall_by_height"]["> 120 px"]["recall"] >= 0.6
    assert crowd["idf1"] > alone["idf1"]
