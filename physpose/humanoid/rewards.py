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
from physpose.humanoid.quat import angle_between, de_heading_rows, heading_rotations, mats, mul_rows

__all__ = [
    "ESTIMATION_WEIGHTS",
    "FORECASTING_WEIGHTS",
    "HeadingTerms",
    "RewardTerms",
    "egopose_reward",
    "heading_frame_terms",
    "heading_frame_terms_rows",
    "quat_angle",
    "residual_reward",
    "reward_from_terms",
    "rewards_from_term_rows",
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
    q, v = np.asarray(qpos, dtype=np.float64)[None], np.asarray(qvel, dtype=np.float64)[None]
    local, ee, height, tilt, vel = heading_frame_terms_rows(humanoid, data.xquat[None], data.xpos[None], q, v)
    return local[0], ee[0], float(height[0]), tilt[0], vel[0]


def heading_frame_terms_rows(
    humanoid: Humanoid, xquat: Array, xpos: Array, qpos: Array, qvel: Array
) -> tuple[Array, Array, Array, Array, Array]:
    """`heading_frame_terms` of rows of states: their bodies' xquat (B, nbody, 4) and xpos (B, nbody, 3), qpos
    (B, nq), qvel (B, nv) -> local quaternions (B, 14, 4), end effectors (B, 5, 3), root heights (B,), tilts
    (B, 4), root velocities (B, 6)."""
    ids = humanoid.body_ids
    parents = humanoid.model.body_parentid[ids[1:]]
    conj = xquat[:, parents] * np.array([1.0, -1.0, -1.0, -1.0])
    local = mul_rows(conj, xquat[:, ids[1:]])  # each body's rotation relative to its parent
    root_q = qpos[:, 3:7]
    rh = heading_rotations(root_q)
    ee = np.einsum("bki,bij->bkj", xpos[:, humanoid.end_effector_ids] - xpos[:, ids[0]][:, None], rh)
    ang_world = np.einsum("bij,bj->bi", mats(root_q), qvel[:, 3:6])
    vel = np.concatenate([np.einsum("bi,bij->bj", qvel[:, :3], rh), np.einsum("bi,bij->bj", ang_world, rh)], 1)
    return local, ee, np.asarray(qpos[:, 2], dtype=np.float64), de_heading_rows(root_q), vel


def _sq_angles(a: Array, b: Array) -> Array:
    """Squared rotation angles between quaternions (..., 4)."""
    dot = np.abs((a * b).sum(-1)) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
    return np.asarray((2.0 * np.arccos(np.clip(dot, 0.0, 1.0))) ** 2)


def reward_from_terms(
    sim: HeadingTerms, ref: HeadingTerms, weights: tuple[float, float, float, float] = ESTIMATION_WEIGHTS
) -> RewardTerms:
    """Eq. 7.2-7.6 from the heading-frame terms of the simulated and the reference state."""
    rows = [tuple(np.asarray(x, dtype=np.float64)[None] for x in terms) for terms in (sim, ref)]
    r_q, r_e, r_p, r_v, total = (float(x[0]) for x in rewards_from_term_rows(rows[0], rows[1], weights))
    return RewardTerms(r_q, r_e, r_p, r_v, total)


def rewards_from_term_rows(
    sim: tuple[Array, ...], ref: tuple[Array, ...], weights: tuple[float, float, float, float] = ESTIMATION_WEIGHTS
) -> tuple[Array, Array, Array, Array, Array]:
    """`reward_from_terms` of rows (each term with a leading batch axis): (r_q, r_e, r_p, r_v, total), (B,) each."""
    lq, e, h, tilt, vel = sim
    rlq, re, rh, rtilt, rvel = ref
    r_q = np.exp(-2.0 * _sq_angles(lq, rlq).sum(-1))
    r_e = np.exp(-20.0 * ((e - re) ** 2).sum((-2, -1)))
    r_p = np.exp(-300.0 * ((h - rh) ** 2 + _sq_angles(tilt, rtilt)))
    dv = vel - rvel
    r_v = np.exp(-(dv[:, :3] ** 2).sum(-1) - 0.1 * (dv[:, 3:] ** 2).sum(-1))
    wq, we, wp, wv = weights
    return r_q, r_e, r_p, r_v, wq * r_q + we * r_e + wp * r_p + wv * r_v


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
