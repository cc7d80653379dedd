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
    "from_rotation",
    "heading_rotation",
    "mat",
    "mul",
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
    return rotate_z(float(yaw(quat_wxyz)))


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
    out = mul(yaw_quat(-float(yaw(quat_wxyz))), quat_wxyz)
    return out if out[0] >= 0 else -out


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
