"""Heading-frame features and EgoPose rewards: invariance, hand-computed values, the normalizer."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from physpose.humanoid.dataset import MotionDataset
from physpose.humanoid.features import state_features
from physpose.humanoid.model import Humanoid
from physpose.humanoid.rewards import egopose_reward


def _turn(qpos: np.ndarray, qvel: np.ndarray, yaw: float, shift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rz = Rotation.from_euler("z", yaw)
    q, v = qpos.copy(), qvel.copy()
    q[:3] = rz.apply(qpos[:3]) + shift
    q[3:7] = (rz * Rotation.from_quat(qpos[3:7][[1, 2, 3, 0]])).as_quat()[[3, 0, 1, 2]]
    v[:3] = rz.apply(qvel[:3])  # angular velocity is in the body frame: unchanged
    return q, v


def test_features_do_not_depend_on_heading_or_place(dataset: MotionDataset) -> None:
    h = Humanoid()
    mo = dataset.motion("walker/turn_left0", h)
    q, v = mo.qpos[10], mo.qvel[10]
    f = state_features(h, q, v)
    assert f.shape == (67,)
    q2, v2 = _turn(q, v, 1.3, np.array([2.0, -1.0, 0.0]))
    np.testing.assert_allclose(state_features(h, q2, v2), f, atol=1e-9)
    r = egopose_reward(h, q2, v2, q, v)
    assert r.pose == pytest.approx(1.0) and r.end_effector == pytest.approx(1.0) and r.total == pytest.approx(1.0)


def test_reward_terms_hand_computed(dataset: MotionDataset) -> None:
    h = Humanoid()
    mo = dataset.motion("deepmimic/humanoid3d_walk", h)
    q, v = mo.qpos[5], mo.qvel[5]
    up = q.copy()
    up[2] += 0.1  # 10 cm higher: r_p = exp(-300 * 0.01), nothing else changes
    fast = v.copy()
    fast[0] += 0.5  # 0.5 m/s faster: r_v = exp(-0.25)
    r = egopose_reward(h, up, fast, q, v)
    assert r.root_pose == pytest.approx(np.exp(-3.0))
    assert r.root_velocity == pytest.approx(np.exp(-0.25))
    assert r.pose == pytest.approx(1.0) and r.end_effector == pytest.approx(1.0)
    assert r.total == pytest.approx(0.5 + 0.3 + 0.1 * np.exp(-3.0) + 0.1 * np.exp(-0.25))
    bent = q.copy()
    bent[h.actuator_qpos[list(h.hinge_names).index("right_elbow")]] -= 0.3  # one joint off by 0.3 rad
    assert egopose_reward(h, bent, v, q, v).pose == pytest.approx(np.exp(-2.0 * 0.09))


def test_rows_of_states_give_each_rows_features() -> None:
    """The batched features (the trainer's observations) are the one-state features of each row, and the
    quaternion helpers on rows equal MuJoCo's on one."""
    from physpose.humanoid import quat
    from physpose.humanoid.features import state_features_rows
    from physpose.simpoe.features import control_features, control_features_rows

    h = Humanoid()
    rng = np.random.default_rng(4)
    n = 12
    q = np.tile(h.model.qpos0, (n, 1))
    q[:, :3] += rng.normal(size=(n, 3))
    r = rng.normal(size=(n, 4))
    q[:, 3:7] = r / np.linalg.norm(r, axis=1, keepdims=True)
    q[:, 7:] += rng.normal(0.0, 0.3, (n, h.nq - 7))
    v = rng.normal(size=(n, h.nv))
    tq, tv = q[::-1].copy(), v[::-1].copy()
    rows = control_features_rows(h, q, v, tq, tv)
    assert rows.shape == (n, 168)
    for i in range(n):
        np.testing.assert_allclose(rows[i], control_features(h, q[i], v[i], tq[i], tv[i]), atol=1e-12)
        np.testing.assert_allclose(state_features_rows(h, q, v)[i], state_features(h, q[i], v[i]), atol=1e-12)
        np.testing.assert_allclose(quat.mats(q[:, 3:7])[i], quat.mat(q[i, 3:7]), atol=1e-12)
        np.testing.assert_allclose(quat.mul_rows(q[:, 3:7], tq[:, 3:7])[i], quat.mul(q[i, 3:7], tq[i, 3:7]), atol=1e-12)
        np.testing.assert_allclose(quat.de_heading_rows(q[:, 3:7])[i], quat.de_heading(q[i, 3:7]), atol=1e-12)
        np.testing.assert_allclose(quat.heading_rotations(q[:, 3:7])[i], quat.heading_rotation(q[i, 3:7]), atol=1e-12)
    # a state turned about world z and moved on the floor has the same features (the heading frame)
    turn = quat.yaw_quat(0.7)
    q2, v2 = q[0].copy(), v[0].copy()
    q2[:2] += [3.0, -2.0]
    q2[3:7] = quat.mul(turn, q2[3:7])
    v2[:3] = quat.rotate_z(0.7) @ v2[:3]
    np.testing.assert_allclose(state_features(h, q2, v2), state_features(h, q[0], v[0]), atol=1e-12)


def test_rows_of_states_give_each_rows_reward() -> None:
    """The batched reward terms (the trainer's) are the one-state terms of each row."""
    import mujoco

    from physpose.humanoid.rewards import (
        heading_frame_terms,
        heading_frame_terms_rows,
        reward_from_terms,
        rewards_from_term_rows,
    )

    h = Humanoid()
    m, d = h.model, mujoco.MjData(h.model)
    rng = np.random.default_rng(8)
    n = 6
    q = np.tile(m.qpos0, (n, 1))
    q[:, 7:] += rng.normal(0.0, 0.3, (n, h.nq - 7))
    r = rng.normal(size=(n, 4))
    q[:, 3:7] = r / np.linalg.norm(r, axis=1, keepdims=True)
    v = rng.normal(size=(n, h.nv))
    xquat, xpos, one = np.empty((n, m.nbody, 4)), np.empty((n, m.nbody, 3)), []
    for i in range(n):
        d.qpos[:] = q[i]
        mujoco.mj_kinematics(m, d)
        xquat[i], xpos[i] = d.xquat, d.xpos
        one.append(heading_frame_terms(h, d, q[i], v[i]))
    rows = heading_frame_terms_rows(h, xquat, xpos, q, v)
    ref = heading_frame_terms_rows(h, xquat[::-1], xpos[::-1], q[::-1], v[::-1])
    totals = rewards_from_term_rows(rows, ref)[-1]
    for i in range(n):
        for a, b in zip(one[i], (x[i] for x in rows), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-12)
        want = reward_from_terms(one[i], one[n - 1 - i]).total
        assert totals[i] == pytest.approx(want, abs=1e-12) and 0 < want <= 1
