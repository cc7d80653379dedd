"""Motion matching: the reference the ego-pose controller follows, chosen from the training motions by video.

A learned next-state predictor, tracked by the physics, fell within 1-2 s on every sequence (its
predictions are averages of what the video allows, not motions a body can balance on; see
models/egopose/README.md). Motion matching keeps the reference a real, balanced motion: every
`search_every` frames the database of training frames (the simulated ground truth of the rendered
training sequences) is searched for the frame whose keys are closest to
  - the humanoid's current state (heading-frame features, normalized, the pose weighted twice), and
  - what the video says: the state regressor's estimate from the flow context (normalized the same way),
and the controller follows that frame's sequence onward, anchored where the body is, until a better match
(by `margin`) or the end of its segment. The inverse-dynamics controller (physpose.humanoid.expert) then
tracks it within the residual bound, as it tracks a clip.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.env import Physics
from physpose.humanoid.expert import Expert, ExpertAction, ExpertSettings
from physpose.humanoid.features import POSE_DIMS
from physpose.humanoid.model import Humanoid
from physpose.humanoid.motion import Motion
from physpose.humanoid.reference import Reference

__all__ = ["MatchSettings", "MatchingController", "MotionDatabase", "MotionMatcher"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MatchSettings:
    state_weight: float = 1.0  # weight of the humanoid's own state in the search
    video_weight: float = 1.0  # weight of the regressor's estimate from the video
    search_every: int = 6  # frames between searches (0.2 s)
    margin: float = 0.0  # a jump must beat continuing by this much (squared distance)
    tail: int = 12  # frames a match must have left in its segment


@dataclass
class MotionDatabase:
    """Frames of reset-free segments: qpos, qvel, features (N, ...), and for each frame its segment
    [start, stop) (global row indices). `mean`/`std` normalize features for the keys."""

    qpos: Array
    qvel: Array
    features: Array
    segment_start: NDArray[np.int64]
    segment_stop: NDArray[np.int64]
    mean: Array
    std: Array
    names: list[str] = field(default_factory=list)

    @property
    def size(self) -> int:
        return int(self.qpos.shape[0])

    def weights(self) -> Array:
        w = np.ones(self.features.shape[1])
        w[:POSE_DIMS] = 2.0
        return np.asarray(w / np.sqrt((w**2).mean()))

    def keys(self, features: Array) -> Array:
        return np.asarray((np.asarray(features) - self.mean) / self.std * self.weights())

    def save(self, path: str | Path) -> None:
        np.savez_compressed(
            path,
            qpos=self.qpos.astype(np.float32),
            qvel=self.qvel.astype(np.float32),
            features=self.features.astype(np.float32),
            segment_start=self.segment_start,
            segment_stop=self.segment_stop,
            mean=self.mean,
            std=self.std,
            names=np.array(self.names),
        )

    @staticmethod
    def load(path: str | Path) -> MotionDatabase:
        with np.load(path, allow_pickle=False) as f:
            return MotionDatabase(
                f["qpos"].astype(np.float64),
                f["qvel"].astype(np.float64),
                f["features"].astype(np.float64),
                f["segment_start"],
                f["segment_stop"],
                f["mean"],
                f["std"],
                [str(n) for n in f["names"]],
            )


class MotionMatcher:
    """Which database frame the controller follows now; `reference()` is it, anchored on the body."""

    def __init__(self, db: MotionDatabase, humanoid: Humanoid, settings: MatchSettings | None = None) -> None:
        self.db = db
        self.h = humanoid
        self.settings = s = settings or MatchSettings()
        keys = db.keys(db.features)
        self._keys = keys
        self._norms = (keys**2).sum(1)
        self._eligible = np.flatnonzero(np.arange(db.size) < db.segment_stop - s.tail)
        self._refs: dict[int, Reference] = {}
        self.row = -1  # the database frame the humanoid is following (-1: none yet)
        self.since = 0
        self.jumps = 0

    def reset(self) -> None:
        self.row = -1

    def _query(self, state: Array, video: Array) -> tuple[Array, float]:
        s = self.settings
        q = (s.state_weight * self.db.keys(state) + s.video_weight * self.db.keys(video)) / (
            s.state_weight + s.video_weight
        )
        return q, float((q**2).sum())

    def _cost(self, rows: NDArray[np.int64], q: Array, qq: float) -> Array:
        return np.asarray(self._norms[rows] - 2.0 * (self._keys[rows] @ q) + qq)

    def update(self, state: Array, video: Array, body_qpos: Array) -> bool:
        """Advances one frame, searching when due; True when it jumped to another frame (re-anchored)."""
        s, db = self.settings, self.db
        if self.row >= 0:
            self.row += 1
            self.since += 1
        at_end = self.row < 0 or self.row >= db.segment_stop[self.row] - 2
        if not at_end and self.since < s.search_every:
            return False
        q, qq = self._query(state, video)
        cand = self._eligible
        costs = self._cost(cand, q, qq)
        best = int(cand[int(np.argmin(costs))])
        self.since = 0
        if not at_end:
            stay = float(self._cost(np.array([self.row]), q, qq)[0])
            if stay <= float(costs.min()) + s.margin:
                return False
        self.row = best
        self.jumps += 1
        self.reference().place(self.frame, body_qpos)
        return True

    @property
    def frame(self) -> int:
        """The followed frame within its segment."""
        return int(self.row - self.db.segment_start[self.row])

    def reference(self) -> Reference:
        start = int(self.db.segment_start[self.row])
        ref = self._refs.get(start)
        if ref is None:
            stop = int(self.db.segment_stop[self.row])
            motion = Motion(f"db[{start}:{stop}]", 30.0, self.db.qpos[start:stop], self.db.qvel[start:stop])
            ref = self._refs[start] = Reference(motion, self.h)
        return ref


class MatchingController:
    """Motion matching and the inverse-dynamics controller together: the base action of ego-pose control.

    `act(state, video)` advances the match one frame and returns the expert's action toward the matched
    frame; `followed()` must come after the step (the matched motion's anchor follows the body, as a
    clip's does in physpose.humanoid.tasks.TrackingTask).
    """

    def __init__(
        self,
        physics: Physics,
        db: MotionDatabase,
        settings: MatchSettings | None = None,
        expert: ExpertSettings | None = None,
    ) -> None:
        self.physics = physics
        self.matcher = MotionMatcher(db, physics.humanoid, settings)
        self.expert = Expert(physics, None, expert)

    def reset(self) -> None:
        self.matcher.reset()

    def act(self, state: Array, video: Array) -> ExpertAction:
        self.matcher.update(state, video, self.physics.qpos)
        ref, k = self.matcher.reference(), self.matcher.frame
        return self.expert.act_to(ref.qpos(k), ref.qvel(k), ref.qacc(k))

    def followed(self) -> None:
        m = self.matcher
        m.reference().follow(m.frame + 1, self.physics.qpos)
