"""BatchPhysics: a batch stepped by mujoco.rollout equals Physics.step row by row (servo targets and the
bounded residual held over the substeps), on one thread and on two; a diverging row is flagged and keeps its
state; the bound's cuts are reported."""

from __future__ import annotations

import numpy as np
import pytest

from physpose.humanoid.batch import BatchPhysics
from physpose.humanoid.control import Action, ResidualBound
from physpose.humanoid.env import Physics
from physpose.humanoid.expert import track
from physpose.sim.generate import load_motion


@pytest.fixture(scope="module")
def walk() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ph = Physics()
    mo = load_motion("deepmimic/humanoid3d_walk", ph.humanoid, 1.0 / ph.humanoid.control_dt)
    r = track(ph, mo.window(0, 12))
    return r.qpos[:8], r.qvel[:8], r.targets[:8]


@pytest.mark.parametrize("threads", [1, 2])
def test_a_batch_step_equals_physics_step_row_by_row(walk: tuple[np.ndarray, ...], threads: int) -> None:
    qpos, qvel, targets = walk
    rng = np.random.default_rng(0)
    residual = np.zeros((len(qpos), 6))
    residual[:, 2] = rng.uniform(0, 150, len(qpos))  # N up, within the bound
    residual[:, 5] = rng.uniform(-20, 20, len(qpos))
    residual[3, :3] = [0.0, 0.0, 1e4]  # far above 0.4 BW: cut
    batch = BatchPhysics(threads=threads)
    try:
        states = batch.states(qpos, qvel)
        for _ in range(2):  # two control steps: the warm start carries over as in one MjData
            out = batch.step(states, targets, residual)
            states = out.states
    finally:
        batch.close()
    assert list(out.saturated) == [i == 3 for i in range(len(qpos))] and not out.unstable.any()
    for i in range(len(qpos)):
        ph = Physics()
        ph.reset(qpos[i], qvel[i])
        for _ in range(2):
            rep = ph.step(Action(targets=targets[i], residual=residual[i]))
        np.testing.assert_allclose(out.residual[i], rep.residual, atol=1e-9)
        np.testing.assert_allclose(batch.qpos(states[i]), ph.qpos, atol=1e-8)
        np.testing.assert_allclose(batch.qvel(states[i]), ph.qvel, atol=1e-6)
    assert np.linalg.norm(out.residual[3, :3]) == pytest.approx(0.4 * Physics().humanoid.weight)


def test_a_diverging_row_is_flagged_and_keeps_its_state(walk: tuple[np.ndarray, ...]) -> None:
    qpos, qvel, targets = walk
    batch = BatchPhysics(bound=ResidualBound.none())
    states = batch.states(qpos[:3], qvel[:3])
    wrench = np.zeros((3, 6))
    wrench[1, :3] = np.nan
    out = batch.step(states, targets[:3], wrench)
    assert list(out.unstable) == [False, True, False]
    np.testing.assert_array_equal(out.states[1], states[1])
    assert np.isfinite(out.states).all()
