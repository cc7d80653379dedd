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

__all__ = ["LEASH_DEG", "LEASH_M", "Anchor", "Reference", "ReferenceKinematics"]

Array = NDArray[np.float64]

# how far the body may be from the anchored reference before the anchor follows it: horizontally (m) and in
# heading (deg); what the learned tracker trained under (physpose.training.tracker_env)
LEASH_M = 0.15
LEASH_DEG = 8.0


@dataclass
class Anchor:
    """World pose of the clip: positions p -> Rz(yaw) p + (offset, 0), orientations q -> qz(yaw) q."""

    yaw: float = 0.0
    offset: Array = field(default_factory=lambda: np.zeros(2))

    def copy(self) -> Anchor:
        return Anchor(self.yaw, self.offset.copy())

    def qpos(self, q: Array) -> Array:
        """A qpos (root xyz, root quaternion wxyz, joints) under the anchor."""
        out = np.array(q, dtype=np.float64)
        out[:3] = quat.rotate_z(self.yaw) @ out[:3]
        out[:2] += self.offset
        out[3:7] = quat.mul(quat.yaw_quat(self.yaw), out[3:7])
        return out

    def qvel(self, v: Array) -> Array:
        """A qvel (or qacc) under the anchor: the world linear part turns; the body-frame angular does not."""
        out = np.array(v, dtype=np.float64)
        out[:3] = quat.rotate_z(self.yaw) @ out[:3]
        return out

    def turn_about(self, angle: float, pivot: Array) -> None:
        """Turns the anchored clip by `angle` about the vertical through `pivot` (x, y)."""
        self.yaw += angle
        self.offset = quat.rotate_z(angle)[:2, :2] @ (self.offset - pivot) + pivot

    def follow(self, q: Array, body_qpos: Array, leash_m: float, leash_rad: float) -> None:
        """Moves the anchor by whatever puts the body beyond the leash of `q` anchored (position, then
        heading)."""
        ref = self.qpos(q)
        error = np.asarray(body_qpos[:2]) - ref[:2]
        dist = float(np.linalg.norm(error))
        if dist > leash_m:
            self.offset = self.offset + error * (1.0 - leash_m / dist)
            ref = self.qpos(q)
        turn = float(quat.wrap_angle(quat.yaw(body_qpos[3:7]) - quat.yaw(ref[3:7])))
        if abs(turn) > leash_rad:
            self.turn_about(turn - np.sign(turn) * leash_rad, ref[:2])

    def place(self, q: Array, body_qpos: Array) -> None:
        """Anchors `q` on the body: the same root position (x, y) and heading."""
        ref = self.qpos(q)
        self.turn_about(float(quat.wrap_angle(quat.yaw(body_qpos[3:7]) - quat.yaw(ref[3:7]))), ref[:2])
        self.offset = self.offset + (np.asarray(body_qpos[:2]) - self.qpos(q)[:2])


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

    def __init__(
        self, motion: Motion, humanoid: Humanoid, *, leash_m: float = LEASH_M, leash_deg: float = LEASH_DEG
    ) -> None:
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

    def qpos(self, k: int) -> Array:
        return self.anchor.qpos(self.motion.qpos[k])

    def qvel(self, k: int) -> Array:
        return self.anchor.qvel(self.motion.qvel[k])

    def qacc(self, k: int) -> Array:
        return self.anchor.qvel(self.acc[k])

    def follow(self, k: int, body_qpos: Array) -> None:
        """Moves the anchor by whatever puts the body beyond the leash of frame k (position, then heading)."""
        self.anchor.follow(self.motion.qpos[k], body_qpos, self.leash_m, self.leash_rad)

    def place(self, k: int, body_qpos: Array) -> None:
        """Anchors frame k on the body: the same root position (x, y) and heading."""
        self.anchor.place(self.motion.qpos[k], body_qpos)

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
