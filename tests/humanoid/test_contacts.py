"""physpose.humanoid.contacts: a noisy estimate's feet held where they touch the floor."""

from __future__ import annotations

import numpy as np
import pytest

from physpose.humanoid.contacts import ContactLock, ContactSettings
from physpose.humanoid.dataset import MotionDataset
from physpose.humanoid.kinematics import foot_corner_positions
from physpose.humanoid.metrics import foot_sliding
from physpose.humanoid.model import Humanoid
from physpose.humanoid.motion import Motion
from physpose.humanoid.retarget import loop


@pytest.fixture(scope="module")
def walk(dataset: MotionDataset) -> Motion:
    h = Humanoid()
    return loop(dataset.motion("deepmimic/humanoid3d_walk", h), h, 4).window(0, 150)


def _noisy_root(walk: Motion, sigma: float, rho: float = 0.8, seed: int = 0) -> np.ndarray:
    """The clip with AR(1) noise on its root's horizontal position (a monocular fit's depth and drift)."""
    rng = np.random.default_rng(seed)
    q = walk.qpos.copy()
    e = np.zeros(3)
    for k in range(len(q)):
        e = rho * e + np.sqrt(1 - rho**2) * sigma * rng.standard_normal(3)
        q[k, :2] += e[:2]
    return q


def _slide(h: Humanoid, q: np.ndarray) -> float:
    """Foot sliding (mm) with contact a few millimetres above the lowest a foot gets (the noisy root also
    moves the feet up and down)."""
    corners = foot_corner_positions(h, q)
    return foot_sliding(corners - [0.0, 0.0, corners[..., 2].min()], contact_height=0.02)


def test_held_feet_stop_sliding_and_the_estimate_keeps_its_joints_and_place(walk: Motion) -> None:
    h = Humanoid()
    noisy = _noisy_root(walk, 0.05)
    lock = ContactLock(h)
    out = np.array([lock(q)[0] for q in noisy])
    np.testing.assert_array_equal(out[:, 3:], noisy[:, 3:])  # orientation and joints untouched
    clean, raw, held = _slide(h, walk.qpos), _slide(h, noisy), _slide(h, out)
    assert held < 0.4 * raw, (clean, raw, held)  # measured 46 -> 13 mm (the clip itself 7)
    # the estimate's root holds the long term: the shift stays bounded (creep), it does not walk away
    assert np.linalg.norm(out[:, :2] - noisy[:, :2], axis=1).max() < 0.3
    # a walk touches the floor with one foot or both on almost every frame
    lock.reset()
    touching = [any(lock.touching) for q in walk.qpos if lock(q) is not None]
    assert np.mean(touching) > 0.8


def test_a_sinking_estimate_is_lifted_onto_the_floor_and_rates_come_with_it(walk: Motion) -> None:
    h = Humanoid()
    sunk = walk.qpos.copy()
    sunk[:, 2] -= 0.02  # feet 2 cm into the floor: still within enter_m, so they are held
    lock = ContactLock(h)
    q_out, v_out = [], []
    for k, q in enumerate(sunk):
        q1, v1 = lock(q, walk.qvel[k], 1 / walk.fps if k else 0.0)
        assert v1 is not None
        q_out.append(q1)
        v_out.append(v1)
    low = foot_corner_positions(h, np.array(q_out[30:]))[..., 2].min(axis=(1, 2))
    assert abs(float(np.median(low))) < 0.005  # the lowest corner back on the floor, within 5 mm
    np.testing.assert_allclose(np.array(v_out)[:, 3:], walk.qvel[:, 3:])  # only the root's linear velocity moves
    with pytest.raises(ValueError, match="enter_m"):
        ContactSettings(enter_m=0.1, leave_m=0.05)
    with pytest.raises(ValueError, match="creep"):
        ContactSettings(creep=1.5)
