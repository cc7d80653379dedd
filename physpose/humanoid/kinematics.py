"""Forward kinematics of qpos sequences: body and keypoint positions, and the lowest point on the body."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.model import Humanoid

__all__ = ["body_positions", "foot_corner_positions", "forward_kinematics", "lowest_points"]


def forward_kinematics(
    humanoid: Humanoid, qpos: NDArray[np.float64], data: mujoco.MjData | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per frame: the 15 joint positions (T, 15, 3), body rotations (T, 15, 3, 3) and keypoint sites (T, S, 3).
    `data`: an MjData of the humanoid's model to compute them in (its state is overwritten; making one
    costs more than the kinematics of a frame, which matters to a caller at every control step)."""
    m = humanoid.model
    d = mujoco.MjData(m) if data is None else data
    qpos = np.atleast_2d(qpos)
    ids = humanoid.body_ids
    sites = humanoid.site_ids
    pos = np.empty((qpos.shape[0], len(ids), 3))
    rot = np.empty((qpos.shape[0], len(ids), 3, 3))
    site_pos = np.empty((qpos.shape[0], len(sites), 3))
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos[k] = d.xpos[ids]
        rot[k] = d.xmat[ids].reshape(-1, 3, 3)
        site_pos[k] = d.site_xpos[sites]
    return pos, rot, site_pos


def body_positions(
    humanoid: Humanoid, qpos: NDArray[np.float64], data: mujoco.MjData | None = None
) -> NDArray[np.float64]:
    """The 15 joint (body origin) positions per frame, (T, 15, 3): the joints of MPJPE (`data`: as in
    forward_kinematics)."""
    return forward_kinematics(humanoid, qpos, data)[0]


def _geom_lowest(m: mujoco.MjModel, d: mujoco.MjData, skip: int) -> float:
    low = np.inf
    for g in range(m.ngeom):
        if g == skip:
            continue
        size = m.geom_size[g]
        z = d.geom_xpos[g, 2]
        axis_z = d.geom_xmat[g].reshape(3, 3)[2]  # world-z row: each local axis's z component
        t = m.geom_type[g]
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            low = min(low, z - size[0])
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            low = min(low, z - abs(axis_z[2]) * size[1] - size[0])
        elif t == mujoco.mjtGeom.mjGEOM_BOX:
            low = min(low, z - float(np.abs(axis_z) @ size))
    return float(low)


def lowest_points(humanoid: Humanoid, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
    """Height of the lowest point of any body geom, per frame (m): what grounding aligns to the floor."""
    m = humanoid.model
    d = mujoco.MjData(m)
    out = np.empty(np.atleast_2d(qpos).shape[0])
    for k, q in enumerate(np.atleast_2d(qpos)):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        out[k] = _geom_lowest(m, d, humanoid.floor_id)
    return out


def foot_corner_positions(humanoid: Humanoid, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
    """(T, 2, 8, 3) world positions of both foot boxes' corners along rows of qpos (foot sliding and
    ground penetration are measured on them)."""
    d = mujoco.MjData(humanoid.model)
    out = np.empty((len(qpos), 2, 8, 3))
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(humanoid.model, d)
        out[k] = humanoid.foot_corners(d)
    return out
