"""Contact-aware reference processing: a kinematic estimate's feet held where they touch the floor.

A monocular fit's root wanders by centimetres from frame to frame (its depth most of all), and with it both
feet: the fitted stance foot slides tens of millimetres a frame (88 mm on the body estimator's noisy val,
physpose.evaluation.body), and a simulated body told to follow a sliding stance foot is told to skate. This
processor keeps the estimate's joint angles and moves only its root, so that a foot which touches the floor
stays where it touched it (a person moves by pushing on the floor, not by sliding on it):

- a corner of a foot box touches the floor when it comes within `enter_m` of it, and leaves it when it rises
  above `leave_m` (hysteresis: a noisy foot does not flicker in and out of contact);
- a corner of a foot box that touches is held: at touch-down its place (x, y, as processed) is kept, and the
  root is shifted horizontally by whatever puts the held corners (their mean) back on their places (per
  corner, not per foot: a foot rolls from heel to toe, and its ankle moves forward while the corners on the
  floor stay put; holding the ankle would shorten every step);
- the estimate's own root holds the long term: each frame a held place creeps `creep` of the way toward the
  estimate's foot (so the shift decays over 1/creep frames rather than accumulating), and with no foot held
  the shift decays by the same share;
- the root's height is set so that the lowest held corner is on the floor (`height_gain` of the error per
  frame): a fit that sinks or floats does not push the body into the floor or lift it off.

Its output is the reference the simulated body follows (physpose.simpoe.estimator, `contact_lock`); the
root's velocity is the estimate's plus the shift's rate (smoothed: `smoothing`). Causal: one frame in, one
out, nothing from the future.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.model import Humanoid

__all__ = ["ContactLock", "ContactSettings"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ContactSettings:
    enter_m: float = 0.03  # a foot touches the floor when its lowest corner is this close to it (m)
    leave_m: float = 0.06  # ... and leaves it when that corner is higher than this (m)
    creep: float = 0.1  # per frame, the share of the gap by which a held place moves toward the estimate's foot
    height_gain: float = 0.3  # per frame, the share of the held feet's height error taken into the root
    smoothing: float = 0.7  # weight of the previous shift rate in the new one (exponential)

    def __post_init__(self) -> None:
        if not 0 <= self.enter_m <= self.leave_m:
            raise ValueError(f"need 0 <= enter_m <= leave_m, got {self.enter_m} and {self.leave_m}")
        for name in ("creep", "height_gain", "smoothing"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be within [0, 1], got {getattr(self, name)}")


class ContactLock:
    """One person's contact-aware processing of a stream of qpos (see the module's doc)."""

    def __init__(self, humanoid: Humanoid, settings: ContactSettings = ContactSettings()) -> None:
        self.humanoid = humanoid
        self.settings = settings
        self._data = mujoco.MjData(humanoid.model)
        n = len(humanoid.foot_geom_ids)
        self.held = np.zeros((n, 8), dtype=bool)  # which corners of each foot box are held on the floor
        self.places = np.zeros((n, 8, 2))  # ... and where (x, y)
        self.shift = np.zeros(3)  # what is added to the estimate's root
        self.rate = np.zeros(3)  # the shift's smoothed rate (m/s)

    def reset(self) -> None:
        self.held[:] = False
        self.shift = np.zeros(3)
        self.rate = np.zeros(3)

    @property
    def touching(self) -> tuple[bool, ...]:
        """Whether each foot (Humanoid.foot_geom_ids' order) has a corner held."""
        return tuple(bool(h) for h in np.asarray(self.held.any(axis=1)).tolist())

    def __call__(self, qpos: Array, qvel: Array | None = None, dt: float = 0.0) -> tuple[Array, Array | None]:
        """The processed qpos of this frame and, given the estimate's qvel and the time since the last frame
        (s; 0: a first frame, no rate), the processed qvel (its root's linear velocity with the shift's)."""
        s = self.settings
        d = self._data
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.humanoid.model, d)
        corners = self.humanoid.foot_corners(d)  # (feet, 8, 3)
        before = self.shift.copy()
        z = corners[..., 2] + self.shift[2]
        down = ~self.held & (z < s.enter_m)  # corners touching down: held where they are, as processed
        self.places[down] = corners[down][:, :2] + self.shift[:2]
        was = self.held | down
        self.held = was & (z <= s.leave_m)
        if self.held.any():
            # held places creep toward the estimate's corners: its root holds the long term
            self.places[was] += s.creep * (corners[was][:, :2] - self.places[was])
            shift = (self.places[was] - corners[was][:, :2]).mean(axis=0)
            # corners lifting off leave the shift where the corners held before put it (the others' places
            # move instead, which the output does not see): a root that jumps would move every foot
            self.places[self.held] += shift - (self.places[self.held] - corners[self.held][:, :2]).mean(axis=0)
            self.shift[:2] = shift
            self.shift[2] += s.height_gain * (-float(corners[self.held][:, 2].min()) - self.shift[2])
        else:
            self.shift[:2] *= 1.0 - s.creep
        out = np.array(qpos, dtype=np.float64)
        out[:3] += self.shift
        if qvel is None:
            return out, None
        if dt > 0:
            self.rate = s.smoothing * self.rate + (1.0 - s.smoothing) * (self.shift - before) / dt
        v = np.array(qvel, dtype=np.float64)
        v[:3] += self.rate
        return out, v
