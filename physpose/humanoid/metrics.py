"""The thesis's evaluation metrics (EgoPose ch. 7, SimPoE ch. 5), on plain arrays.

Positions in metres in, millimetres out where the thesis reports mm. Root-centred metrics subtract
joint 0 (the pelvis). Foot sliding and ground penetration use the foot boxes' corners (the proxy's
"mesh vertices").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "acceleration_error",
    "average_acceleration",
    "foot_sliding",
    "ground_penetration",
    "heading_centred",
    "mean_joint_error_deg",
    "mpjpe",
    "number_of_resets",
    "pa_mpjpe",
    "pose_error",
    "velocity_error",
]

Array = NDArray[np.float64]


def mean_joint_error_deg(angles: Array, ref: Array) -> float:
    """Mean absolute hinge-angle error (deg): the expert's tracking error."""
    return float(np.degrees(np.abs(np.asarray(angles) - np.asarray(ref))).mean())


def pose_error(pose: Array, ref: Array) -> float:
    """E_pose = 1/T sum_t ||p_t - p^_t||_2 over pose vectors (T, D)."""
    return float(np.linalg.norm(np.asarray(pose) - np.asarray(ref), axis=-1).mean())


def velocity_error(pose: Array, ref: Array, dt: float = 1.0) -> float:
    """E_vel = 1/T sum_t ||v_t - v^_t||_2, velocities by finite differences of the poses."""
    v = np.diff(np.asarray(pose), axis=0) / dt
    vr = np.diff(np.asarray(ref), axis=0) / dt
    return float(np.linalg.norm(v - vr, axis=-1).mean())


def average_acceleration(joint_angles: Array, dt: float = 1.0) -> float:
    """A_accl = 1/(T G) sum_t ||a_t||_1, joint accelerations (T, G) by second differences."""
    acc = np.diff(np.asarray(joint_angles), n=2, axis=0) / dt**2
    return float(np.abs(acc).sum() / (acc.shape[0] * acc.shape[1]))


def number_of_resets(fell: Array) -> int:
    """N_reset: how many times the humanoid became unstable (rising edges of a per-frame fall flag)."""
    f = np.asarray(fell, dtype=bool)
    return int(f[0]) + int(np.count_nonzero(f[1:] & ~f[:-1])) if f.size else 0


def _centre(joints: Array) -> Array:
    j = np.asarray(joints, dtype=float)
    return np.asarray(j - j[..., :1, :])


def heading_centred(joints: Array, root_quats: Array) -> Array:
    """Joints (T, J, 3) root-centred and turned into each frame's root heading frame (root w-x-y-z quats
    (T, 4)): poses compared without where the body is or which way it faces."""
    from physpose.humanoid.quat import heading_rotation

    j = _centre(joints)
    return np.stack([f @ heading_rotation(q) for f, q in zip(j, np.asarray(root_quats), strict=True)])


def mpjpe(joints: Array, ref: Array) -> float:
    """Mean per joint position error (mm), root-centred; joints (T, J, 3) in metres."""
    return float(1000 * np.linalg.norm(_centre(joints) - _centre(ref), axis=-1).mean())


def _procrustes(x: Array, y: Array) -> Array:
    """x aligned to y by the similarity transform (rotation, scale, translation) that fits best."""
    mx, my = x.mean(0), y.mean(0)
    x0, y0 = x - mx, y - my
    u, s, vt = np.linalg.svd(x0.T @ y0)
    d = np.sign(np.linalg.det(u @ vt))
    corr = np.diag([1.0, 1.0, d])
    r = u @ corr @ vt
    scale = float((s * np.diag(corr)).sum() / (x0**2).sum())
    return np.asarray(scale * x0 @ r + my)


def pa_mpjpe(joints: Array, ref: Array) -> float:
    """Procrustes-aligned MPJPE (mm): per frame, after the best rotation, scale and translation."""
    j, r = np.asarray(joints, dtype=float), np.asarray(ref, dtype=float)
    errors = [1000 * np.linalg.norm(_procrustes(a, b) - b, axis=-1).mean() for a, b in zip(j, r, strict=True)]
    return float(np.mean(errors))


def acceleration_error(joints: Array, ref: Array) -> float:
    """Accel (mm/frame^2): mean norm of the difference of root-centred joint accelerations."""
    a = np.diff(_centre(joints), n=2, axis=0)
    b = np.diff(_centre(ref), n=2, axis=0)
    return float(1000 * np.linalg.norm(a - b, axis=-1).mean())


def foot_sliding(corners: Array, contact_height: float = 0.005) -> float:
    """FS (mm): mean horizontal displacement of foot corners (T, V, 3) in contact in two adjacent frames."""
    c = np.asarray(corners, dtype=float).reshape(np.shape(corners)[0], -1, 3)
    touch = c[..., 2] <= contact_height
    both = touch[1:] & touch[:-1]
    if not both.any():
        return 0.0
    step = np.linalg.norm(c[1:, :, :2] - c[:-1, :, :2], axis=-1)
    return float(1000 * step[both].mean())


def ground_penetration(corners: Array) -> float:
    """GP (mm): mean depth below the floor (z = 0) of the foot corners that are below it."""
    z = np.asarray(corners, dtype=float)[..., 2].ravel()
    below = z < 0
    return float(1000 * -z[below].mean()) if below.any() else 0.0
