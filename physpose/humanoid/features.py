"""State features in the humanoid's heading frame (EgoPose); the running normaliser that z-scores them for a
policy is physpose.policies.normalizer.

Features are computed in the frame that shares the root's position and heading but not its roll and
pitch, so they do not change when the person walks elsewhere or turns: a policy trained on them sees
the same input for the same motion anywhere on the floor.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.model import Humanoid
from physpose.humanoid.quat import (
    de_heading,
    de_heading_rows,
    heading_rotation,
    heading_rotations,
    mat,
    mats,
    mul,
    rotate_z,
    yaw_quat,
)

__all__ = [
    "FEATURE_LAYOUT",
    "POSE_DIMS",
    "de_heading",
    "mirror_features",
    "state_features",
    "state_features_rows",
    "state_from_features",
    "to_heading_frame",
]

Array = NDArray[np.float64]


def to_heading_frame(quat_wxyz: Array, vectors: Array) -> Array:
    """World vectors (..., 3) expressed in the heading frame of a root orientation."""
    return np.asarray(vectors) @ heading_rotation(quat_wxyz)


# (name, size) of each block of state_features, in order; the first POSE_DIMS values are the pose p_t
# of the thesis's E_pose (root height, de-headed root orientation, joint angles), the rest its velocity.
FEATURE_LAYOUT = (
    ("root_height", 1),
    ("root_tilt_wxyz", 4),
    ("joint_angles", 28),
    ("root_linear_velocity_heading", 3),
    ("root_angular_velocity_heading", 3),
    ("joint_velocities", 28),
)
POSE_DIMS = 33


def state_features(humanoid: Humanoid, qpos: Array, qvel: Array) -> Array:
    """EgoPose's humanoid state z_t: root height, de-headed root orientation, joint angles, root linear
    and angular velocity in the heading frame, joint velocities (1 + 4 + 28 + 3 + 3 + 28 = 67 values)."""
    rows = state_features_rows(humanoid, np.asarray(qpos, dtype=float)[None], np.asarray(qvel, dtype=float)[None])
    return np.asarray(rows[0], dtype=np.float64)


def state_features_rows(humanoid: Humanoid, qpos: Array, qvel: Array) -> Array:
    """`state_features` of rows of states: qpos (B, nq), qvel (B, nv) -> (B, 67)."""
    q = np.asarray(qpos, dtype=float)
    v = np.asarray(qvel, dtype=float)
    quat = q[:, 3:7]
    heading = heading_rotations(quat)
    ang_world = np.einsum("bij,bj->bi", mats(quat), v[:, 3:6])  # free-joint angular velocity: body frame
    return np.concatenate(
        [
            q[:, 2:3],
            de_heading_rows(quat),
            q[:, humanoid.actuator_qpos],
            np.einsum("bi,bij->bj", v[:, :3], heading),  # world vectors in the heading frame (to_heading_frame)
            np.einsum("bi,bij->bj", ang_world, heading),
            v[:, humanoid.actuator_dof],
        ],
        axis=1,
    )


def state_from_features(
    humanoid: Humanoid, features: Array, xy: Array | tuple[float, float] = (0.0, 0.0), yaw: float = 0.0
) -> tuple[Array, Array]:
    """qpos and qvel of heading-frame state features, placed at root position `xy` with heading `yaw`
    (what the features leave out); the tilt quaternion is renormalized."""
    z = np.asarray(features, dtype=float)
    tilt = z[1:5] / max(float(np.linalg.norm(z[1:5])), 1e-9)
    quat_wxyz = mul(yaw_quat(yaw), tilt)
    rz = rotate_z(yaw)
    qpos = np.zeros(humanoid.nq)
    qpos[:2] = xy
    qpos[2] = z[0]
    qpos[3:7] = quat_wxyz
    qpos[humanoid.actuator_qpos] = z[5:33]
    qvel = np.zeros(humanoid.nv)
    qvel[:3] = rz @ z[33:36]
    qvel[3:6] = mat(quat_wxyz).T @ (rz @ z[36:39])  # the free joint's angular velocity is in the body frame
    qvel[humanoid.actuator_dof] = z[39:67]
    return qpos, qvel


def mirror_features(humanoid: Humanoid) -> tuple[NDArray[np.int64], Array]:
    """(permutation, signs) with z_mirror = signs * z[permutation]: the features of the left-right mirror
    image (y -> -y) of a state, as physpose.humanoid.retarget.mirror mirrors a motion."""
    m = humanoid.model
    names = [m.joint(int(m.actuator_trnid[i, 0])).name for i in range(m.nu)]
    index = {n: i for i, n in enumerate(names)}
    jperm = np.array([index[n.replace("right_", "@").replace("left_", "right_").replace("@", "left_")] for n in names])
    jsign = np.array([-1.0 if n.endswith(("_x", "_z")) else 1.0 for n in names])
    nu = len(names)
    perm = np.concatenate([[0], [1, 2, 3, 4], 5 + jperm, [33, 34, 35], [36, 37, 38], 33 + 6 + jperm])
    sign = np.concatenate([[1.0], [1.0, -1.0, 1.0, -1.0], jsign, [1.0, -1.0, 1.0], [-1.0, 1.0, -1.0], jsign])
    assert perm.shape == (6 + 2 * nu + 5,)
    return perm.astype(np.int64), sign
