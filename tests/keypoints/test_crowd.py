"""Everyone in the picture: NanoDet's and CenterNet's (MoveNet's) decoders, the box tracker, and the crowd
pipeline on renders and real footage."""

from __future__ import annotations

import dataclasses
import os
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from physpose.keypoints import EstimatorConfig, KeypointEstimator, KeypointsError, OnnxModel
from physpose.keypoints.boxtrack import BoxTracker, BoxTrackerConfig
from physpose.keypoints.decoders import decode_centernet, decode_nanodet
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


def test_centernet_decoder_reads_peaks_their_offsets_and_sizes() -> None:
    # a 64x48 input, heatmap at stride 4: 16 x 12 cells
    center = np.zeros((1, 12, 16, 1), np.float32)
    scale = np.zeros((1, 12, 16, 2), np.float32)
    offset = np.zeros((1, 12, 16, 2), np.float32)
    center[0, 5, 7, 0] = 0.8  # a person centred in cell (x 7, y 5)
    center[0, 5, 8, 0] = 0.6  # its neighbour: not a peak of its own
    center[0, 2, 2, 0] = 0.4  # another person, weaker
    center[0, 10, 14, 0] = 0.1  # under the threshold
    scale[0, 5, 7] = [6.0, 2.0]  # 6 cells tall, 2 wide
    offset[0, 5, 7] = [0.25, 0.5]  # centre at y 5.25, x 7.5 cells
    scale[0, 2, 2] = [4.0, 1.5]
    found = decode_centernet(center, scale, offset, 64, 48, 0.3, 10)
    assert len(found) == 2 and found.scores[0] == pytest.approx(0.8) and found.scores[1] == pytest.approx(0.4)
    cx, cy = 7.5 * 4, 5.25 * 4
    np.testing.assert_allclose(found.boxes[0], [cx - 4, cy - 12, cx + 4, cy + 12], atol=1e-4)
    np.testing.assert_allclose(found.boxes[1], [8 - 3, 8 - 8, 8 + 3, 8 + 8], atol=1e-4)
    assert len(decode_centernet(center, scale, offset, 64, 48, 0.3, 1)) == 1  # max_people, the best kept
    with pytest.raises(KeypointsError, match="grid"):
        decode_centernet(center, scale, offset, 64, 64, 0.3, 10)
    with pytest.raises(KeypointsError, match="box_scale"):
        decode_centernet(center, scale[:, :, :8], offset, 64, 48, 0.3, 10)
    bad = center.copy()
    bad[0, 0, 0, 0] = np.nan
    with pytest.raises(KeypointsError, match="center"):
        decode_centernet(bad, scale, offset, 64, 48, 0.3, 10)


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


def _frames_with_landmarks(detector: OnnxModel, frames: int, people: int | None = None, **config: Any) -> int:
    """How many of the demo bag's first `frames` camera frames give someone (exactly `people`, if given)
    BlazePose's landmarks, with this box detector in front."""
    from physpose.bag import BagReader
    from physpose.interfaces import decompress, deserialize

    landmarks = OnnxModel(ROOT / "models" / "blazepose" / "pose_landmark_full.yaml")
    est = KeypointEstimator(landmarks, detector, EstimatorConfig(**config))
    assert est.crowd is not None
    found = 0
    every = int(config.get("detect_every", 1))
    try:
        with BagReader(ROOT / "recordings" / "demo_walk.mcap") as r:
            for k, m in enumerate(r.messages(["/cam0/image_raw/compressed"])):
                image, _ = decompress(deserialize(m.data, "sensor_msgs/msg/CompressedImage"), "rgb8")
                due = k % every == 0 or not est.crowd.tracker.tracks  # the detector's frames (in the frame here)
                res = est(np.asarray(image))
                assert res.detected == due, k
                count_ok = len(res.keypoints) > 0 if people is None else len(res.keypoints) == people
                found += int(count_ok and bool((res.keypoints[..., 2] > 0.3).any()))
                if k == frames - 1:
                    break
    finally:
        est.close()
    return found


def test_nanodet_card_and_the_crowd_pipeline_on_a_render() -> None:
    """The rendered walker of the demo bag is a person to NanoDet too, and gets BlazePose's landmarks."""
    detector = OnnxModel(ROOT / "models" / "nanodet" / "nanodet.yaml")
    found = _frames_with_landmarks(detector, 60, detect_every=3, score_threshold=0.45)
    assert found >= 45, found  # of 60 frames (48 measured; BlazePose's own detector: 60)


def test_movenet_card_and_the_crowd_pipeline_on_a_render() -> None:
    """The main launch's detector (MoveNet MultiPose's box heads) finds the demo bag's rendered walker."""
    from physpose.resources import DETECTOR_CARD, DETECTOR_SCORE

    detector = OnnxModel(ROOT / DETECTOR_CARD)
    assert detector.card.decoder.type == "centernet"
    found = _frames_with_landmarks(detector, 30, people=1, detect_every=1, score_threshold=DETECTOR_SCORE)
    assert found >= 25, found  # one person with landmarks, of 30 frames


@pytest.mark.skipif(not (REAL / "tud").is_dir(), reason="no real/ footage in PHYSPOSE_DATA (CI has it)")
def test_movenet_finds_more_of_a_real_crowd_than_nanodet_with_fewer_false_boxes() -> None:
    """The reason the main launch runs MoveNet's boxes (models/movenet/README.md): on TUD-Stadtmitte's first
    60 frames it recalls more people, at a higher precision and MOTA, than NanoDet at its own threshold."""
    from physpose.evaluation.tracking import TrackingOptions, evaluate_tracking

    seq = REAL / "tud" / "TUD-Stadtmitte"
    opts = {"video": str(seq / "TUD-Stadtmitte.mp4"), "gt": str(seq / "gt" / "gt.txt"), "max_frames": 60}
    movenet = evaluate_tracking(TrackingOptions(**opts))
    nanodet = evaluate_tracking(
        TrackingOptions(**opts, detector="models/nanodet/nanodet.yaml", config={"score_threshold": 0.45})
    )
    assert movenet["recall"] > nanodet["recall"], (movenet["recall"], nanodet["recall"])
    assert movenet["precision"] > nanodet["precision"] + 0.03, (movenet["precision"], nanodet["precision"])
    assert movenet["mota"] > nanodet["mota"], (movenet["mota"], nanodet["mota"])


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


def test_colour_features_tell_coats_apart_and_ignore_empty_boxes() -> None:
    from physpose.keypoints.appearance import FEATURE_SIZE, colour_features

    image = np.zeros((200, 300, 3), np.uint8)
    image[:, :100] = (200, 30, 30)  # a red coat
    image[:, 100:200] = (30, 40, 190)  # a blue one
    image[:, 200:] = (190, 35, 25)  # another red one, a little different
    boxes = np.array([[0, 0, 100, 200], [100, 0, 200, 200], [200, 0, 300, 200], [400, 0, 500, 200]], np.float32)
    f = colour_features(image, boxes)
    assert f.shape == (4, FEATURE_SIZE)
    np.testing.assert_allclose(np.linalg.norm(f[:3], axis=1), 1.0, rtol=1e-5)
    assert f[0] @ f[2] > 0.9 and f[0] @ f[1] < 0.2
    assert not f[3].any()  # outside the image: similar to nothing


def _moved(box: np.ndarray, du: float) -> np.ndarray:
    return box + np.array([du, 0.0, du, 0.0], np.float32)


def test_box_tracker_gives_a_lost_person_their_id_back_by_colour() -> None:
    """A person hidden for several frames reappears where the IoU round cannot match them (their coasting box
    drifted): with colour features they get their id back; someone of another colour there does not."""
    red, blue = np.eye(2, dtype=np.float32)
    for feature, same in ((red, True), (blue, False)):
        tracker = BoxTracker(BoxTrackerConfig(high_score=0.5, low_score=0.2, reid_similarity=0.7))
        box = np.array([[100, 50, 140, 170]], np.float32)
        for k in range(4):  # seen walking right 5 px a frame
            out = tracker.step(_moved(box, 5 * k), np.array([0.9], np.float32), red[None])
        (first,) = out
        for _ in range(6):  # hidden; the track coasts on
            tracker.step(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros((0, 2), np.float32))
        back = _moved(box, 15 + 60)  # seen again 60 px further: IoU 0 with where it coasted
        out = tracker.step(back, np.array([0.9], np.float32), feature[None])
        ids = {t.id for t in out if t.age == 0}
        assert (first.id in ids) == same, (feature, ids, first.id)
    plain = BoxTracker(BoxTrackerConfig(high_score=0.5, low_score=0.2, reid_similarity=0.7))
    plain.step(box, np.array([0.9], np.float32))  # without features: the IoU tracker, no re-identification
    for _ in range(6):
        plain.step(np.zeros((0, 4), np.float32), np.zeros(0, np.float32))
    assert 1 not in {t.id for t in plain.step(_moved(box, 80), np.array([0.9], np.float32)) if t.age == 0}
    with pytest.raises(ValueError):
        BoxTrackerConfig(reid_similarity=1.5)


def test_a_person_counts_as_hidden_only_behind_a_nearer_one() -> None:
    """`_hidden`: at least 30 % of the box behind a box whose bottom edge is lower in the picture (nearer); the
    nearer person is not hidden by the one behind, and a touch of overlap is not hiding."""
    from physpose.keypoints.boxtrack import BoxTrack
    from physpose.keypoints.crowd import _hidden

    def track(i: int, box: list[float]) -> BoxTrack:
        u0, v0, u1, v1 = box
        return BoxTrack(i, np.array([(u0 + u1) / 2, (v0 + v1) / 2, u1 - u0, v1 - v0]))

    behind, front = track(1, [100, 40, 140, 160]), track(2, [110, 50, 160, 200])
    assert np.allclose(behind.box, [100, 40, 140, 160])  # the state is centre and size
    assert _hidden(behind, [behind, front]) and not _hidden(front, [behind, front])
    grazed = track(3, [135, 40, 175, 160])  # a tenth of it behind `front`'s
    assert not _hidden(grazed, [grazed, track(4, [170, 50, 220, 200])])
    assert not _hidden(behind, [behind])


def test_reporting_hidden_people_finds_more_of_a_real_crowd(campus: dict[str, Any]) -> None:
    """TUD-Campus: people hidden behind a nearer one reported for up to 30 frames where their tracks coast
    (`hidden_frames`, the main launch's) against only as long as anyone between detections (0, before
    2026-12-25): measured recall 0.8997 against 0.8774 (IDF1 0.763 against 0.771, precision 0.708 against
    0.755, 4 against 6 ID switches): recall for a little precision, and the ids hold."""
    hidden, visible = campus, _campus(hidden_frames=0)
    assert hidden["recall"] > visible["recall"] + 0.01, (hidden["recall"], visible["recall"])  # 8 boxes more
    assert hidden["idf1"] >= 0.7 and hidden["num_switches"] <= visible["num_switches"] + 1


def test_a_hidden_walker_keeps_their_id_by_coasting_at_constant_velocity() -> None:
    """A person walking 6 px a frame hidden for 12 frames reappears where constant velocity put their track:
    the IoU round matches them under their id, without colours; with the velocity decaying by 0.8 a frame
    (before 2026-12-25) the track stopped about 47 px short (6 px at constant velocity) and the person came
    back as a newcomer."""
    box = np.array([[100, 50, 140, 170]], np.float32)
    for decay, kept in ((1.0, True), (0.8, False)):
        tracker = BoxTracker(BoxTrackerConfig(high_score=0.5, low_score=0.2, coast_decay=decay))
        for k in range(8):  # seen walking right
            (first,) = tracker.step(_moved(box, 6 * k), np.array([0.9], np.float32))
        for _ in range(12):  # hidden behind someone: no detection of them
            tracker.step(np.zeros((0, 4), np.float32), np.zeros(0, np.float32))
        out = tracker.step(_moved(box, 6 * 20), np.array([0.9], np.float32))
        ids = {t.id for t in out if t.age == 0}
        assert (first.id in ids) == kept, (decay, ids, first.id)


def test_a_person_who_walked_out_of_the_picture_is_dropped_and_their_id_not_given_away() -> None:
    """A track coasting out of a 640 px wide image is dropped once less than half its box is inside; one
    matched on this frame at the edge is kept; a newcomer then gets a new id, not the one who left."""
    red = np.array([[1.0, 0.0]], np.float32)
    tracker = BoxTracker(BoxTrackerConfig(high_score=0.5, low_score=0.2, reid_similarity=0.7, coast_decay=1.0))
    leaving = np.array([[500, 50, 560, 290]], np.float32)
    for k in range(4):  # walks right 20 px a frame
        tracker.step(_moved(leaving, 20 * k), np.array([0.9], np.float32), red)
        tracker.drop_outside(640, 480)
    (gone,) = tracker.active()
    shares = []
    for _ in range(10):  # unseen from here: its box coasts out of the picture
        tracker.step(np.zeros((0, 4), np.float32), np.zeros(0, np.float32), np.zeros((0, 2), np.float32))
        coasted = next((t for t in tracker.tracks if t.id == gone.id), None)
        tracker.drop_outside(640, 480)
        if coasted is None:
            break
        u0, _, u1, _ = (float(x) for x in coasted.box)
        shares.append((640 - u0) / (u1 - u0))
        assert (gone.id in {t.id for t in tracker.tracks}) == (shares[-1] >= 0.5), shares
    assert gone.id not in {t.id for t in tracker.tracks} and shares[0] >= 0.5, shares
    newcomer = np.array([[430, 50, 490, 290]], np.float32)  # alike in colour, within reid_distance of where it left
    out = tracker.step(newcomer, np.array([0.9], np.float32), red)
    assert gone.id not in {t.id for t in out}
    edge = BoxTracker()
    edge.step(np.array([[600, 50, 700, 290]], np.float32), np.array([0.9], np.float32))  # matched, 40 % inside
    edge.drop_outside(640, 480)
    assert len(edge.tracks) == 1


def _campus(**config: Any) -> dict[str, Any]:
    """The main launch's people on real TUD-Campus against its ground truth (`config`: EstimatorConfig overrides)."""
    from physpose.evaluation.tracking import TrackingOptions, evaluate_tracking

    seq = REAL / "tud" / "TUD-Campus"
    return evaluate_tracking(
        TrackingOptions(video=str(seq / "TUD-Campus.mp4"), gt=str(seq / "gt" / "gt.txt"), config=config)
    )


@pytest.fixture(scope="module")
def campus() -> dict[str, Any]:
    """TUD-Campus as the main launch tracks it, evaluated once for the tests that compare against it."""
    if not (REAL / "tud").is_dir():
        pytest.skip("no real/ footage in PHYSPOSE_DATA (CI has it)")
    return _campus()


def test_landmarks_kept_off_overlapping_boxes_keep_a_real_crowd_apart(campus: dict[str, Any]) -> None:
    """TUD-Campus: landmarks that move a person's box between detections only while no other box overlaps it
    (the default `measure_overlap` 0.05) against always (1.0, before 2026-12-25): measured IDF1 0.771 against
    0.641, MOTA 0.577 against 0.357, 6 against 11 ID switches, recall 0.877 against 0.819 (both with people who
    left the picture dropped; constant-velocity coasting, no colours; with colours and the velocity decaying:
    0.673 against 0.628, 0.571 against 0.448, 6 against 8, 0.858 against 0.836)."""
    apart, always = campus, _campus(measure_overlap=1.0)
    assert apart["mota"] > always["mota"] + 0.08, (apart["mota"], always["mota"])
    assert apart["idf1"] > always["idf1"], (apart["idf1"], always["idf1"])
    assert apart["num_switches"] <= always["num_switches"]
    assert apart["recall"] > always["recall"], (apart["recall"], always["recall"])


def test_constant_velocity_coasting_keeps_more_ids_on_a_real_crowd_than_colours(
    campus: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    """TUD-Campus (people crossing behind each other): the main launch's tracker (tracks coasting at constant
    velocity, no colour re-identification) against colour re-identification (reid_similarity 0.7) and against
    the velocity decaying by 0.8 a frame while hidden (with colours: the main launch before 2026-12-25);
    measured IDF1 0.763 against 0.652 and 0.662, recall 0.8997 against 0.877 and 0.866 (with hidden people
    reported, `hidden_frames` 30; without: 0.771 against 0.672 and 0.673, 0.877 against 0.866 and 0.858)."""
    import functools

    import physpose.keypoints.estimator as estimator

    colours = _campus(reid_similarity=0.7)
    monkeypatch.setattr(estimator, "BoxTrackerConfig", functools.partial(BoxTrackerConfig, coast_decay=0.8))
    before = _campus(reid_similarity=0.7)
    for other in (colours, before):
        assert campus["idf1"] > other["idf1"] + 0.05, (campus["idf1"], other["idf1"])
        assert campus["recall"] > other["recall"], (campus["recall"], other["recall"])
    assert campus["idf1"] >= 0.7  # issue 24's line, on the sequence where it was missed


@pytest.mark.skipif(sys.platform != "linux", reason="a thread's own nice is Linux's")
def test_the_detector_thread_runs_below_the_frames() -> None:
    """lower_priority raises the calling thread's nice only: the detector's worker takes what the frames
    leave; the caller's thread keeps its priority; 0 changes nothing."""
    from concurrent.futures import ThreadPoolExecutor

    from physpose.keypoints.blazepose import lower_priority

    def nice_of_thread() -> int:
        return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    mine = nice_of_thread()
    with ThreadPoolExecutor(1, initializer=lower_priority, initargs=(5,)) as pool:
        assert pool.submit(nice_of_thread).result() == min(mine + 5, 19)
    with ThreadPoolExecutor(1, initializer=lower_priority, initargs=(0,)) as pool:
        assert pool.submit(nice_of_thread).result() == mine
    assert nice_of_thread() == mine


def test_a_box_without_a_person_leaves_its_landmark_turn_to_the_next_tallest() -> None:
    """max_people 1 and a tall box on the empty wall beside the demo bag's walker (a poster, say): the box's
    landmarks are not there, so the walker (the next tallest) gets the turn on that frame, and from then on
    the empty box goes after everyone else; with no spare turn (spare_landmarks 0) the walker goes without on
    the first frame only."""
    from physpose.bag import BagReader
    from physpose.interfaces import decompress, deserialize
    from physpose.resources import DETECTOR_CARD, DETECTOR_SCORE

    def landmarked(spare: int) -> list[int]:
        landmarks = OnnxModel(ROOT / "models" / "blazepose" / "pose_landmark_full.yaml")
        est = KeypointEstimator(
            landmarks,
            OnnxModel(ROOT / DETECTOR_CARD),
            EstimatorConfig(max_people=1, detect_every=1, score_threshold=DETECTOR_SCORE),
        )
        assert est.crowd is not None
        est.crowd.spare_landmarks = spare
        real = est.blazepose.detect_boxes

        def with_poster(image: np.ndarray, times: Any = None) -> tuple[np.ndarray, np.ndarray]:
            boxes, scores = real(image, times)
            poster = np.array([[2.0, 4.0, 70.0, 236.0]], np.float32)  # taller than the walker, nobody in it
            return np.concatenate([poster, boxes]), np.concatenate([np.array([0.9], np.float32), scores])

        est.blazepose.detect_boxes = with_poster  # type: ignore[method-assign]
        out = []
        try:
            with BagReader(ROOT / "recordings" / "demo_walk.mcap") as r:
                for k, m in enumerate(r.messages(["/cam0/image_raw/compressed"])):
                    image, _ = decompress(deserialize(m.data, "sensor_msgs/msg/CompressedImage"), "rgb8")
                    res = est(np.asarray(image))
                    out.append(int((res.keypoints[..., 2] > 0).any(axis=1).sum()))
                    if k == 9:
                        break
        finally:
            est.close()
        return out

    assert landmarked(1) == [1] * 10
    assert landmarked(0) == [0] + [1] * 9


def test_the_people_after_the_nearest_get_the_far_landmark_model() -> None:
    """With a far model (BlazePose lite), the near_people tallest landmarked get the main model and the rest
    the far one: counted by each model's passes on the demo bag's walker (one person: near_people 1 gives the
    main model only, 0 the lite one only); a far model of another input is refused."""
    from physpose.bag import BagReader
    from physpose.interfaces import decompress, deserialize
    from physpose.resources import DETECTOR_CARD, DETECTOR_SCORE

    full = OnnxModel(ROOT / "models" / "blazepose" / "pose_landmark_full.yaml")
    lite = OnnxModel(ROOT / "models" / "blazepose" / "pose_landmark_lite.yaml")
    detector = OnnxModel(ROOT / DETECTOR_CARD)
    assert lite.card.name == "blazepose-lite" and lite.card.input == full.card.input

    def passes(near: int) -> tuple[int, int, int]:
        counts = {"full": 0, "lite": 0}
        for name, model in (("full", full), ("lite", lite)):
            real = model.run

            def counted(tensor: Any, real: Any = real, name: str = name) -> Any:
                counts[name] += 1
                return real(tensor)

            model.run = counted  # type: ignore[method-assign]
        config = EstimatorConfig(max_people=1, detect_every=1, score_threshold=DETECTOR_SCORE, near_people=near)
        est = KeypointEstimator(full, detector, config, far=lite)
        landmarked = 0
        try:
            with BagReader(ROOT / "recordings" / "demo_walk.mcap") as r:
                for k, m in enumerate(r.messages(["/cam0/image_raw/compressed"])):
                    image, _ = decompress(deserialize(m.data, "sensor_msgs/msg/CompressedImage"), "rgb8")
                    landmarked += int((est(np.asarray(image)).keypoints[..., 2] > 0).any())
                    if k == 9:
                        break
        finally:
            est.close()
            del full.run, lite.run  # the instances' own run again
        return counts["full"], counts["lite"], landmarked

    main_only, lite_only = passes(1), passes(0)
    assert main_only[1] == 0 and main_only[0] >= 10 and main_only[2] >= 9
    assert lite_only[0] == 0 and lite_only[1] >= 10 and lite_only[2] >= 9  # the walker found by lite too
    from physpose.keypoints.crowd import CrowdPose

    narrow = OnnxModel(ROOT / "models" / "blazepose" / "pose_landmark_lite.yaml")
    narrow.card = dataclasses.replace(narrow.card, input=dataclasses.replace(narrow.card.input, width=192))
    est = KeypointEstimator(full, detector, EstimatorConfig(max_people=1, score_threshold=DETECTOR_SCORE))
    assert est.blazepose is not None
    with pytest.raises(ValueError, match="same input"):
        CrowdPose(est.blazepose, far=narrow)
    est.close()
