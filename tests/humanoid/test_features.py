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
