"""A motion to follow, placed on the floor by an anchor that can follow the simulated body.

A reference is a Motion seen through an *anchor*: a rotation about world z and a horizontal shift.
Tracking a clip physically with a bounded residual, the body drifts from the clip's path (its feet
land where the clip's did, relative to a body that is a little off), and pulling it back would take
exactly the non-physical root force the bound forbids. So the anchor follows instead: when the body is
more than `leash_m` from the anchored reference root, or its heading more than `leash_deg` off, the
anchor moves by the excess (`follow`). What is tracked is then the clip's motion in the body's own
heading frame, which is also all an egocentric or third-person policy can observe. `place` puts the
anchored reference exactly on a body (its root position and heading), for starts and resets in place.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid import quat
from physpose.humanoid.model import Humanoid
from physpose.humanoid.motion import Motion

if TYPE_CHECKING:
    from physpose.humanoid.rewards import HeadingTerms

__all__ = ["Anchor", "Reference", "ReferenceKinematics"]

Array = NDArray[np.float64]


@dataclass
class Anchor:
    """World pose of the clip: positions p -> Rz(yaw) p + (offset, 0), orientations q -> qz(yaw) q."""

    yaw: float = 0.0
    offset: Array = field(default_factory=lambda: np.zeros(2))

    def copy(self) -> Anchor:
        return Anchor(self.yaw, self.offset.copy())


@dataclass(frozen=True)
class ReferenceKinematics:
    """Per-frame quantities of the clip that do not depend on the anchor (for rewards and features).

    local_quats (T, 14, 4): each skeleton body's rotation relative to its parent; end_effectors (T, 5, 3):
    root -> head, hands, feet in the heading frame; root_height (T,); root_tilt (T, 4): the de-headed root
    orientation; root_velocity (T, 6): linear and angular velocity in the heading frame; head_height (T,).
    """

    local_quats: Array
    end_effectors: Array
    root_height: Array
    root_tilt: Array
    root_velocity: Array
    head_height: Array

    def terms(self, k: int) -> HeadingTerms:
        """Frame k's side of the imitation reward (physpose.humanoid.rewards.reward_from_terms)."""
        return (
            self.local_quats[k],
            self.end_effectors[k],
            float(self.root_height[k]),
            self.root_tilt[k],
            self.root_velocity[k],
        )


class Reference:
    """`motion` (on `humanoid`) under an anchor; frame k's qpos, qvel and interval acceleration."""

    def __init__(self, motion: Motion, humanoid: Humanoid, *, leash_m: float = 0.15, leash_deg: float = 8.0) -> None:
        self.motion = motion
        self.humanoid = humanoid
        self.leash_m = leash_m
        self.leash_rad = float(np.radians(leash_deg))
        self.anchor = Anchor()
        n = motion.num_frames
        self.acc = np.zeros((n, humanoid.nv))
        if n > 1:
            self.acc[:-1] = (motion.qvel[1:] - motion.qvel[:-1]) / motion.dt

    @property
    def num_frames(self) -> int:
        return self.motion.num_frames

    @property
    def dt(self) -> float:
        return self.motion.dt

    def _rz(self) -> Array:
        return quat.rotate_z(self.anchor.yaw)

    def qpos(self, k: int) -> Array:
        q = self.motion.qpos[k].copy()
        q[:3] = self._rz() @ q[:3]
        q[:2] += self.anchor.offset
        q[3:7] = quat.mul(quat.yaw_quat(self.anchor.yaw), q[3:7])
        return np.asarray(q)

    def qvel(self, k: int) -> Array:
        v = self.motion.qvel[k].copy()
        v[:3] = self._rz() @ v[:3]  # world linear velocity turns with the anchor; the body-frame angular does not
        return np.asarray(v)

    def qacc(self, k: int) -> Array:
        a = self.acc[k].copy()
        a[:3] = self._rz() @ a[:3]
        return np.asarray(a)

    def _turn_about(self, angle: float, pivot: Array) -> None:
        """Turns the anchored clip by `angle` about the vertical through `pivot` (x, y)."""
        self.anchor.yaw += angle
        self.anchor.offset = quat.rotate_z(angle)[:2, :2] @ (self.anchor.offset - pivot) + pivot

    def follow(self, k: int, body_qpos: Array) -> None:
        """Moves the anchor by whatever puts the body beyond the leash of frame k (position, then heading)."""
        ref = self.qpos(k)
        error = np.asarray(body_qpos[:2]) - ref[:2]
        dist = float(np.linalg.norm(error))
        if dist > self.leash_m:
            self.anchor.offset = self.anchor.offset + error * (1.0 - self.leash_m / dist)
            ref = self.qpos(k)
        turn = float(quat.wrap_angle(quat.yaw(body_qpos[3:7]) - quat.yaw(ref[3:7])))
        if abs(turn) > self.leash_rad:
            self._turn_about(turn - np.sign(turn) * self.leash_rad, ref[:2])

    def place(self, k: int, body_qpos: Array) -> None:
        """Anchors frame k on the body: the same root position (x, y) and heading."""
        ref = self.qpos(k)
        self._turn_about(float(quat.wrap_angle(quat.yaw(body_qpos[3:7]) - quat.yaw(ref[3:7]))), ref[:2])
        self.anchor.offset = self.anchor.offset + (np.asarray(body_qpos[:2]) - self.qpos(k)[:2])

    @cached_property
    def kinematics(self) -> ReferenceKinematics:
        return reference_kinematics(self.humanoid, self.motion.qpos, self.motion.qvel)


def reference_kinematics(humanoid: Humanoid, qpos: Array, qvel: Array) -> ReferenceKinematics:
    """The anchor-free per-frame quantities of a qpos/qvel sequence (see ReferenceKinematics)."""
    from physpose.humanoid.rewards import heading_frame_terms

    m = humanoid.model
    d = mujoco.MjData(m)
    n = qpos.shape[0]
    local = np.empty((n, len(humanoid.body_ids) - 1, 4))
    ee = np.empty((n, len(humanoid.end_effector_ids), 3))
    height, tilt, vel, head = np.empty(n), np.empty((n, 4)), np.empty((n, 6)), np.empty(n)
    head_id = m.body("head").id
    for k in range(n):
        d.qpos[:] = qpos[k]
        mujoco.mj_kinematics(m, d)
        local[k], ee[k], height[k], tilt[k], vel[k] = heading_frame_terms(humanoid, d, qpos[k], qvel[k])
        head[k] = d.xpos[head_id, 2]
    return ReferenceKinematics(local, ee, height, tilt, vel, head)
