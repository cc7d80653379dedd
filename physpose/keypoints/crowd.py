"""Everyone in the picture: a person detector's boxes followed by a box tracker, BlazePose's landmarks on the
nearest of them.

BlazePose alone (physpose.keypoints.blazepose) finds people with MediaPipe's detector, which looks for a
face and a torso filling a good part of its 224x224 input, and follows each by its landmarks; in a street
it finds the two or three nearest people. Here a general person detector (a box detector card: MoveNet
MultiPose's box heads in models/movenet, as the main launch runs it, or NanoDet in models/nanodet) runs
every `detect_every` frames (on a worker thread with `detect_async`, its people merged on the next frame),
physpose.keypoints.boxtrack keeps their ids, and BlazePose's landmark model runs on the `max_people`
tallest tracked people (the nearest, for a camera over a floor), each from the region its previous
landmarks give, or from its box when it has none; a box whose landmarks are not there (a poster, someone
hidden) gives its turn to the next tallest (`spare_landmarks` extra tries a frame) and waits behind the
others until its landmarks are found again. With a `far` landmark model (BlazePose lite), the people after
the `near_people` tallest landmarked get that lighter model's landmarks. With `detect_async` the detector
never holds a frame up: its people are merged into the first frame after it finishes (so the detections
depend on timing; lockstep replay turns it off), and the next run starts then; with `detector_nice` its
thread runs at a lower priority, so that on a machine without a spare core it takes what the frames leave
(later, less often) instead of slowing every frame. A frame without detections moves each person's box
along its track and corrects it by the person's landmarks (their extent, widened by the offsets measured
between that person's landmarks and detector box when both were last seen), but only while no other person's
box overlaps theirs (`measure_overlap`): where people overlap, a landmark region slides onto the nearer one,
and the box and id with it. A person whose box coasts out of the picture is dropped (`BoxTracker.drop_outside`),
so that no newcomer takes their id. People beyond `max_people` are reported with their box and no keypoints,
for the ground-plane tracker. A person neither detected nor landmarked is reported for `detect_every` frames
(until the next detection can confirm them), or for `hidden_frames` while at least `HIDDEN_COVER` of their
box is behind a nearer person's box (lower in the picture): someone who walks behind another is still there,
at the place their track coasts to, rather than gone for the second they are hidden.
"""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from physpose.keypoints.appearance import colour_features
from physpose.keypoints.blazepose import (
    BlazePose,
    BlazePoseFrame,
    BlazePoseTimes,
    Roi,
    landmark_extent,
    lower_priority,
    roi_from_box,
)
from physpose.keypoints.boxtrack import BoxTrack, BoxTracker, BoxTrackerConfig
from physpose.keypoints.decoders import iou
from physpose.keypoints.model import OnnxModel

__all__ = ["CrowdPerson", "CrowdPose", "CrowdResult"]

F32 = npt.NDArray[np.float32]

HIDDEN_COVER = 0.3  # the share of a person's box behind a nearer person's box that counts as hidden


@dataclass
class CrowdPerson:
    track_id: int
    box: F32  # (4,) full-body box, source pixels
    score: float  # the detector's last score of the person
    frame: BlazePoseFrame | None  # the landmarks, for the max_people nearest


@dataclass
class CrowdResult:
    people: list[CrowdPerson]
    times: BlazePoseTimes = field(default_factory=BlazePoseTimes)
    detected: bool = False


@dataclass
class _Landmarked:
    roi: Roi  # where to look next
    offsets: F32 | None = None  # detector box - landmark extent, when both were last seen


class CrowdPose:
    """Frame after frame: `__call__(image)`; `close()` stops the detector's worker thread."""

    def __init__(
        self,
        blazepose: BlazePose,
        tracker: BoxTrackerConfig | None = None,
        spare_landmarks: int = 1,
        far: OnnxModel | None = None,
        near_people: int = 0,
        measure_overlap: float = 0.05,
        hidden_frames: int = 0,
    ) -> None:
        if not blazepose.boxes_only:
            raise ValueError("CrowdPose needs BlazePose with a person-box detector (a box detector card)")
        if far is not None and (
            far.card.decoder.type != "blazepose" or far.card.input != blazepose.landmarks.card.input
        ):
            raise ValueError(f"{far.card.path}: the far landmark model must be a BlazePose model of the same input")
        if not 0.0 < measure_overlap <= 1.0:
            raise ValueError(f"measure_overlap must be in (0, 1], got {measure_overlap}")
        if hidden_frames < 0:
            raise ValueError(f"hidden_frames must be >= 0, got {hidden_frames}")
        # landmarks correct a person's box between detections while no other box overlaps it by this IoU
        self.measure_overlap = measure_overlap
        self.hidden_frames = hidden_frames  # frames a person hidden behind a nearer one is still reported
        self.far = far  # a lighter landmark model for the people beyond the `near_people` tallest landmarked
        self.near_people = near_people
        self.blazepose = blazepose
        self.tracker = BoxTracker(tracker)
        self.frames = 0
        self._landmarked: dict[int, _Landmarked] = {}
        self._absent: set[int] = set()  # tracks whose landmarks were not there the last time they were tried
        self.spare_landmarks = spare_landmarks
        self._pool: ThreadPoolExecutor | None = None
        self._pending: Future[tuple[F32, F32, F32 | None, BlazePoseTimes]] | None = None
        c = self.tracker.config
        self.appearance = c.appearance_gate > 0 or c.reid_similarity > 0  # colour features for the tracker

    def _detect(self, image: npt.NDArray[np.uint8]) -> tuple[F32, F32, F32 | None, BlazePoseTimes]:
        t = BlazePoseTimes()
        boxes, scores = self.blazepose.detect_boxes(image, t)
        features = colour_features(image, boxes) if self.appearance else None
        return boxes, scores, features, t

    def __call__(self, image: npt.NDArray[np.uint8]) -> CrowdResult:
        cfg = self.blazepose.config
        times = BlazePoseTimes()
        boxes: F32 | None = None
        scores: F32 | None = None
        features: F32 | None = None
        if self._pending is not None and (self._pending.done() or not self.tracker.tracks):
            boxes, scores, features, waited = self._pending.result()  # an earlier frame's people, merged when ready
            self._pending = None
            times.detector_s += waited.detector_s
        due = (self.frames % cfg.detect_every == 0 or not self.tracker.tracks) and self._pending is None
        if due and (not cfg.detect_async or not self.tracker.tracks):
            boxes, scores, features, spent = self._detect(image)
            times.detector_s += spent.detector_s
            times.preprocess_s += spent.preprocess_s
            times.decode_s += spent.decode_s
        elif due:
            if self._pool is None:
                nice = cfg.detector_nice
                self._pool = ThreadPoolExecutor(
                    1, thread_name_prefix="crowd-detector", initializer=lower_priority, initargs=(nice,)
                )
            self._pending = self._pool.submit(self._detect, image.copy())
        self.frames += 1
        detected = boxes is not None
        self.tracker.step(boxes, scores, features)
        self.tracker.drop_outside(image.shape[1], image.shape[0])
        tracks = self.tracker.active()
        # landmarks for the tallest (nearest) people; a box whose landmarks were not there last frame (a poster,
        # a person mostly hidden) goes after the others, and one that fails now leaves its turn to the next
        # tallest, `spare_landmarks` times a frame
        order = sorted(tracks, key=lambda t: (t.id in self._absent, -float(t.state[3])))
        frames: dict[int, BlazePoseFrame] = {}
        spare = self.spare_landmarks
        absent: set[int] = set()
        for track in order:
            if len(frames) >= cfg.max_people or len(frames) + len(absent) >= cfg.max_people + spare:
                break
            box = track.box
            known = self._landmarked.get(track.id)
            roi = known.roi if known is not None and _roi_on(known.roi, box) else roi_from_box(box)
            model = self.far if self.far is not None and len(frames) >= self.near_people else None
            frame = self.blazepose.landmarks_in(image, roi, times, model)
            if frame.presence < cfg.presence_threshold:
                self._landmarked.pop(track.id, None)
                absent.add(track.id)
                continue
            extent = landmark_extent(frame.landmarks)
            entry = self._landmarked.setdefault(track.id, _Landmarked(frame.next_roi))
            entry.roi = frame.next_roi
            if detected and track.age == 0:
                entry.offsets = (box - extent).astype(np.float32)  # matched to a detection on this frame
            elif entry.offsets is not None and self._apart(track, tracks):
                self.tracker.measure(track.id, extent + entry.offsets)
            frames[track.id] = frame
        alive = {t.id for t in self.tracker.tracks}
        self._landmarked = {k: v for k, v in self._landmarked.items() if k in alive}
        self._absent = (self._absent - set(frames) | absent) & alive
        people = [
            CrowdPerson(t.id, t.box, t.score, frames.get(t.id))
            for t in tracks  # (measured in place)
            if t.age <= cfg.detect_every or t.id in frames or (t.age <= self.hidden_frames and _hidden(t, tracks))
        ]
        return CrowdResult(people, times, detected)

    def _apart(self, track: BoxTrack, tracks: list[BoxTrack]) -> bool:
        """Whether no other tracked person's box overlaps `track`'s by `measure_overlap` (IoU) or more."""
        others = [t.box for t in tracks if t.id != track.id]
        return not others or float(iou(track.box, np.stack(others)).max()) < self.measure_overlap

    def reset(self) -> None:
        if self._pending is not None:
            self._pending.result()
        self._pending = None
        self.tracker.reset()
        self._landmarked = {}
        self._absent = set()
        self.frames = 0

    def close(self) -> None:
        self.reset()
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


def _hidden(track: BoxTrack, tracks: list[BoxTrack]) -> bool:
    """Whether at least HIDDEN_COVER of `track`'s box lies behind a nearer person's box (one whose bottom edge
    is lower in the picture: nearer, for a camera over a floor)."""
    u0, v0, u1, v1 = (float(x) for x in track.box)
    area = max((u1 - u0) * (v1 - v0), 1.0)
    for other in tracks:
        a0, b0, a1, b1 = (float(x) for x in other.box)
        if other.id == track.id or b1 <= v1:
            continue
        w, h = min(u1, a1) - max(u0, a0), min(v1, b1) - max(v0, b0)
        if w > 0 and h > 0 and w * h >= HIDDEN_COVER * area:
            return True
    return False


def _roi_on(roi: Roi, box: F32) -> bool:
    """The region still holds the person's box (else the landmarks have wandered off it)."""
    centre_in = box[0] <= roi.cx <= box[2] and box[1] <= roi.cy <= box[3]
    h = float(box[3] - box[1])
    return bool(centre_in and 0.6 * h <= roi.size <= 2.5 * h and iou(roi.box(), box[None])[0] > 0.1)
