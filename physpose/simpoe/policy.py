"""SimPoE's learned policy (thesis §5.3) at run time: the kinematic refinement unit and the control
generation unit, as ONNX networks with a card, and the features both read.

Refinement unit R (Eq. 5.11-5.13): n = `iterations` times, the feature z is the gradient of the
confidence-weighted reprojection loss with respect to the 3D joints (the 15 bodies' origins: each keypoint
point's gradient goes to the body it is fixed in, whatever the keypoint layout: the generator's 18 sites or
BlazePose's COCO-17) of the current kinematic pose, in the root's frame
(physpose.simpoe.kinfit.KinematicFit.reprojection_gradient, divided by the focal length), beside that
pose's own joint angles, gravity in the root frame and root height; the MLP U
maps it to a pose update (28 hinge angles, a root rotation vector in the root frame, a root translation in
the heading frame) applied as q <- q (+) dq, inside the joint ranges.

Control generation unit G (Eq. 5.9-5.10), in residual form over the inverse-dynamics expert: the expert
computes the action that drives the humanoid toward the refined pose (PD targets, residual wrench:
physpose.humanoid.expert.Expert.act_to), and G's output corrects it (physpose.policies.action
.ActionSpace.correct): the PD targets offset (u = u_expert(q~(n)) + du: the residual angles), the
residual wrench added (bounded again by the controller), and meta-PD scales of kp and kd per substep
(m = 15). Its feature (`control_features`): the simulated state and the refined target (heading-frame
state features of both), their joint-angle difference and the root's rotation and position from the
simulated root to the target's in the heading frame, normalised by running estimates of mean and
variance frozen at the end of training (stored in the card). A value network on the same feature
estimates the return (the fail-safe reads it).

The features are physpose.simpoe.features, the card physpose.simpoe.card, the normalisers
physpose.policies.normalizer (imported here too). Numpy only here, plus onnxruntime for the networks;
training is physpose.training.simpoe.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from physpose.policies.action import ActionSpace
from physpose.policies.normalizer import Normalizer, RunningNormalizer
from physpose.policies.onnx import OnnxNet
from physpose.simpoe.card import CARD_NAME, NETWORKS, SimpoeCard, default_model_dir, read_card, write_card
from physpose.simpoe.features import (
    CONTROL_FEATURES,
    REFINE_FEATURES,
    REFINE_OUTPUT,
    apply_update,
    control_features,
    pose_update,
    refine_features,
)
from physpose.simpoe.kinfit import KinematicFit

__all__ = [
    "CARD_NAME",
    "CONTROL_FEATURES",
    "NETWORKS",
    "REFINE_FEATURES",
    "REFINE_OUTPUT",
    "Normalizer",
    "RunningNormalizer",
    "SimpoeCard",
    "SimpoePolicy",
    "apply_update",
    "control_features",
    "default_model_dir",
    "pose_update",
    "read_card",
    "refine_features",
    "write_card",
]

Array = NDArray[np.float64]


class SimpoePolicy:
    """The three networks of a card folder, in onnxruntime. `refine`, `correction` and `value` are what the
    estimator calls per person and frame (physpose.simpoe.estimator)."""

    def __init__(self, folder: str | Path | None = None, threads: int = 1) -> None:
        self.folder = Path(folder) if folder is not None else default_model_dir()
        self.card = read_card(self.folder)
        self.nets = {n: OnnxNet(self.folder / self.card.files[n], self.card.sha256.get(n), threads) for n in NETWORKS}

    @property
    def action(self) -> ActionSpace:
        return self.card.action

    def update(self, z: Array) -> Array:
        out = self.nets["refine"].run(z=self.card.refine_norm(z)[None])["dq"][0]
        return np.asarray(out, dtype=np.float64) * self.card.update_scale

    def refine(self, fit: KinematicFit, qpos: Array, keypoints: Array, iterations: int | None = None) -> Array:
        """The kinematic pose after n refinement iterations (Eq. 5.11-5.12)."""
        q = np.asarray(qpos, dtype=np.float64)
        for _ in range(self.card.iterations if iterations is None else iterations):
            q = apply_update(fit.humanoid, fit, q, self.update(refine_features(fit, q, keypoints)))
        return q

    def correction(self, feature: Array) -> Array:
        x = self.nets["control"].run(feature=self.card.control_norm(feature)[None])["action"][0]
        return np.asarray(x, dtype=np.float64)

    def value(self, feature: Array) -> float:
        v = self.nets["value"].run(feature=self.card.control_norm(feature)[None])["value"][0]
        return float(np.asarray(v).reshape(-1)[0]) * self.card.value_scale
