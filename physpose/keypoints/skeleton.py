"""Keypoint sets and their mapping onto the humanoid's 15 bodies.

A body's 2D point is where that body's frame sits in `amp_humanoid.xml`, the proxy humanoid the policy
drives: a limb segment's frame is at its proximal joint (upper arm at the shoulder, shin at the knee),
the pelvis between the hips, the torso halfway between hips and shoulders (its abdomen joint sits
0.24 m above the pelvis, the shoulders 0.48 m), and the head at the neck, which COCO places between the
shoulders. A body's confidence is the lowest confidence of the keypoints it is made from.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from physpose.interfaces.bodies import HUMANOID_BODIES
from physpose.keypoints.errors import KeypointsError

__all__ = ["BODY_SOURCES", "COCO_17", "HUMANOID_BODIES", "KEYPOINT_SETS", "BodyMap"]

COCO_17: tuple[str, ...] = (
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)

# named keypoint sets a model card may refer to instead of listing names
KEYPOINT_SETS: dict[str, tuple[str, ...]] = {"coco17": COCO_17}


# body -> (keypoint, weight) pairs whose weighted sum is the body's point
BODY_SOURCES: dict[str, tuple[tuple[str, float], ...]] = {
    "pelvis": (("left_hip", 0.5), ("right_hip", 0.5)),
    "torso": (("left_hip", 0.25), ("right_hip", 0.25), ("left_shoulder", 0.25), ("right_shoulder", 0.25)),
    "head": (("left_shoulder", 0.5), ("right_shoulder", 0.5)),
    "right_upper_arm": (("right_shoulder", 1.0),),
    "right_lower_arm": (("right_elbow", 1.0),),
    "right_hand": (("right_wrist", 1.0),),
    "left_upper_arm": (("left_shoulder", 1.0),),
    "left_lower_arm": (("left_elbow", 1.0),),
    "left_hand": (("left_wrist", 1.0),),
    "right_thigh": (("right_hip", 1.0),),
    "right_shin": (("right_knee", 1.0),),
    "right_foot": (("right_ankle", 1.0),),
    "left_thigh": (("left_hip", 1.0),),
    "left_shin": (("left_knee", 1.0),),
    "left_foot": (("left_ankle", 1.0),),
}


@dataclass(frozen=True)
class BodyMap:
    """Maps (N, K, 3) keypoints of one keypoint set onto (N, B, 3) body points."""

    keypoint_names: tuple[str, ...]
    body_names: tuple[str, ...]
    weights: npt.NDArray[np.float32]  # (B, K): body point = weights @ keypoint points
    sources: tuple[tuple[int, ...], ...]  # per body, the keypoint indices its confidence is the minimum of

    @classmethod
    def for_keypoints(
        cls,
        keypoint_names: Sequence[str],
        sources: Mapping[str, Sequence[tuple[str, float]]] = BODY_SOURCES,
    ) -> BodyMap:
        """The map for models with these keypoint names (any set containing the COCO body keypoints)."""
        index = {name: i for i, name in enumerate(keypoint_names)}
        missing = sorted({k for parts in sources.values() for k, _ in parts} - set(index))
        if missing:
            raise KeypointsError(f"cannot map keypoints onto the humanoid's bodies: no {', '.join(missing)}")
        bodies = tuple(sources)
        weights = np.zeros((len(bodies), len(keypoint_names)), np.float32)
        for b, body in enumerate(bodies):
            for name, weight in sources[body]:
                weights[b, index[name]] += weight
        return cls(
            tuple(keypoint_names),
            bodies,
            weights,
            tuple(tuple(index[k] for k, _ in sources[body]) for body in bodies),
        )

    def apply(self, keypoints: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """(N, K, 3) keypoints (u, v, confidence) → (N, B, 3) body points (u, v, confidence)."""
        if keypoints.ndim != 3 or keypoints.shape[1:] != (len(self.keypoint_names), 3):
            raise KeypointsError(f"expected (N, {len(self.keypoint_names)}, 3) keypoints, got {keypoints.shape}")
        out = np.empty((keypoints.shape[0], len(self.body_names), 3), np.float32)
        out[..., :2] = np.einsum("bk,nkc->nbc", self.weights, keypoints[..., :2])
        for b, indices in enumerate(self.sources):
            out[:, b, 2] = keypoints[:, list(indices), 2].min(axis=1)
        return out
