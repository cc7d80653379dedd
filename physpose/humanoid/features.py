"""State features in the humanoid's heading frame (EgoPose) and a running normalizer (online z-filter).

Features are computed in the frame that shares the root's position and heading but not its roll and
pitch, so they do not change when the person walks elsewhere or turns: a policy trained on them sees
the same input for the same motion anywhere on the floor.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.model import Humanoid
from physpose.humanoid.quat import de_heading, heading_rotation, mat

__all__ = ["RunningNormalizer", "de_heading", "state_features", "to_heading_frame"]

Array = NDArray[np.float64]


def to_heading_frame(quat_wxyz: Array, vectors: Array) -> Array:
    """World vectors (..., 3) expressed in the heading frame of a root orientation."""
    return np.asarray(vectors) @ heading_rotation(quat_wxyz)


def state_features(humanoid: Humanoid, qpos: Array, qvel: Array) -> Array:
    """EgoPose's humanoid state z_t: root height, de-headed root orientation, joint angles, root linear
    and angular velocity in the heading frame, joint velocities (1 + 4 + 28 + 3 + 3 + 28 = 67 values)."""
    q = np.asarray(qpos, dtype=float)
    v = np.asarray(qvel, dtype=float)
    quat = q[3:7]
    ang_world = mat(quat) @ v[3:6]  # free-joint angular velocity is in the body frame
    return np.concatenate(
        [
            q[2:3],
            de_heading(quat),
            q[humanoid.actuator_qpos],
            to_heading_frame(quat, v[:3]),
            to_heading_frame(quat, ang_world),
            v[humanoid.actuator_dof],
        ]
    )


class RunningNormalizer:
    """Online mean and variance (Welford / Chan merge) that z-scores features; clipped to +-clip."""

    def __init__(self, size: int, clip: float = 5.0, eps: float = 1e-8) -> None:
        self.count = 0.0
        self.mean = np.zeros(size)
        self.m2 = np.zeros(size)
        self.clip = clip
        self.eps = eps

    def update(self, x: Array) -> None:
        batch = np.atleast_2d(np.asarray(x, dtype=float))
        n = batch.shape[0]
        if n == 0:
            return
        b_mean = batch.mean(0)
        b_m2 = ((batch - b_mean) ** 2).sum(0)
        total = self.count + n
        delta = b_mean - self.mean
        self.mean = self.mean + delta * n / total
        self.m2 = self.m2 + b_m2 + delta**2 * self.count * n / total
        self.count = total

    @property
    def var(self) -> Array:
        return self.m2 / self.count if self.count > 1 else np.ones_like(self.mean)

    def __call__(self, x: Array) -> Array:
        z = (np.asarray(x, dtype=float) - self.mean) / np.sqrt(self.var + self.eps)
        return np.asarray(np.clip(z, -self.clip, self.clip))

    def state_dict(self) -> dict[str, Array]:
        return {"count": np.array([self.count]), "mean": self.mean.copy(), "m2": self.m2.copy()}

    def load_state_dict(self, state: dict[str, Array]) -> None:
        self.count = float(state["count"][0])
        self.mean = np.asarray(state["mean"], dtype=float).copy()
        self.m2 = np.asarray(state["m2"], dtype=float).copy()
