"""EgoPose's imitation reward (thesis Eq. 7.2-7.6) and RFC's residual penalty (Eq. 2.5).

r = w_q r_q + w_e r_e + w_p r_p + w_v r_v with (0.5, 0.3, 0.1, 0.1) for estimation and (0.3, 0.5, 0.1,
0.1) for forecasting; every feature is in the heading frame, so drift does not zero the reward. RFC
regularizes the residual: r_reg = exp(-k_r ||eta||^2), added with weight w_reg; here eta is the residual
in units of its bound (force / force limit, torque / torque limit), so k_r reads the same for any body.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.model import Humanoid
from physpose.humanoid.quat import angle_between, de_heading, heading_rotation, mat

__all__ = [
    "ESTIMATION_WEIGHTS",
    "FORECASTING_WEIGHTS",
    "HeadingTerms",
    "RewardTerms",
    "egopose_reward",
    "heading_frame_terms",
    "quat_angle",
    "residual_reward",
    "reward_from_terms",
]

Array = NDArray[np.float64]
ESTIMATION_WEIGHTS = (0.5, 0.3, 0.1, 0.1)
FORECASTING_WEIGHTS = (0.3, 0.5, 0.1, 0.1)
quat_angle = angle_between  # the thesis's ||a (-) b||

# local quaternions (14, 4), end effectors (5, 3), root height, de-headed root quaternion (4), root velocity (6)
HeadingTerms = tuple[Array, Array, float, Array, Array]


@dataclass(frozen=True)
class RewardTerms:
    pose: float
    end_effector: float
    root_pose: float
    root_velocity: float
    total: float


def heading_frame_terms(humanoid: Humanoid, data: mujoco.MjData, qpos: Array, qvel: Array) -> HeadingTerms:
    """What the reward compares, from a state whose kinematics `data` holds (xquat, xpos)."""
    m = humanoid.model
    ids = humanoid.body_ids
    local = np.empty((len(ids) - 1, 4))
    neg = np.empty(4)
    for i, b in enumerate(ids[1:]):
        mujoco.mju_negQuat(neg, data.xquat[m.body_parentid[b]])
        mujoco.mju_mulQuat(local[i], neg, data.xquat[b])
    rh = heading_rotation(qpos[3:7])
    ee = (data.xpos[humanoid.end_effector_ids] - data.xpos[ids[0]]) @ rh
    vel = np.concatenate([qvel[:3] @ rh, (mat(qpos[3:7]) @ qvel[3:6]) @ rh])
    return local, ee, float(qpos[2]), de_heading(qpos[3:7]), vel


def _sq_angles(a: Array, b: Array) -> Array:
    """Squared rotation angles between rows of quaternions (N, 4)."""
    dot = np.abs(np.einsum("ij,ij->i", a, b)) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))
    return np.asarray((2.0 * np.arccos(np.clip(dot, 0.0, 1.0))) ** 2)


def reward_from_terms(
    sim: HeadingTerms, ref: HeadingTerms, weights: tuple[float, float, float, float] = ESTIMATION_WEIGHTS
) -> RewardTerms:
    """Eq. 7.2-7.6 from the heading-frame terms of the simulated and the reference state."""
    lq, e, h, tilt, vel = sim
    rlq, re, rh, rtilt, rvel = ref
    r_q = float(np.exp(-2.0 * _sq_angles(lq, rlq).sum()))
    r_e = float(np.exp(-20.0 * float(((e - re) ** 2).sum())))
    r_p = float(np.exp(-300.0 * ((h - rh) ** 2 + angle_between(tilt, rtilt) ** 2)))
    r_v = float(np.exp(-float(((vel[:3] - rvel[:3]) ** 2).sum()) - 0.1 * float(((vel[3:] - rvel[3:]) ** 2).sum())))
    wq, we, wp, wv = weights
    return RewardTerms(r_q, r_e, r_p, r_v, wq * r_q + we * r_e + wp * r_p + wv * r_v)


def residual_reward(normalized_wrench: Array, k_r: float = 1.0) -> float:
    """RFC-implicit's r_reg = exp(-k_r ||eta||^2), eta in units of the residual bound."""
    return float(np.exp(-k_r * float(np.square(normalized_wrench).sum())))


def egopose_reward(
    humanoid: Humanoid,
    qpos: Array,
    qvel: Array,
    ref_qpos: Array,
    ref_qvel: Array,
    weights: tuple[float, float, float, float] = ESTIMATION_WEIGHTS,
) -> RewardTerms:
    """The four sub-rewards and their weighted sum for one frame (simulated vs reference state)."""
    d = mujoco.MjData(humanoid.model)
    terms = []
    for q, v in ((qpos, qvel), (ref_qpos, ref_qvel)):
        d.qpos[:] = q
        mujoco.mj_kinematics(humanoid.model, d)
        terms.append(heading_frame_terms(humanoid, d, np.asarray(q), np.asarray(v)))
    return reward_from_terms(terms[0], terms[1], weights)
