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

With appearance features (physpose.keypoints.appearance: unit vectors, one per detection, given to `step`)
each track keeps a running mean of its own (`feature_momentum`), a detection whose similarity with a track
is below `appearance_gate` cannot take that track's id in either round (two people crossing do not swap),
and a confident detection left over takes back the id of a confirmed track lost for at least a frame when
their similarity is at least `reid_similarity` and it is within `reid_distance` of the track's heights from
where the track coasted to (a person seen again after an occlusion); the most similar pairs first.
Without features (or with both thresholds 0) the tracker is the IoU tracker above.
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
    coast_decay: float = 1.0  # a coasting track's velocity is multiplied by this each frame (1: constant velocity)
    appearance_gate: float = 0.0  # least feature similarity of a detection with a track it matches (0: any)
    reid_similarity: float = 0.0  # least similarity to take back a lost track's id (0: never)
    reid_distance: float = 1.5  # ... within this many of its box heights from its coasted centre
    feature_momentum: float = 0.9  # a track's feature: this much of the old, the rest of the new detection's

    def __post_init__(self) -> None:
        if not 0 <= self.low_score <= self.high_score:
            raise ValueError(f"BoxTrackerConfig: need 0 <= low_score <= high_score ({self})")
        if (
            self.confirm < 1
            or self.max_age < 1
            or not 0 < self.alpha <= 1
            or not 0 <= self.beta <= 1
            or not (0 <= self.coast_decay <= 1)
            or not (-1 <= self.appearance_gate <= 1)
            or not (0 <= self.reid_similarity <= 1)
            or self.reid_distance < 0
            or not (0 <= self.feature_momentum < 1)
        ):
            raise ValueError(
                "BoxTrackerConfig: confirm, max_age >= 1, alpha in (0, 1], beta, coast_decay, reid_similarity in"
                f" [0, 1], appearance_gate in [-1, 1], reid_distance >= 0, feature_momentum in [0, 1) ({self})"
            )


@dataclass
class BoxTrack:
    id: int
    state: F64  # (4,) centre u, v, width, height
    velocity: F64 = field(default_factory=lambda: np.zeros(4))
    score: float = 0.0
    hits: int = 1
    age: int = 0  # frames since the last match
    confirmed: bool = False
    feature: F32 | None = None  # running mean of its detections' appearance features (unit length)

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

    def _correct(
        self, track: BoxTrack, box: npt.NDArray[np.floating], score: float | None, feature: F32 | None = None
    ) -> None:
        c = self.config
        if feature is not None:
            mixed = (
                feature
                if track.feature is None
                else c.feature_momentum * track.feature + (1 - c.feature_momentum) * feature
            )
            norm = float(np.linalg.norm(mixed))
            track.feature = (mixed / norm).astype(np.float32) if norm > 0 else track.feature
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

    def step(self, boxes: F32 | None = None, scores: F32 | None = None, features: F32 | None = None) -> list[BoxTrack]:
        """One frame: predict, match this frame's detections (if any; `features` (N, D): their appearance),
        start and drop tracks; returns the confirmed tracks that are not coasting longer than this frame."""
        c = self.config
        self.frames += 1
        self.predict()
        if boxes is not None and scores is not None and len(boxes):
            boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
            scores = np.asarray(scores, np.float32).reshape(-1)
            if features is not None:
                features = np.asarray(features, np.float32).reshape(len(boxes), -1)
            high = np.flatnonzero(scores >= c.high_score)
            low = np.flatnonzero((scores >= c.low_score) & (scores < c.high_score))
            free = list(range(len(self.tracks)))
            unmatched_high = self._match(high, boxes, scores, free, features)
            self._match(low, boxes, scores, free, features)
            if features is not None and c.reid_similarity > 0:
                unmatched_high = self._reidentify(unmatched_high, boxes, scores, free, features)
            first = self.frames == 1
            for i in unmatched_high:
                t = BoxTrack(self._next_id, _state(boxes[i]), score=float(scores[i]), confirmed=first or c.confirm <= 1)
                t.feature = None if features is None else features[i].copy()
                self._next_id += 1
                self.tracks.append(t)
        self.tracks = [t for t in self.tracks if t.age <= c.max_age]
        return self.active()

    def _similarity(self, rows: npt.NDArray[np.intp] | list[int], free: list[int], features: F32) -> F64:
        """(detections, tracks) cosine similarity; 1 where a track has no feature yet (no evidence)."""
        sim = np.ones((len(rows), len(free)))
        for b, j in enumerate(free):
            f = self.tracks[j].feature
            if f is not None and f.shape[0] == features.shape[1]:
                sim[:, b] = features[np.asarray(rows, np.intp)] @ f
        return sim

    def _match(
        self, rows: npt.NDArray[np.intp], boxes: F32, scores: F32, free: list[int], features: F32 | None = None
    ) -> list[int]:
        """Hungarian matching of detections `rows` to the tracks `free` (updated in place); returns the
        detections left unmatched."""
        if not len(rows):
            return []
        if not free:
            return [int(i) for i in rows]
        c = self.config
        predicted = np.stack([self.tracks[j].box for j in free])
        overlap = np.stack([iou(boxes[i], predicted) for i in rows])  # (detections, tracks)
        if features is not None and c.appearance_gate > 0:
            overlap = np.where(self._similarity(rows, free, features) >= c.appearance_gate, overlap, 0.0)
        r, k = linear_sum_assignment(-overlap)
        used_rows, used_tracks = set(), set()
        for a, b in zip(r, k, strict=True):
            if overlap[a, b] >= c.match_iou:
                feature = None if features is None else features[rows[a]]
                self._correct(self.tracks[free[b]], boxes[rows[a]], float(scores[rows[a]]), feature)
                used_rows.add(int(a))
                used_tracks.add(free[b])
        free[:] = [j for j in free if j not in used_tracks]
        return [int(rows[a]) for a in range(len(rows)) if a not in used_rows]

    def _reidentify(self, rows: list[int], boxes: F32, scores: F32, free: list[int], features: F32) -> list[int]:
        """Confident detections left over take back the ids of lost, confirmed tracks that look like them
        and are near where they coasted to; returns the detections still unmatched."""
        c = self.config
        lost = [
            j
            for j in free
            if self.tracks[j].confirmed and self.tracks[j].age >= 1 and self.tracks[j].feature is not None
        ]
        if not rows or not lost:
            return rows
        sim = self._similarity(rows, lost, features)
        for a, i in enumerate(rows):
            centre = _state(boxes[i])[:2]
            for b, j in enumerate(lost):
                t = self.tracks[j]
                if np.linalg.norm(centre - t.state[:2]) > c.reid_distance * t.state[3]:
                    sim[a, b] = -1.0
        r, k = linear_sum_assignment(-sim)
        taken: set[int] = set()
        for a, b in zip(r, k, strict=True):
            if sim[a, b] >= c.reid_similarity:
                t = self.tracks[lost[b]]
                t.state = _state(boxes[rows[a]])  # where it is seen again, not where it coasted to
                t.velocity = np.zeros(4)
                self._correct(t, boxes[rows[a]], float(scores[rows[a]]), features[rows[a]])
                taken.add(a)
                free.remove(lost[b])
        return [i for a, i in enumerate(rows) if a not in taken]

    def drop_outside(self, width: int, height: int, inside: float = 0.5) -> None:
        """Drops the tracks not matched on this frame whose box has less than `inside` of its area in the
        image (width x height): a person who walked out of the picture, whose id a newcomer must not take."""

        def share(t: BoxTrack) -> float:
            u0, v0, u1, v1 = (float(x) for x in t.box)
            w = max(0.0, min(u1, width) - max(u0, 0.0))
            h = max(0.0, min(v1, height) - max(v0, 0.0))
            return w * h / max((u1 - u0) * (v1 - v0), 1.0)

        self.tracks = [t for t in self.tracks if t.age == 0 or share(t) >= inside]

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
