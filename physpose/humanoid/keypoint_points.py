"""Where each 2D keypoint sits on the humanoid: the one mapping from keypoint names to body points.

A keypoint is a point fixed in one body's frame. COCO-17 keypoints are listed in `COCO_POINTS`: the
limb joints are body origins (shoulder = upper arm, elbow = lower arm, wrist = hand, hip = thigh,
knee = shin, ankle = foot), matching physpose.keypoints.skeleton.BODY_SOURCES, and the face points sit
on the head sphere (nose in front, eyes above it, ears at the sides), given for the nominal model and
scaled with the body size. Any other name resolves to the model's site `kp_<name>` (the points the
simulator projects into its ground-truth keypoints), so the MJCF stays the source of truth for those.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.model import Humanoid

__all__ = ["COCO_POINTS", "KeypointPoints", "keypoint_points"]

Array = NDArray[np.float64]

_ORIGIN = (0.0, 0.0, 0.0)

# COCO-17 keypoint -> (body, point in the body's frame of the nominal model, m); x forward, y left, z up
COCO_POINTS: dict[str, tuple[str, tuple[float, float, float]]] = {
    "nose": ("head", (0.10, 0.0, 0.16)),
    "left_eye": ("head", (0.085, 0.035, 0.20)),
    "right_eye": ("head", (0.085, -0.035, 0.20)),
    "left_ear": ("head", (0.01, 0.09, 0.18)),
    "right_ear": ("head", (0.01, -0.09, 0.18)),
    "left_shoulder": ("left_upper_arm", _ORIGIN),
    "right_shoulder": ("right_upper_arm", _ORIGIN),
    "left_elbow": ("left_lower_arm", _ORIGIN),
    "right_elbow": ("right_lower_arm", _ORIGIN),
    "left_wrist": ("left_hand", _ORIGIN),
    "right_wrist": ("right_hand", _ORIGIN),
    "left_hip": ("left_thigh", _ORIGIN),
    "right_hip": ("right_thigh", _ORIGIN),
    "left_knee": ("left_shin", _ORIGIN),
    "right_knee": ("right_shin", _ORIGIN),
    "left_ankle": ("left_foot", _ORIGIN),
    "right_ankle": ("right_foot", _ORIGIN),
}


@dataclass(frozen=True)
class KeypointPoints:
    """The humanoid points of a list of keypoint names: point k is `offsets[k]` in body `body_ids[k]`."""

    names: tuple[str, ...]
    body_names: tuple[str, ...]
    body_ids: NDArray[np.int64]  # (K,)
    offsets: Array  # (K, 3) in the body frame, metres of this (scaled) model

    def world(self, data: mujoco.MjData) -> Array:
        """(K, 3) world positions at the current (kinematics-updated) state of `data`."""
        rot = data.xmat[self.body_ids].reshape(-1, 3, 3)
        return np.asarray(data.xpos[self.body_ids] + np.einsum("kij,kj->ki", rot, self.offsets))

    def indices_on(self, body: str) -> list[int]:
        """The keypoints attached to `body`."""
        return [k for k, b in enumerate(self.body_names) if b == body]


def keypoint_points(humanoid: Humanoid, names: Sequence[str]) -> KeypointPoints:
    """The points of keypoints `names`: COCO names from COCO_POINTS, others from the `kp_<name>` sites.

    Raises KeyError naming the keypoints the humanoid has no point for.
    """
    m = humanoid.model
    scale = humanoid.size.scale
    bodies: list[str] = []
    offsets: list[Array] = []
    missing: list[str] = []
    for name in names:
        if name in COCO_POINTS:
            body, offset = COCO_POINTS[name]
            bodies.append(body)
            offsets.append(np.asarray(offset, dtype=np.float64) * scale)
            continue
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"kp_{name}")
        if site < 0:
            missing.append(name)
            continue
        bodies.append(m.body(int(m.site_bodyid[site])).name)
        offsets.append(np.asarray(m.site_pos[site], dtype=np.float64).copy())
    if missing:
        raise KeyError(f"the humanoid has no point for keypoint(s) {', '.join(missing)}")
    ids = np.array([m.body(b).id for b in bodies], dtype=np.int64)
    return KeypointPoints(tuple(names), tuple(bodies), ids, np.array(offsets, dtype=np.float64).reshape(-1, 3))
