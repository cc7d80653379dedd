"""The keypoint pipeline: an image in, every person's keypoints, boxes, scores and track ids out.

A bottom-up model (yolo_pose) sees the letterboxed image once. BlazePose (physpose.keypoints.blazepose)
runs its own detector and follows each person by a rotated region from the previous landmarks.
A top-down model (heatmap, simcc) sees one crop per tracked person; the person boxes come from an
optional detector model, every `detect_every` frames and whenever nobody is followed, and from the
crop tracker in between. Times are measured per stage so that the node and benchmarks/vision.py can
say where a frame's milliseconds go.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from physpose.keypoints.blazepose import BlazePose, BlazePoseConfig, BlazePoseResult
from physpose.keypoints.boxtrack import BoxTrackerConfig
from physpose.keypoints.card import KeypointsCard
from physpose.keypoints.crowd import CrowdPose, CrowdResult
from physpose.keypoints.decoders import (
    Detections,
    decode_boxes,
    decode_heatmap,
    decode_simcc,
    decode_yolo,
    decode_yolo_pose,
)
from physpose.keypoints.errors import KeypointsError
from physpose.keypoints.model import OnnxModel
from physpose.keypoints.preprocess import CropTransform, crop_for_box, letterbox, make_input
from physpose.keypoints.tracker import Track, Tracker, keypoint_box

__all__ = ["EstimatorConfig", "KeypointEstimator", "PoseResult", "StageTimes"]

F32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class EstimatorConfig:
    score_threshold: float = 0.3  # people: detector score, or a top-down pose's mean keypoint confidence
    keypoint_threshold: float = 0.3  # keypoints that count for a person's box and for body points
    iou_threshold: float = 0.45  # non-maximum suppression, and tracks merged as duplicates
    track_iou: float = 0.3  # least overlap of a person's boxes in consecutive frames to keep its id
    max_people: int = 8
    detect_every: int = 1  # top-down with a detector: run it every n-th frame (and when nobody is followed)
    presence_threshold: float = 0.5  # blazepose: least pose presence to keep following a person
    detect_async: bool = False  # blazepose: newcomers' detection on a worker thread, merged on the next frame
    detector_nice: int = 0  # ... that thread's nice above the caller's (Linux): the frame's own work first
    near_people: int = 3  # blazepose with a box detector and a `far` landmark model: the tallest this many get
    # the main landmark model, the rest the far (lighter) one
    low_score: float = 0.2  # blazepose with a box detector: weaker detections that keep a tracked person
    reid_similarity: float = 0.0  # blazepose with a box detector: least colour similarity for a lost person's
    # id to be taken back by a detection near where they were (physpose.keypoints.boxtrack; 0: never, the
    # default since the tracks coast at constant velocity: models/movenet/README.md, 2026-12-25)
    measure_overlap: float = 0.05  # blazepose with a box detector: landmarks move a person's box between
    # detections only while no other person's box overlaps it by this IoU (1: always; physpose.keypoints.crowd)
    hidden_frames: int = 30  # blazepose with a box detector: frames a person hidden behind a nearer one (neither
    # detected nor landmarked) is still reported where their track coasts (0: detect_every frames, as anyone)


@dataclass
class StageTimes:
    preprocess_s: float = 0.0
    inference_s: float = 0.0
    decode_s: float = 0.0

    @property
    def total_s(self) -> float:
        return self.preprocess_s + self.inference_s + self.decode_s


@dataclass
class PoseResult:
    """keypoints (N, K, 3) u, v in source pixels and confidence; boxes (N, 4); scores (N,); track_ids (N,)."""

    keypoints: F32
    boxes: F32
    scores: F32
    track_ids: npt.NDArray[np.int32]
    times: StageTimes = field(default_factory=StageTimes)
    landmarks: F32 | None = None  # blazepose: (N, 33, 5) u, v, z (pixels), visibility, presence
    world: F32 | None = None  # blazepose: (N, 33, 3) world landmarks, metres, hip-centred
    detected: bool = False  # a box detector's people were merged on this frame (the crowd pipeline)

    @classmethod
    def empty(cls, num_keypoints: int, times: StageTimes) -> PoseResult:
        return cls(
            np.zeros((0, num_keypoints, 3), np.float32),
            np.zeros((0, 4), np.float32),
            np.zeros(0, np.float32),
            np.zeros(0, np.int32),
            times,
        )


class KeypointEstimator:
    """Runs a pose model (and optionally a person detector) on RGB images, frame after frame."""

    def __init__(
        self,
        pose: OnnxModel,
        detector: OnnxModel | None = None,
        config: EstimatorConfig | None = None,
        far: OnnxModel | None = None,
    ):
        if pose.card.is_detector:
            raise KeypointsError(f"{pose.card.path} describes a {pose.card.decoder.type} detector, not a pose model")
        if detector is not None and not detector.card.is_detector:
            raise KeypointsError(f"{detector.card.path} is a {detector.card.decoder.type} pose model, not a detector")
        self.blazepose: BlazePose | None = None
        self.crowd: CrowdPose | None = None
        if pose.card.tracks_itself:
            if detector is None:
                raise KeypointsError(f"{pose.card.path}: a blazepose model needs its blazepose_detector")
            c = config or EstimatorConfig()
            low = min(c.low_score, c.score_threshold)  # a box detector's weakest people kept
            self.blazepose = BlazePose(
                pose,
                detector,
                BlazePoseConfig(
                    c.score_threshold,
                    c.presence_threshold,
                    c.iou_threshold,
                    c.max_people,
                    c.detect_every,
                    detect_async=c.detect_async,
                    box_threshold=low,
                    detector_nice=c.detector_nice,
                ),
            )
            if self.blazepose.boxes_only:  # a person-box detector: everyone, followed by the box tracker
                tracker = BoxTrackerConfig(
                    high_score=c.score_threshold, low_score=low, reid_similarity=c.reid_similarity
                )
                self.crowd = CrowdPose(
                    self.blazepose,
                    tracker,
                    far=far,
                    near_people=c.near_people,
                    measure_overlap=c.measure_overlap,
                    hidden_frames=c.hidden_frames,
                )
        elif detector is not None and detector.card.decoder.type == "blazepose_detector":
            raise KeypointsError(f"{detector.card.path}: the blazepose detector only works with a blazepose model")
        elif detector is not None and not pose.card.top_down:
            raise KeypointsError(f"{pose.card.path}: a {pose.card.decoder.type} model finds people itself; no detector")
        self.pose = pose
        self.detector = detector
        self.config = config or EstimatorConfig()
        if self.config.max_people < 1 or self.config.detect_every < 1:
            raise KeypointsError("max_people and detect_every must be at least 1")
        self.tracker = Tracker(self.config.max_people, self.config.track_iou)
        self.frames = 0

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        return self.pose.card.keypoints

    def reset(self) -> None:
        """Forget everyone followed (the next image is a new scene); the models stay loaded."""
        if self.crowd is not None:
            self.crowd.reset()
        if self.blazepose is not None:
            self.blazepose.reset()
        self.tracker.tracks = []
        self.frames = 0

    def close(self) -> None:
        """Stops BlazePose's detector thread, if it started one."""
        if self.crowd is not None:
            self.crowd.close()
        if self.blazepose is not None:
            self.blazepose.close()

    def __call__(self, image: npt.NDArray[np.uint8]) -> PoseResult:
        """People in an (H, W, 3) uint8 RGB image. KeypointsError for outputs that cannot be decoded."""
        times = StageTimes()
        self.frames += 1
        if self.crowd is not None:
            return self._crowd(self.crowd(image), times)
        if self.blazepose is not None:
            return self._blazepose(self.blazepose(image), times)
        if self.pose.card.top_down:
            return self._top_down(image, times)
        transform = letterbox(image.shape[1], image.shape[0], self.pose.card.input.width, self.pose.card.input.height)
        found = self._detect(self.pose, image, transform, times)
        if len(found) == 0:
            self.tracker.assign(found.boxes, found.scores)
            return PoseResult.empty(len(self.keypoint_names), times)
        assert found.keypoints is not None
        keypoints = found.keypoints.copy()
        keypoints[..., :2] = transform.to_source(keypoints[..., :2])
        boxes = transform.box_to_source(found.boxes)
        ids = self.tracker.assign(boxes, found.scores)
        return PoseResult(keypoints, boxes, found.scores.astype(np.float32), ids, times)

    def _detect(
        self, model: OnnxModel, image: npt.NDArray[np.uint8], t: CropTransform, times: StageTimes
    ) -> Detections:
        """A whole-image model's people, in its input's pixels."""
        cfg, card = self.config, model.card
        start = time.perf_counter()
        tensor = make_input(image, [t], card.input)
        mid = time.perf_counter()
        outputs = model.run(tensor)
        end = time.perf_counter()
        kind = card.decoder.type
        if kind == "yolo_pose":
            found = decode_yolo_pose(
                outputs[0],
                len(card.keypoints),
                cfg.score_threshold,
                cfg.iou_threshold,
                cfg.max_people,
                model.output_names[0],
            )
        elif kind == "yolo":
            found = decode_yolo(
                outputs[0],
                card.decoder.person_class,
                cfg.score_threshold,
                cfg.iou_threshold,
                cfg.max_people,
                model.output_names[0],
            )
        else:
            labels = outputs[1] if len(outputs) > 1 else None
            found = decode_boxes(
                outputs[0],
                labels,
                card.decoder.person_class,
                cfg.score_threshold,
                cfg.max_people,
                model.output_names[0],
            )
        times.preprocess_s += mid - start
        times.inference_s += end - mid
        times.decode_s += time.perf_counter() - end
        return found

    def _top_down(self, image: npt.NDArray[np.uint8], times: StageTimes) -> PoseResult:
        cfg, card = self.config, self.pose.card
        height, width = image.shape[:2]
        if self.detector is not None and (not self.tracker.tracks or (self.frames - 1) % cfg.detect_every == 0):
            d = self.detector.card.input
            transform = letterbox(width, height, d.width, d.height)
            found = self._detect(self.detector, image, transform, times)
            self.tracker.seed(transform.box_to_source(found.boxes), found.scores)
        elif self.detector is None and not self.tracker.tracks:
            self.tracker.start(np.array([0, 0, width - 1, height - 1], np.float32))
        tracks = list(self.tracker.tracks)
        if not tracks:
            return PoseResult.empty(len(self.keypoint_names), times)
        start = time.perf_counter()
        transforms = [crop_for_box(t.box, card.input.width, card.input.height, card.crop_padding) for t in tracks]
        tensor = make_input(image, transforms, card.input)
        mid = time.perf_counter()
        outputs = self.pose.run(tensor)
        end = time.perf_counter()
        if card.decoder.type == "heatmap":
            decoded = decode_heatmap(outputs[0], card.input.width, card.input.height, self.pose.output_names[0])
        else:
            decoded = decode_simcc(outputs[0], outputs[1], card.decoder.split_ratio, self.pose.output_names)
        if decoded.shape[0] != len(tracks):
            raise KeypointsError(f"{card.model_path} returned {decoded.shape[0]} poses for {len(tracks)} crops")
        keep: list[tuple[Track, F32, float]] = []
        points: dict[int, F32] = {}
        for track, transform, pose in zip(tracks, transforms, decoded, strict=True):
            pose[:, :2] = transform.to_source(pose[:, :2])
            score = float(pose[:, 2].mean())
            box = keypoint_box(pose, cfg.keypoint_threshold)
            if box is None or score < cfg.score_threshold:
                continue
            keep.append((track, box, score))
            points[track.id] = pose
        survivors = self.tracker.update(keep, cfg.iou_threshold)
        times.preprocess_s += mid - start
        times.inference_s += end - mid
        times.decode_s += time.perf_counter() - end
        if not survivors:
            return PoseResult.empty(len(self.keypoint_names), times)
        return PoseResult(
            np.stack([points[t.id] for t in survivors]).astype(np.float32),
            np.stack([t.box for t in survivors]).astype(np.float32),
            np.array([t.score for t in survivors], np.float32),
            np.array([t.id for t in survivors], np.int32),
            times,
        )

    def _blazepose(self, found: BlazePoseResult, times: StageTimes) -> PoseResult:
        t = found.times
        times.preprocess_s += t.preprocess_s
        times.inference_s += t.detector_s + t.landmarks_s
        times.decode_s += t.decode_s
        if not found.people:
            return PoseResult.empty(len(self.keypoint_names), times)
        index = list(self.pose.card.decoder.landmarks)
        landmarks = np.stack([p.landmarks for p in found.people]).astype(np.float32)
        keypoints = np.ascontiguousarray(landmarks[:, index][..., [0, 1, 3]])  # u, v, visibility
        lo, hi = landmarks[..., :2].min(axis=1), landmarks[..., :2].max(axis=1)
        return PoseResult(
            keypoints,
            np.concatenate([lo, hi], axis=1).astype(np.float32),
            np.array([p.presence for p in found.people], np.float32),
            np.array(found.track_ids, np.int32),
            times,
            landmarks,
            np.stack([p.world for p in found.people]).astype(np.float32),
        )

    def _crowd(self, found: CrowdResult, times: StageTimes) -> PoseResult:
        """Everyone tracked; the people without landmarks have keypoints of confidence 0 (their box only)."""
        t = found.times
        times.preprocess_s += t.preprocess_s
        times.inference_s += t.detector_s + t.landmarks_s
        times.decode_s += t.decode_s
        n, k = len(found.people), len(self.keypoint_names)
        if not n:
            return replace(PoseResult.empty(k, times), detected=found.detected)
        index = list(self.pose.card.decoder.landmarks)
        keypoints = np.zeros((n, k, 3), np.float32)
        landmarks = np.zeros((n, 33, 5), np.float32)
        world = np.zeros((n, 33, 3), np.float32)
        scores = np.zeros(n, np.float32)
        for i, person in enumerate(found.people):
            scores[i] = person.score
            if person.frame is not None:
                landmarks[i] = person.frame.landmarks
                world[i] = person.frame.world
                keypoints[i] = person.frame.landmarks[index][:, [0, 1, 3]]
            else:  # the box only: every keypoint at the box's centre, confidence 0
                keypoints[i, :, :2] = (person.box[:2] + person.box[2:]) / 2
        boxes = np.stack([p.box for p in found.people]).astype(np.float32)
        ids = np.array([p.track_id for p in found.people], np.int32)
        return PoseResult(keypoints, boxes, scores, ids, times, landmarks, world, found.detected)


def describe(card: KeypointsCard) -> str:
    """One line about a model for logs."""
    return f"{card.name} ({card.decoder.type}, {card.input.width}x{card.input.height}, {card.licence})"
