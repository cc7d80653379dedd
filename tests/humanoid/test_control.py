"""PD variants, residual root force in the heading frame, meta-PD, and the inverse-dynamics expert."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from physpose.humanoid.control import (
    Action,
    Controller,
    PDMode,
    ResidualBound,
    qfrc_to_residual,
    residual_to_qfrc,
)
from physpose.humanoid.dataset import MotionDataset
from physpose.humanoid.env import Physics
from physpose.humanoid.expert import ExpertSettings, track
from physpose.humanoid.metrics import mean_joint_error_deg
from physpose.humanoid.model import Humanoid
from physpose.humanoid.retarget import loop


def test_residual_heading_frame_round_trip() -> None:
    yaw = np.radians(90)
    quat = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
    qfrc = residual_to_qfrc(quat, np.array([1.0, 0, 0, 0, 0, 2.0]))
    np.testing.assert_allclose(qfrc[:3], [0, 1, 0], atol=1e-12)  # "forward" is world +y when facing +y
    np.testing.assert_allclose(qfrc[3:], [0, 0, 2.0], atol=1e-12)
    w = np.random.default_rng(0).normal(size=6)
    q = np.random.default_rng(1).normal(size=4)
    q /= np.linalg.norm(q)
    np.testing.assert_allclose(qfrc_to_residual(q, residual_to_qfrc(q, w)), w, atol=1e-12)


def test_residual_force_holds_the_weight() -> None:
    """A humanoid with no floor falls; one body weight up through an unbounded residual keeps it in the air,
    and the default bound lets through only its share (0.4 BW: the fall is 0.6 g)."""
    g = 0.5 * 9.81 * 0.5**2
    for lift, bound, expect in ((0.0, None, -g), (1.0, ResidualBound.none(), 0.0), (1.0, None, -0.6 * g)):
        h = Humanoid(scene=False)
        c = Controller(h) if bound is None else Controller(h, bound=bound)
        q0 = h.model.qpos0.copy()
        h.reset(q0)
        mujoco.mj_comPos(h.model, h.data)
        com0 = h.data.subtree_com[1, 2]
        for _ in range(15):
            c.step(Action(targets=h.joint_qpos(q0), residual=np.array([0, 0, lift * h.weight, 0, 0, 0])))
        assert h.data.subtree_com[1, 2] - com0 == pytest.approx(expect, abs=0.01)


@pytest.mark.parametrize("mode", [PDMode.POSITION, PDMode.STABLE])
def test_pd_variants_hold_a_pose_and_meta_pd_scales_the_gains(mode: PDMode) -> None:
    h = Humanoid()
    c = Controller(h, mode)
    q0 = h.model.qpos0.copy()
    target = h.joint_qpos(q0).copy()
    elbow = list(h.hinge_names).index("right_elbow")
    target[elbow] = -1.0
    h.reset(q0)
    for _ in range(20):
        c.step(Action(targets=target))
    stiff = h.joint_qpos(h.data.qpos)[elbow]
    assert abs(stiff - (-1.0)) < 0.1
    h.reset(q0)
    soft = Action(targets=target, kp_scale=np.full(15, 0.02), kd_scale=np.full(15, 0.02))
    c.step(soft)
    after_soft = h.joint_qpos(h.data.qpos)[elbow]
    h.reset(q0)
    c.step(Action(targets=target))
    after_stiff = h.joint_qpos(h.data.qpos)[elbow]
    assert abs(after_soft) < 0.5 * abs(after_stiff)  # weaker gains move the elbow less in one step
    np.testing.assert_allclose(h.model.actuator_gainprm[:, 0], h.kp if mode is PDMode.POSITION else 0.0)


def test_explicit_pd_at_these_gains_is_unstable() -> None:
    """Why implicit damping: kd dt / I exceeds 2 at the feet and hands, so explicit PD blows up."""
    h = Humanoid()
    c = Controller(h, PDMode.EXPLICIT)
    q0 = h.model.qpos0.copy()
    h.reset(q0)
    for _ in range(30):
        c.step(Action(targets=h.joint_qpos(q0)))
    assert np.abs(h.joint_qpos(h.data.qpos) - h.joint_qpos(q0)).max() > 0.3


def test_expert_tracks_walking_without_falling(dataset: MotionDataset) -> None:
    h = Humanoid()
    walk = loop(dataset.motion("deepmimic/humanoid3d_walk", h), h, 3).window(0, 90)
    r = track(Physics(h), walk)
    assert r.falls == 0 and not r.failing.any()
    assert mean_joint_error_deg(h.joint_qpos(r.qpos), h.joint_qpos(r.ref_qpos)) < 1.5
    # the anchor follows the body: the reference stays within its leash of the root
    assert np.linalg.norm(r.qpos[:, :2] - r.ref_qpos[:, :2], axis=1).max() < 0.16
    force = np.linalg.norm(r.residuals[:, :3], axis=1) / h.weight
    assert force.mean() < 0.2  # the ground carries the weight
    # without the residual the same targets do not track as well
    h2 = Humanoid()
    c = Controller(h2, bound=ResidualBound.none())
    h2.reset(walk.qpos[0], walk.qvel[0])
    for k in range(89):
        c.step(Action(targets=r.targets[k]))
    assert np.linalg.norm(h2.data.qpos[:3] - r.ref_qpos[-1, :3]) > np.linalg.norm(r.qpos[-1, :3] - r.ref_qpos[-1, :3])


def test_priced_out_the_residual_leaves_a_walk_the_expert_cannot_balance(dataset: MotionDataset) -> None:
    """The frontier of models/humanoid/README.md ("What the controller alone can balance"): at residual cost 30
    the expert asks for almost no help, and the humanoid falls within 10 s of the same walk it follows at 1."""
    h = Humanoid()
    walk = loop(dataset.motion("deepmimic/humanoid3d_walk", h), h, 9).window(0, 300)
    cheap = track(Physics(h), walk)
    h2 = Humanoid()
    dear = track(Physics(h2), walk, settings=ExpertSettings(residual_cost=30.0))
    force = [np.linalg.norm(r.residuals[:, :3], axis=1).mean() / h.weight for r in (cheap, dear)]
    assert cheap.falls == 0 and force[0] > 0.05
    assert force[1] < 0.01 and dear.falls >= 1 and set(dear.reset_causes) == {"head"}


def test_the_residual_never_exceeds_its_bound(dataset: MotionDataset) -> None:
    """Even where a clip needs far more (a jog, with flight phases), the applied wrench stays on the bound."""
    bound = ResidualBound(0.2, 40.0)
    physics = Physics(bound=bound)
    h = physics.humanoid
    jog = loop(dataset.motion("deepmimic/humanoid3d_jog", h), h, 4).window(0, 60)
    r = track(physics, jog)
    force = np.linalg.norm(r.residuals[:, :3], axis=1)
    torque = np.linalg.norm(r.residuals[:, 3:], axis=1)
    assert force.max() <= 0.2 * h.weight + 1e-6 and torque.max() <= 40.0 + 1e-6
    needed = np.linalg.norm(r.needed[:, :3], axis=1) / h.weight
    assert needed.max() > 0.2 and r.saturated.any()  # it asked for more, and was cut
    assert np.array_equal(r.saturated, (needed > 0.2 * 1.001) | (np.linalg.norm(r.needed[:, 3:], axis=1) > 40.04))


def test_controller_clips_and_reports() -> None:
    h = Humanoid()
    c = Controller(h, bound=ResidualBound(0.1, 10.0))
    h.reset(h.model.qpos0)
    report = c.step(Action(targets=h.joint_qpos(h.model.qpos0), residual=np.array([0, 0, 5 * h.weight, 0, 0, 300.0])))
    assert report.saturated and not report.unstable
    np.testing.assert_allclose(report.residual, [0, 0, 0.1 * h.weight, 0, 0, 10.0])
    bound = ResidualBound(0.1, 10.0)
    clipped, cut = bound.clip(np.array([0.05 * h.weight, 0, 0, 3.0, 4.0, 0]), h.weight)
    assert not cut and np.allclose(clipped, [0.05 * h.weight, 0, 0, 3.0, 4.0, 0])
    np.testing.assert_allclose(bound.normalized(clipped, h.weight), [0.5, 0, 0, 0.3, 0.4, 0])
