"""People in a crowd followed as boxes: a person detector's boxes matched to tracks, ids kept through
occlusion (ByteTrack's two rounds).

Each track is a full-body box (u0, v0, u1, v1) with a constant-velocity filter on its centre and size
(`alpha`, `beta`: an alpha-beta filter per frame). A frame with detections matches them to the tracks'
predicted boxes by IoU with the Hungarian method: first the confident detections (>= `high_score`), then
the weaker ones (>= `low_score`) to the tracks still unmatched, which is what keeps a person through a
partial occlusion that halves the detector's score. A confident detection nobody matched starts a track;
a track is confirmed once it has been matched `confirm` times (at once in the first frame), and dropped
when it has not been matched by a detection or a measurement for `max_age` frames (it coasts on its
velocity meanwhile, so a person who walks behind another keeps the id). Frames without detections can
still correct a track with a measured box (BlazePose's landmarks, `measure`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from physpose.keypoints.decoders import iou

__all__ = ["BoxTrack", "BoxTracker", "BoxTrackerConfig"]

F32 = npt.NDArray[np.float32]
F64 = npt.NDArray[np.float64]


@dataclass(frozen=True)
class BoxTrackerConfig:
    high_score: float = 0.4  # detections matched in the first round, and the only ones that start tracks
    low_score: float = 0.2  # weaker detections, matched to the tracks the first round left
    match_iou: float = 0.3  # least IoU of a detection with a track's predicted box
    confirm: int = 2  # matches before a track is reported
    max_age: int = 30  # frames a track coasts without being matched before it is dropped
    alpha: float = 0.7  # the filter's position gain per matched frame
    beta: float = 0.2  # ... and its velocity gain
    coast_decay: float = 0.8  # a coasting track's velocity is multiplied by this each frame

    def __post_init__(self) -> None:
        if not 0 <= self.low_score <= self.high_score:
            raise ValueError(f"BoxTrackerConfig: need 0 <= low_score <= high_score ({self})")
        if (
            self.confirm < 1
            or self.max_age < 1
            or not 0 < self.alpha <= 1
            or not 0 <= self.beta <= 1
            or not (0 <= self.coast_decay <= 1)
        ):
            raise ValueError(f"BoxTrackerConfig: confirm, max_age >= 1, alpha in (0, 1], beta in [0, 1] ({self})")


@dataclass
class BoxTrack:
    id: int
    state: F64  # (4,) centre u, v, width, height
    velocity: F64 = field(default_factory=lambda: np.zeros(4))
    score: float = 0.0
    hits: int = 1
    age: int = 0  # frames since the last match
    confirmed: bool = False

    @property
    def box(self) -> F32:
        cu, cv, w, h = self.state
        return np.array([cu - w / 2, cv - h / 2, cu + w / 2, cv + h / 2], np.float32)


def _state(box: npt.NDArray[np.floating]) -> F64:
    u0, v0, u1, v1 = (float(x) for x in box)
    return np.array([(u0 + u1) / 2, (v0 + v1) / 2, max(u1 - u0, 1.0), max(v1 - v0, 1.0)])


class BoxTracker:
    """`step(detections)` once per frame (None: no detector ran on this frame)."""

    def __init__(self, config: BoxTrackerConfig | None = None) -> None:
        self.config = config or BoxTrackerConfig()
        self.tracks: list[BoxTrack] = []
        self._next_id = 1
        self.frames = 0

    def reset(self) -> None:
        self.tracks = []
        self.frames = 0

    def _correct(self, track: BoxTrack, box: npt.NDArray[np.floating], score: float | None) -> None:
        c = self.config
        r = _state(box) - track.state
        track.state = track.state + c.alpha * r
        track.velocity[:2] = track.velocity[:2] + c.beta * r[:2]  # the centre moves; the size only by measurements
        track.age = 0
        if score is not None:
            track.score = score
            track.hits += 1
            track.confirmed = track.confirmed or track.hits >= c.confirm

    def predict(self) -> None:
        """Moves every track one frame along its velocity."""
        for t in self.tracks:
            t.state = t.state + t.velocity
            t.state[2:] = np.maximum(t.state[2:], 1.0)
            if t.age > 0:
                t.velocity *= self.config.coast_decay  # unseen: trust the last velocity less and less
            t.age += 1

    def step(self, boxes: F32 | None = None, scores: F32 | None = None) -> list[BoxTrack]:
        """One frame: predict, match this frame's detections (if any), start and drop tracks; returns the
        confirmed tracks that are not coasting longer than this frame."""
        c = self.config
        self.frames += 1
        self.predict()
        if boxes is not None and scores is not None and len(boxes):
            boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
            scores = np.asarray(scores, np.float32).reshape(-1)
            high = np.flatnonzero(scores >= c.high_score)
            low = np.flatnonzero((scores >= c.low_score) & (scores < c.high_score))
            free = list(range(len(self.tracks)))
            unmatched_high = self._match(high, boxes, scores, free)
            self._match(low, boxes, scores, free)
            first = self.frames == 1
            for i in unmatched_high:
                t = BoxTrack(self._next_id, _state(boxes[i]), score=float(scores[i]), confirmed=first or c.confirm <= 1)
                self._next_id += 1
                self.tracks.append(t)
        self.tracks = [t for t in self.tracks if t.age <= c.max_age]
        return self.active()

    def _match(self, rows: npt.NDArray[np.intp], boxes: F32, scores: F32, free: list[int]) -> list[int]:
        """Hungarian matching of detections `rows` to the tracks `free` (updated in place); returns the
        detections left unmatched."""
        if not len(rows):
            return []
        if not free:
            return [int(i) for i in rows]
        predicted = np.stack([self.tracks[j].box for j in free])
        overlap = np.stack([iou(boxes[i], predicted) for i in rows])  # (detections, tracks)
        r, k = linear_sum_assignment(-overlap)
        used_rows, used_tracks = set(), set()
        for a, b in zip(r, k, strict=True):
            if overlap[a, b] >= self.config.match_iou:
                self._correct(self.tracks[free[b]], boxes[rows[a]], float(scores[rows[a]]))
                used_rows.add(int(a))
                used_tracks.add(free[b])
        free[:] = [j for j in free if j not in used_tracks]
        return [int(rows[a]) for a in range(len(rows)) if a not in used_rows]

    def measure(self, track_id: int, box: npt.NDArray[np.floating]) -> None:
        """A box measured for a track on this frame by other means (its landmarks): corrects it like a
        detection, without counting as one."""
        for t in self.tracks:
            if t.id == track_id:
                self._correct(t, box, None)
                return

    def active(self) -> list[BoxTrack]:
        """The confirmed tracks matched or measured on this frame or coasting at most `max_age` frames."""
        return [t for t in self.tracks if t.confirmed]
