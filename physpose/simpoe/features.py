"""The features SimPoE's learned policy reads (thesis §5.3; physpose.simpoe.policy): the refinement unit's
input z (`refine_features`), its pose update (`apply_update`, and `pose_update`, the training label) and the
control generation unit's input (`control_features`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from physpose.humanoid import quat
from physpose.humanoid.features import state_features_rows
from physpose.humanoid.model import Humanoid
from physpose.simpoe.kinfit import KinematicFit

__all__ = [
    "CONTROL_FEATURES",
    "JOINTS",
    "REFINE_FEATURES",
    "REFINE_OUTPUT",
    "apply_update",
    "control_features",
    "control_features_rows",
    "pose_update",
    "refine_features",
]

Array = NDArray[np.float64]

JOINTS = 15  # the humanoid's bodies (HUMANOID_BODIES order)
REFINE_FEATURES = 3 * JOINTS + 28 + 3 + 1  # gradient per joint | hinges | gravity in root frame | root height
REFINE_OUTPUT = 28 + 3 + 3  # hinges | root rotation vector (root frame) | root translation (heading frame)
CONTROL_FEATURES = 67 + 67 + 28 + 3 + 3


def refine_features(fit: KinematicFit, qpos: Array, keypoints: Array) -> Array:
    """The refinement unit's input z for kinematic pose `qpos` and one frame's keypoints (K, 3)."""
    grad, _ = fit.reprojection_gradient(qpos, keypoints)
    # a translation of a body moves its keypoint points with it: the joint's gradient is their sum
    per_joint = np.zeros((JOINTS, 3))
    np.add.at(per_joint, np.asarray(fit.points.body_ids) - 1, grad)  # body ids 1..15 (0 is the world)
    r = quat.mat(qpos[3:7])
    focal = float(np.sqrt(fit.calibration.k[0, 0] * fit.calibration.k[1, 1]))  # type: ignore[union-attr]
    z_grad = (per_joint @ r) / focal  # root frame: R^T g per joint
    gravity = r.T @ np.array([0.0, 0.0, -1.0])
    return np.concatenate([z_grad.reshape(-1), qpos[fit.humanoid.actuator_qpos], gravity, qpos[2:3]])


def apply_update(humanoid: Humanoid, fit: KinematicFit, qpos: Array, dq: Array) -> Array:
    """qpos moved by the pose update dq (REFINE_OUTPUT), kept inside the joint ranges."""
    dq = np.asarray(dq, dtype=np.float64).reshape(-1)
    out = np.asarray(qpos, dtype=np.float64).copy()
    out[humanoid.actuator_qpos] += dq[:28]
    out[:3] += quat.heading_rotation(out[3:7]) @ dq[31:34]  # the heading before the update (pose_update's)
    out[3:7] = quat.from_rotation(quat.to_rotation(out[3:7]) * Rotation.from_rotvec(dq[28:31]))
    return fit.limited(out)


def pose_update(humanoid: Humanoid, qpos: Array, target: Array) -> Array:
    """The update that apply_update would need to take qpos to target (the refinement's training label)."""
    out = np.empty(REFINE_OUTPUT)
    out[:28] = target[humanoid.actuator_qpos] - qpos[humanoid.actuator_qpos]
    out[28:31] = (quat.to_rotation(qpos[3:7]).inv() * quat.to_rotation(target[3:7])).as_rotvec()
    out[31:34] = quat.heading_rotation(qpos[3:7]).T @ (target[:3] - qpos[:3])
    return out


def control_features(humanoid: Humanoid, qpos: Array, qvel: Array, target_q: Array, target_v: Array) -> Array:
    """The control generation unit's input: the simulated state and the refined target."""
    rows = [np.asarray(x, dtype=np.float64)[None] for x in (qpos, qvel, target_q, target_v)]
    return np.asarray(control_features_rows(humanoid, *rows)[0], dtype=np.float64)


def control_features_rows(humanoid: Humanoid, qpos: Array, qvel: Array, target_q: Array, target_v: Array) -> Array:
    """`control_features` of rows (B, nq), (B, nv), (B, nq), (B, nv) -> (B, CONTROL_FEATURES): the batched
    tracker's observations in one pass."""
    hq = humanoid.actuator_qpos
    rel = quat.to_rotation(qpos[:, 3:7]).inv() * quat.to_rotation(target_q[:, 3:7])
    heading = quat.heading_rotations(qpos[:, 3:7])
    # the relative rotation vector, world frame (R(q) r), then in the heading frame (H^T R(q) r)
    world = np.einsum("bij,bj->bi", quat.mats(qpos[:, 3:7]), rel.as_rotvec())
    return np.concatenate(
        [
            state_features_rows(humanoid, qpos, qvel),
            state_features_rows(humanoid, target_q, target_v),
            target_q[:, hq] - qpos[:, hq],
            np.einsum("bji,bj->bi", heading, world),
            np.einsum("bi,bij->bj", target_q[:, :3] - qpos[:, :3], heading),
        ],
        axis=1,
    )
