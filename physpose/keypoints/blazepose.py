"""BlazePose (MediaPipe Pose): a person detector that finds people, a landmark model that follows them.

The pipeline is MediaPipe's pose_landmark graph, reimplemented around two ONNX models:

- the detector sees the whole image letterboxed to 224x224 and outputs, per SSD anchor, a box (the
  face) and 4 keypoints (hip centre, a point encoding the full body's size and rotation, shoulder
  centre, the upper body's point), relative to the anchor in units of 1/224; scores are logits. The
  2254 anchors are generated as MediaPipe's SsdAnchorsCalculator does for the pose detector (5 layers,
  strides 8, 16, 32, 32, 32, offset 0.5, aspect ratio 1 plus the interpolated one, fixed size), and
  overlapping detections are merged by weighted non-maximum suppression;
- a detection becomes a rotated square region of interest: centred on the hip centre, its side
  2 x 1.25 x the distance to the size point, rotated so that the body points up (the hip → size point
  vector at 90 degrees);
- the landmark model sees that region as a 256x256 crop and outputs 39 points (x, y, z in crop pixels,
  visibility and presence logits; the first 33 are the body landmarks, 33 and 34 the centre and size
  points of the next region), a pose presence probability and 39 world points in metres (hip-centred);
- the next frame's region comes from landmarks 33 and 34 the same way (scale 1.25), so the detector runs
  only to find people: when nobody is followed, when someone was lost (again in that same frame), and
  every `detect_every` frames for newcomers. A detection that overlaps someone followed is ignored; two
  followed regions that converge on one person are merged into the older track. With `detect_async`,
  the newcomers' detection (only that one: not the first, nor the one after a loss) runs on a worker
  thread while the frame's landmarks and whatever follows them downstream run, and its people are added
  on the next frame (waiting for it if it is not done): off the critical path on two cores, and as
  deterministic as the synchronous way (always merged one frame later).

All image coordinates are source pixels with pixel centres at integers (the project's convention);
MediaPipe's normalized coordinates have 0 at the image's edge, hence the half-pixel shifts.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from physpose.keypoints.blazepose_detector import (
    DETECTOR_INPUT,
    NUM_ANCHORS,
    BlazePoseDetections,
    decode_detections,
    sigmoid,
    ssd_anchors,
    weighted_nms,
)
from physpose.keypoints.decoders import check_finite, decode_boxes, decode_centernet, decode_nanodet, decode_yolo, iou
from physpose.keypoints.errors import KeypointsError
from physpose.keypoints.model import OnnxModel
from physpose.keypoints.preprocess import letterbox, make_input

__all__ = [
    "BLAZEPOSE_33",
    "BOX_DETECTORS",
    "DETECTOR_INPUT",
    "NUM_ANCHORS",
    "BlazePose",
    "BlazePoseConfig",
    "BlazePoseDetections",
    "BlazePoseFrame",
    "BlazePoseTimes",
    "Roi",
    "decode_detections",
    "decode_landmarks",
    "landmark_extent",
    "lower_priority",
    "roi_from_box",
    "roi_from_points",
    "ssd_anchors",
    "weighted_nms",
]

F32 = npt.NDArray[np.float32]

BLAZEPOSE_33: tuple[str, ...] = (
    "nose",
    "left_eye_inner",
    "left_eye",
    "left_eye_outer",
    "right_eye_inner",
    "right_eye",
    "right_eye_outer",
    "left_ear",
    "right_ear",
    "mouth_left",
    "mouth_right",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_pinky",
    "right_pinky",
    "left_index",
    "right_index",
    "left_thumb",
    "right_thumb",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_heel",
    "right_heel",
    "left_foot_index",
    "right_foot_index",
)
NUM_LANDMARKS = 39  # 33 body landmarks, then the next region's centre and size points, then 4 unused
DETECTION_ROI_SCALE = 1.25  # pose_detection_to_roi: RectTransformation scale_x, scale_y
BOX_DETECTORS = ("nanodet", "centernet", "yolo", "boxes")  # person-box detectors BlazePose can take newcomers from
LANDMARK_ROI_SCALE = 1.25  # from landmarks: 1.25 follows the demo render far better than 1.5 (README there)


@dataclass(frozen=True)
class Affine:
    """A 2x3 affine map of source pixels to input pixels (a preprocess.Warp)."""

    m: npt.NDArray[np.float64]

    def matrix(self) -> npt.NDArray[np.float64]:
        return self.m


@dataclass(frozen=True)
class Roi:
    """A rotated square of the source image: centre (pixels, centres at integers), side, rotation
    (radians; the crop's up is the image's up rotated by `angle`, counter-clockwise as MediaPipe's)."""

    cx: float
    cy: float
    size: float
    angle: float

    def warp(self, side: int) -> Affine:
        """The map from source pixels to the pixels of a `side` x `side` crop of this region."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        k = side / self.size
        # crop = k * R(-angle) (source - centre) + (side/2 - 0.5)
        rot = np.array([[c, s], [-s, c]]) * k
        shift = side / 2 - 0.5 - rot @ np.array([self.cx, self.cy])
        return Affine(np.hstack([rot, shift[:, None]]))

    def to_source(self, points: F32, side: int) -> F32:
        """(..., 2) continuous crop coordinates (0 at the crop's edge, as the landmark model outputs them)
        → source pixels."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        rel = (points / side - 0.5) * self.size
        x = c * rel[..., 0] - s * rel[..., 1] + self.cx
        y = s * rel[..., 0] + c * rel[..., 1] + self.cy
        return np.stack([x, y], axis=-1).astype(np.float32)

    def box(self) -> F32:
        """The axis-aligned bounding box of the square (u0, v0, u1, v1)."""
        half = self.size / 2 * (abs(math.cos(self.angle)) + abs(math.sin(self.angle)))
        return np.array([self.cx - half, self.cy - half, self.cx + half, self.cy + half], np.float32)


def roi_from_box(box: npt.NDArray[np.floating]) -> Roi:
    """The region of interest of an upright person's full-body box (u0, v0, u1, v1): centred on the box
    (the hips are near its middle), its side DETECTION_ROI_SCALE times the box's longer side, as
    `roi_from_points` makes from the detector's hip centre and full-body size point."""
    u0, v0, u1, v1 = (float(x) for x in box)
    return Roi((u0 + u1) / 2, (v0 + v1) / 2, DETECTION_ROI_SCALE * max(u1 - u0, v1 - v0, 1.0), 0.0)


def roi_from_points(centre: F32, scale_point: F32, scale: float) -> Roi:
    """MediaPipe's AlignmentPointsRects (target angle 90 degrees) then RectTransformation (square_long):
    the square centred on `centre`, side 2 * |scale_point - centre| * `scale`, rotated so that the vector
    centre → scale point points up in the crop."""
    dx, dy = float(scale_point[0] - centre[0]), float(scale_point[1] - centre[1])
    angle = math.pi / 2 - math.atan2(-dy, dx)
    angle = angle - 2 * math.pi * math.floor((angle + math.pi) / (2 * math.pi))
    return Roi(float(centre[0]), float(centre[1]), 2.0 * math.hypot(dx, dy) * scale, angle)


@dataclass
class BlazePoseFrame:
    """One person's landmarks: (33, 5) u, v (source pixels), z (pixels, relative to the hips),
    visibility, presence; world (33, 3) metres, hip-centred; the pose presence; the region they came from
    and the region for the next frame."""

    landmarks: F32
    world: F32
    presence: float
    roi: Roi
    next_roi: Roi


def decode_landmarks(
    raw: F32,
    flag: F32,
    world: F32,
    roi: Roi,
    side: int,
    heatmap: F32 | None = None,
    names: tuple[str, ...] = ("Identity", "Identity_1", "Identity_4", "Identity_3"),
) -> BlazePoseFrame:
    """The landmark model's outputs for one crop of `roi` → landmarks in source pixels (MediaPipe's
    TensorsToLandmarks with sigmoid visibility and presence, the heatmap refinement with a 7x7 kernel,
    LandmarkProjection and WorldLandmarkProjection)."""
    if raw.size != NUM_LANDMARKS * 5:
        raise KeypointsError(f"model output {names[0]} has shape {list(raw.shape)}; expected [1, {NUM_LANDMARKS * 5}]")
    if flag.size != 1:
        raise KeypointsError(f"model output {names[1]} has shape {list(flag.shape)}; expected [1, 1]")
    if world.size != NUM_LANDMARKS * 3:
        raise KeypointsError(
            f"model output {names[2]} has shape {list(world.shape)}; expected [1, {NUM_LANDMARKS * 3}]"
        )
    for name, array in zip(names, (raw, flag, world), strict=False):
        check_finite(name, array)
    points = raw.reshape(NUM_LANDMARKS, 5).astype(np.float32)
    xy = points[:, :2].copy()
    if heatmap is not None:
        xy = _refine(xy, heatmap, side, names[3])
    uv = roi.to_source(xy, side)
    out = np.empty((len(BLAZEPOSE_33), 5), np.float32)
    out[:, :2] = uv[:33]
    out[:, 2] = points[:33, 2] / side * roi.size
    out[:, 3] = sigmoid(points[:33, 3])
    out[:, 4] = sigmoid(points[:33, 4])
    c, s = math.cos(roi.angle), math.sin(roi.angle)
    w = world.reshape(NUM_LANDMARKS, 3)[:33].astype(np.float32)
    rotated = np.stack([c * w[:, 0] - s * w[:, 1], s * w[:, 0] + c * w[:, 1], w[:, 2]], axis=1).astype(np.float32)
    next_roi = roi_from_points(uv[33], uv[34], LANDMARK_ROI_SCALE)
    return BlazePoseFrame(out, rotated, float(np.clip(flag.reshape(-1)[0], 0.0, 1.0)), roi, next_roi)


def _refine(xy: F32, heatmap: F32, side: int, name: str, kernel: int = 7, min_confidence: float = 0.5) -> F32:
    """MediaPipe's RefineLandmarksFromHeatmap: each landmark moved to the confidence-weighted mean of the
    (sigmoid) heatmap in a kernel x kernel window around it, where the window's peak is confident enough."""
    maps = heatmap.reshape(heatmap.shape[-3:]) if heatmap.ndim == 4 else heatmap
    if maps.ndim != 3 or maps.shape[2] < NUM_LANDMARKS:
        raise KeypointsError(f"model output {name} has shape {list(heatmap.shape)}; expected [1, h, w, 39]")
    check_finite(name, maps)
    h, w = maps.shape[:2]
    n = NUM_LANDMARKS
    offset = np.arange(kernel) - kernel // 2
    # every landmark's kernel x kernel window at once (cells outside the map weigh 0)
    xs = (xy[:n, 0] / side * w).astype(np.int64)[:, None] + offset  # (n, kernel) cell columns
    ys = (xy[:n, 1] / side * h).astype(np.int64)[:, None] + offset
    inside = ((ys >= 0) & (ys < h))[:, :, None] & ((xs >= 0) & (xs < w))[:, None, :]  # (n, kernel, kernel)
    cells = maps[np.clip(ys, 0, h - 1)[:, :, None], np.clip(xs, 0, w - 1)[:, None, :], np.arange(n)[:, None, None]]
    window = np.where(inside, sigmoid(cells), 0.0)
    total = window.sum(axis=(1, 2))
    ok = inside.any(axis=(1, 2)) & (window.max(axis=(1, 2)) >= min_confidence) & (total > 0)
    out = xy.copy()
    if ok.any():
        t = total[ok]
        # MediaPipe weights cell indices and maps them back by dividing by the heatmap size
        out[ok, 0] = (xs[ok, None, :] * window[ok]).sum(axis=(1, 2)) / t / w * side
        out[ok, 1] = (ys[ok, :, None] * window[ok]).sum(axis=(1, 2)) / t / h * side
    return out


def lower_priority(nice: int) -> None:
    """The calling thread's nice raised by `nice` (Linux: a thread's own priority; where the OS has no
    per-thread nice, or refuses, nothing changes)."""
    if nice <= 0 or not hasattr(os, "setpriority"):
        return
    tid = threading.get_native_id()
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, tid, min(os.getpriority(os.PRIO_PROCESS, tid) + nice, 19))


@dataclass(frozen=True)
class BlazePoseConfig:
    score_threshold: float = 0.5  # detector score of a new person
    presence_threshold: float = 0.5  # pose presence to keep following a person (MediaPipe's 0.5)
    iou_threshold: float = 0.3  # weighted NMS of detections; overlap of followed people merged as one
    max_people: int = 8
    detect_every: int = 10  # run the detector every n-th frame for newcomers (and whenever nobody is followed)
    refine: bool = True  # heatmap refinement of the landmarks
    detect_async: bool = False  # newcomers' detection on a worker thread, merged on the next frame
    box_threshold: float = 0.3  # a box detector's least person score
    detector_nice: int = 0  # with detect_async: the worker thread's nice above the caller's (Linux threads;
    # elsewhere ignored): on a loaded machine the detector runs later and less often, the frames keep their rate


@dataclass
class BlazePoseTimes:
    detector_s: float = 0.0
    landmarks_s: float = 0.0
    preprocess_s: float = 0.0
    decode_s: float = 0.0


@dataclass
class _Track:
    id: int
    roi: Roi
    frame: BlazePoseFrame | None = None


@dataclass
class BlazePoseResult:
    """Everyone followed in this frame, with their track ids."""

    people: list[BlazePoseFrame]
    track_ids: list[int]
    times: BlazePoseTimes = field(default_factory=BlazePoseTimes)
    detected: bool = False  # whether detections were used in this frame (async: the previous frame's)


class BlazePose:
    """Detector + landmark model, frame after frame, one region of interest per followed person."""

    def __init__(self, landmarks: OnnxModel, detector: OnnxModel, config: BlazePoseConfig | None = None) -> None:
        if landmarks.card.decoder.type != "blazepose":
            raise KeypointsError(f"{landmarks.card.path} is a {landmarks.card.decoder.type} model, not blazepose")
        if detector.card.decoder.type not in (*BOX_DETECTORS, "blazepose_detector"):
            raise KeypointsError(
                f"{detector.card.path} is a {detector.card.decoder.type} model, not a person detector "
                f"(blazepose_detector or one of {', '.join(BOX_DETECTORS)})"
            )
        self.boxes_only = detector.card.decoder.type != "blazepose_detector"  # a detector of person boxes
        self.landmarks, self.detector = landmarks, detector
        self.config = config or BlazePoseConfig()
        if self.config.max_people < 1 or self.config.detect_every < 1:
            raise KeypointsError("max_people and detect_every must be at least 1")
        self.anchors = ssd_anchors()
        self.side = landmarks.card.input.width
        self.tracks: list[_Track] = []
        self.frames = 0
        self._next_id = 1
        self._pool: ThreadPoolExecutor | None = None
        self._pending: Future[tuple[list[tuple[Roi, float]], BlazePoseTimes]] | None = None

    def detect(self, image: npt.NDArray[np.uint8], times: BlazePoseTimes | None = None) -> list[tuple[Roi, float]]:
        """Regions of interest (and detector scores) of the people MediaPipe's detector finds in the image (a
        box detector's people are followed by physpose.keypoints.crowd, from `detect_boxes`)."""
        if self.boxes_only:
            raise KeypointsError(f"{self.detector.card.path} is a box detector: its people go through CrowdPose")
        times = times if times is not None else BlazePoseTimes()
        card = self.detector.card
        start = time.perf_counter()
        t = letterbox(image.shape[1], image.shape[0], card.input.width, card.input.height)
        tensor = make_input(image, [t], card.input)
        mid = time.perf_counter()
        raw_boxes, raw_scores = self.detector.run(tensor)[:2]
        end = time.perf_counter()
        cfg = self.config
        found = decode_detections(
            raw_boxes,
            raw_scores,
            self.anchors,
            cfg.score_threshold,
            cfg.iou_threshold,
            cfg.max_people,
            (self.detector.output_names[0], self.detector.output_names[1]),
        )
        rois = []
        for points, score in zip(found.keypoints, found.scores, strict=True):
            source = t.to_source(points - 0.5)  # continuous input coordinates → input pixels → source
            rois.append((roi_from_points(source[0], source[1], DETECTION_ROI_SCALE), float(score)))
        times.preprocess_s += mid - start
        times.detector_s += end - mid
        times.decode_s += time.perf_counter() - end
        return rois

    def detect_boxes(self, image: npt.NDArray[np.uint8], times: BlazePoseTimes | None = None) -> tuple[F32, F32]:
        """A box detector's people: boxes (M, 4) in source pixels and scores (M,), the tallest first."""
        times = times if times is not None else BlazePoseTimes()
        card = self.detector.card
        start = time.perf_counter()
        t = letterbox(image.shape[1], image.shape[0], card.input.width, card.input.height)
        tensor = make_input(image, [t], card.input)
        mid = time.perf_counter()
        outputs = self.detector.run(tensor)
        end = time.perf_counter()
        cfg, kind, names = self.config, card.decoder.type, tuple(self.detector.output_names)
        cap = max(4 * cfg.max_people, 32)  # people beyond max_people are kept as boxes
        if kind == "nanodet":
            half = len(outputs) // 2
            found = decode_nanodet(
                outputs[:half],
                outputs[half:],
                card.input.width,
                card.input.height,
                card.decoder.person_class,
                cfg.box_threshold,
                0.5,
                cap,
                names,
            )
        elif kind == "centernet":
            found = decode_centernet(
                outputs[0], outputs[1], outputs[2], card.input.width, card.input.height, cfg.box_threshold, cap, names
            )
        elif kind == "yolo":
            found = decode_yolo(outputs[0], card.decoder.person_class, cfg.box_threshold, 0.5, cap, names[0])
        else:
            found = decode_boxes(
                outputs[0],
                outputs[1] if len(outputs) > 1 else None,
                card.decoder.person_class,
                cfg.box_threshold,
                cap,
                names[0],
            )
        boxes = t.box_to_source(found.boxes)
        order = np.argsort(-(boxes[:, 3] - boxes[:, 1]), kind="stable")
        times.preprocess_s += mid - start
        times.detector_s += end - mid
        times.decode_s += time.perf_counter() - end
        return np.ascontiguousarray(boxes[order]), np.ascontiguousarray(found.scores[order])

    def landmarks_in(
        self,
        image: npt.NDArray[np.uint8],
        roi: Roi,
        times: BlazePoseTimes | None = None,
        model: OnnxModel | None = None,
    ) -> BlazePoseFrame:
        """The landmark model (or `model`, another BlazePose landmark model of the same input size) on one
        region of interest."""
        times = times if times is not None else BlazePoseTimes()
        model = self.landmarks if model is None else model
        card = model.card
        start = time.perf_counter()
        tensor = make_input(image, [roi.warp(self.side)], card.input)
        mid = time.perf_counter()
        outputs = model.run(tensor)
        end = time.perf_counter()
        names = tuple(model.output_names)
        frame = decode_landmarks(
            outputs[0],
            outputs[1],
            outputs[2],
            roi,
            self.side,
            outputs[3] if self.config.refine and len(outputs) > 3 else None,
            names,
        )
        times.preprocess_s += mid - start
        times.landmarks_s += end - mid
        times.decode_s += time.perf_counter() - end
        return frame

    def __call__(self, image: npt.NDArray[np.uint8]) -> BlazePoseResult:
        cfg = self.config
        times = BlazePoseTimes()
        detected = False
        followed = {t.id for t in self.tracks}  # a loss among these is searched for in this frame
        if self._pending is not None:  # the previous frame's newcomers
            rois, waited = self._pending.result()
            self._pending = None
            self._add(rois)
            times.detector_s += waited.detector_s
            detected = True
        searched = False  # whether this frame was searched for people (then a loss is not searched again)
        if not self.tracks or (self.frames % cfg.detect_every == 0 and not cfg.detect_async):
            detected = searched = True
            self._add(self.detect(image, times))
        elif self.frames % cfg.detect_every == 0:
            self._detect_later(image)
        self.frames += 1
        self.tracks = self._follow(image, self.tracks, [], times)
        if not searched and not followed <= {t.id for t in self.tracks}:
            # someone was lost: look for them (and anyone new) in this frame rather than the next
            detected = True
            known = len(self.tracks)
            self._add(self.detect(image, times))
            self.tracks = self._follow(image, self.tracks[known:], self.tracks[:known], times)
        return BlazePoseResult([t.frame for t in self.tracks if t.frame], [t.id for t in self.tracks], times, detected)

    def _add(self, rois: list[tuple[Roi, float]]) -> None:
        """New tracks for the detections that nobody followed already covers."""
        for roi, _score in rois:
            if len(self.tracks) >= self.config.max_people:
                break
            if any(iou(roi.box(), t.roi.box()[None])[0] > self.config.iou_threshold for t in self.tracks):
                continue  # someone already followed
            self.tracks.append(_Track(self._next_id, roi))
            self._next_id += 1

    def _follow(
        self, image: npt.NDArray[np.uint8], tracks: list[_Track], kept: list[_Track], times: BlazePoseTimes
    ) -> list[_Track]:
        """`kept` plus the tracks whose landmarks are present, each moved to its next region."""
        kept = list(kept)
        for track in tracks:
            frame = self.landmarks_in(image, track.roi, times)
            if frame.presence < self.config.presence_threshold:
                continue
            box = landmark_extent(frame.landmarks)
            others = [landmark_extent(k.frame.landmarks) for k in kept if k.frame]
            if others and float(iou(box, np.stack(others)).max()) > self.config.iou_threshold:
                continue  # two regions converged on one person: the older track keeps them
            track.frame, track.roi = frame, frame.next_roi
            kept.append(track)
        return kept

    def _detect_later(self, image: npt.NDArray[np.uint8]) -> None:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(
                1,
                thread_name_prefix="blazepose-detector",
                initializer=lower_priority,
                initargs=(self.config.detector_nice,),
            )
        copy = image.copy()  # the caller may reuse its buffer

        def run() -> tuple[list[tuple[Roi, float]], BlazePoseTimes]:
            t = BlazePoseTimes()
            return self.detect(copy, t), t

        self._pending = self._pool.submit(run)

    def reset(self) -> None:
        if self._pending is not None:
            self._pending.result()
        self._pending = None
        self.tracks = []
        self.frames = 0

    def close(self) -> None:
        """Stop the detector's worker thread (if `detect_async` started one)."""
        self.reset()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


def landmark_extent(landmarks: F32) -> F32:
    """The bounding box (u0, v0, u1, v1) of a person's 33 landmarks."""
    return np.array(
        [landmarks[:, 0].min(), landmarks[:, 1].min(), landmarks[:, 0].max(), landmarks[:, 1].max()], np.float32
    )
