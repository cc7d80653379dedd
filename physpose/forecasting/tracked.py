"""Physically tracked forecasts (thesis §2.5's dual-policy idea, issue 13 §3): each kinematic body-motion sample
is followed by the simulated humanoid, so the published future obeys contact (no sliding, no sinking).

1. Inverse kinematics: the sample's 15 body positions per frame become humanoid qpos by a damped
   Gauss-Newton fit (MuJoCo body Jacobians, joint ranges kept, a small pull toward the previous frame for
   what positions do not fix, such as the twist of a limb about its own axis), each frame started from the
   one before, the first from the person's current qpos.
2. Tracking: the inverse-dynamics expert (physpose.humanoid.expert.track: PD targets and the bounded
   residual root wrench) follows that qpos motion at 450 Hz from its first frame in a world of its own; a
   fall resets onto the reference, as in `physpose motion track`.
3. The tracked sample is the simulated body positions per frame.

Foot sliding and ground penetration (physpose.humanoid.metrics, on the foot boxes' corners) of the kinematic
sample (its IK qpos) against the tracked one are what `physpose eval motion --tracked N` reports, with the
cost per sample.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.env import Physics
from physpose.humanoid.expert import track
from physpose.humanoid.kinematics import body_positions, foot_corner_positions
from physpose.humanoid.metrics import foot_sliding, ground_penetration
from physpose.humanoid.model import Humanoid
from physpose.humanoid.motion import Motion, finite_difference_qvel

__all__ = ["TrackedSample", "fit_positions", "track_sample"]

F64 = NDArray[np.float64]


def fit_positions(humanoid: Humanoid, targets: F64, q0: F64, iterations: int = 6, prior: float = 0.05) -> F64:
    """qpos (T, nq) whose 15 body origins match `targets` (T, 15, 3) (least squares), from `q0` (nq,)."""
    m = humanoid.model
    d = mujoco.MjData(m)
    ids = humanoid.body_ids
    nv = m.nv
    jac = np.zeros((3, nv))
    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    limited = m.jnt_limited[1:].astype(bool)
    q = np.asarray(q0, dtype=np.float64).copy()
    out = np.empty((len(targets), m.nq))
    for t, target in enumerate(np.asarray(targets, dtype=np.float64)):
        q_prev = q.copy()
        for _ in range(iterations):
            d.qpos[:] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            r = (d.xpos[ids] - target).reshape(-1)
            rows = []
            for b in ids:
                mujoco.mj_jacBody(m, d, jac, None, int(b))
                rows.append(jac.copy())
            j = np.vstack(rows)
            dq_prev = np.zeros(nv)
            mujoco.mj_differentiatePos(m, dq_prev, 1.0, q, q_prev)
            h = j.T @ j + (prior**2 + 1e-6) * np.eye(nv)
            g = j.T @ r - prior**2 * dq_prev
            step = -np.linalg.solve(h, g)
            mujoco.mj_integratePos(m, q, step, 1.0)
            hinges = q[7:]
            hinges[limited] = np.clip(hinges[limited], lo[limited], hi[limited])
        q[3:7] /= np.linalg.norm(q[3:7])
        out[t] = q
    return out


@dataclass(frozen=True)
class TrackedSample:
    """One sample followed by the simulated humanoid: body positions (T, 15, 3) kinematic (the IK fit) and
    tracked, their foot sliding / ground penetration (mm), the residual force and torque applied at the root
    (mean |f| in N, mean |tau| in N m), resets, ms."""

    kinematic: F64
    tracked: F64
    fs_kinematic: float
    gp_kinematic: float
    fs_tracked: float
    gp_tracked: float
    residual_force: float
    residual_torque: float
    resets: int
    ik_ms: float
    track_ms: float


def track_sample(humanoid: Humanoid, sample: F64, q_now: F64, fps: float = 30.0) -> TrackedSample:
    """Follows one forecast sample (T, 15, 3) from the person's current qpos `q_now` (its first frame)."""
    t0 = time.perf_counter()
    q = fit_positions(humanoid, sample, q_now)
    qpos = np.vstack([np.asarray(q_now, dtype=np.float64)[None], q])
    t1 = time.perf_counter()
    motion = Motion("forecast", fps, qpos, finite_difference_qvel(humanoid.model, qpos, 1.0 / fps))
    physics = Physics()
    physics.reset(motion.qpos[0], motion.qvel[0])  # the reference is placed on the body: where the person is
    result = track(physics, motion)
    t2 = time.perf_counter()
    kin_corners = foot_corner_positions(humanoid, qpos[1:])
    sim_corners = foot_corner_positions(humanoid, result.qpos[1:])
    force = float(np.linalg.norm(result.residuals[:, :3], axis=1).mean()) if len(result.residuals) else 0.0
    torque = float(np.linalg.norm(result.residuals[:, 3:6], axis=1).mean()) if len(result.residuals) else 0.0
    return TrackedSample(
        body_positions(humanoid, qpos[1:]),
        body_positions(humanoid, result.qpos[1:]),
        foot_sliding(kin_corners),
        ground_penetration(kin_corners),
        foot_sliding(sim_corners),
        ground_penetration(sim_corners),
        force,
        torque,
        result.falls,
        1e3 * (t1 - t0),
        1e3 * (t2 - t1),
    )
