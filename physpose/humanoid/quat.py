"""Quaternions and headings: the one place the humanoid's rotation conventions live.

MuJoCo's convention throughout: unit quaternions w-x-y-z, Z up. The *heading* of a root orientation is
its yaw about world z (the direction the body's x axis points in the floor plane); the *heading frame*
shares the root's position and yaw but not its roll and pitch. Functions take one quaternion (4,) or
rows of them (..., 4) where noted.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "angle_between",
    "de_heading",
    "de_heading_rows",
    "from_rotation",
    "heading_rotation",
    "heading_rotations",
    "mat",
    "mats",
    "mul",
    "mul_rows",
    "rotate_z",
    "to_rotation",
    "wrap_angle",
    "yaw",
    "yaw_quat",
]

Array = NDArray[np.float64]


def yaw(quat_wxyz: Array) -> Array:
    """Heading (rad) of quaternions (..., 4): a scalar array for one quaternion."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.asarray(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


def wrap_angle(angle: Array | float) -> Array:
    """Angles wrapped to (-pi, pi]."""
    return np.asarray(np.angle(np.exp(1j * np.asarray(angle, dtype=np.float64))))


def yaw_quat(angle: float) -> Array:
    """The rotation by `angle` about world z."""
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def rotate_z(angle: float) -> Array:
    """3x3 rotation matrix by `angle` about z."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def heading_rotation(quat_wxyz: Array) -> Array:
    """Rotation matrix of the root's heading (its yaw about world z)."""
    return heading_rotations(np.asarray(quat_wxyz, dtype=np.float64).reshape(4))


def heading_rotations(quat_wxyz: Array) -> Array:
    """Rotation matrices (..., 3, 3) of the headings of quaternions (..., 4)."""
    a = yaw(quat_wxyz)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1], out[..., 2, 2] = c, -s, s, c, 1.0
    return out


def mul_rows(a: Array, b: Array) -> Array:
    """Hamilton products a * b of rows of quaternions (..., 4)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def mats(quat_wxyz: Array) -> Array:
    """Rotation matrices (..., 3, 3) of rows of quaternions (..., 4), normalised first (as MuJoCo's)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=-1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=-1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=-1),
        ],
        axis=-2,
    )


def de_heading_rows(quat_wxyz: Array) -> Array:
    """`de_heading` of rows of quaternions (..., 4)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    half = -0.5 * yaw(q)
    inv = np.zeros(q.shape)
    inv[..., 0], inv[..., 3] = np.cos(half), np.sin(half)
    out = mul_rows(inv, q)
    return np.where(out[..., :1] >= 0, out, -out)


def mul(a: Array, b: Array) -> Array:
    """Hamilton product a * b of two quaternions."""
    out = np.empty(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    return out


def mat(quat_wxyz: Array) -> Array:
    """3x3 rotation matrix of a quaternion."""
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat_wxyz, dtype=np.float64))
    return out.reshape(3, 3)


def de_heading(quat_wxyz: Array) -> Array:
    """The orientation with its heading removed (roll and pitch only), with w >= 0."""
    return de_heading_rows(np.asarray(quat_wxyz, dtype=np.float64).reshape(4))


def angle_between(a: Array, b: Array) -> float:
    """Rotation angle (rad) of the relative rotation between two quaternions: ||a (-) b||."""
    dot = abs(float(np.dot(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def to_rotation(quat_wxyz: Array) -> Rotation:
    """A scipy Rotation of one or rows of w-x-y-z quaternions (scipy's own order is x-y-z-w)."""
    return Rotation.from_quat(np.asarray(quat_wxyz, dtype=np.float64), scalar_first=True)


def from_rotation(rotation: Rotation) -> Array:
    """The w-x-y-z quaternion(s) of a scipy Rotation."""
    return np.asarray(rotation.as_quat(scalar_first=True), dtype=np.float64)
