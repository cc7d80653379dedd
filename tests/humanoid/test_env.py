"""The environment interface: Physics / Task / Environment, the anchored reference, failure causes."""

from __future__ import annotations

import numpy as np
import pytest

from physpose.humanoid.control import Action
from physpose.humanoid.dataset import MotionDataset
from physpose.humanoid.env import Environment, Physics
from physpose.humanoid.expert import Expert, failing_frames, track
from physpose.humanoid.motion import Motion
from physpose.humanoid.quat import yaw
from physpose.humanoid.reference import Reference
from physpose.humanoid.retarget import loop
from physpose.humanoid.tasks import FreeTask, TrackingTask


@pytest.fixture(scope="module")
def walk(dataset: MotionDataset) -> Motion:
    physics = Physics()
    return loop(dataset.motion("deepmimic/humanoid3d_walk", physics.humanoid), physics.humanoid, 4).window(0, 100)


def test_the_expert_through_the_environment_earns_the_reward(walk: Motion) -> None:
    physics = Physics()
    ref = Reference(walk, physics.humanoid)
    task = TrackingTask(ref, horizon=60)
    env = Environment(physics, task, np.random.default_rng(0))
    ts = env.reset()
    assert ts.observation.shape == (67,) and not ts.last
    expert = Expert(physics, ref)
    rewards = []
    while not ts.last:
        ts = env.step(expert.act(task.frame).action)
        rewards.append(ts.reward)
    assert len(rewards) == 60 and ts.failure is None
    assert np.mean(rewards) > 0.8  # EgoPose reward (max 1) + 0.1 x residual reward (max 1)
    assert set(ts.info) == {"pose", "end_effector", "root_pose", "root_velocity", "residual"}


def test_a_humanoid_pushed_over_fails_on_the_head_rule(walk: Motion) -> None:
    physics = Physics()
    ref = Reference(walk, physics.humanoid)
    task = TrackingTask(ref)
    env = Environment(physics, task, np.random.default_rng(0))
    env.reset()
    qvel = physics.qvel.copy()
    qvel[1] += 4.0  # a hard shove sideways
    physics.reset(physics.qpos.copy(), qvel)
    limp = Action(targets=physics.humanoid.joint_qpos(physics.qpos))
    causes = []
    for _ in range(60):
        ts = env.step(limp)
        if ts.failure:
            causes.append(ts.failure)
            break
    assert causes == ["head"]


def test_the_anchor_follows_the_body_and_places_the_clip_on_it(walk: Motion) -> None:
    physics = Physics()
    ref = Reference(walk, physics.humanoid, leash_m=0.1, leash_deg=5.0)
    body = walk.qpos[10].copy()
    body[:2] += [0.5, 0.0]  # half a metre off the clip's path
    ref.follow(10, body)
    assert np.linalg.norm(ref.qpos(10)[:2] - body[:2]) == pytest.approx(0.1)
    turned = body.copy()
    turned[3:7] = np.array([np.cos(0.5), 0, 0, np.sin(0.5)])  # heading 1 rad
    ref.place(10, turned)
    np.testing.assert_allclose(ref.qpos(10)[:2], turned[:2], atol=1e-12)
    assert float(yaw(ref.qpos(10)[3:7])) == pytest.approx(1.0)
    # the anchored clip keeps its shape: distances between frames and joint angles are unchanged
    step = np.linalg.norm(walk.qpos[11, :2] - walk.qpos[10, :2])
    assert np.linalg.norm(ref.qpos(11)[:2] - ref.qpos(10)[:2]) == pytest.approx(step)
    np.testing.assert_allclose(ref.qpos(11)[7:], walk.qpos[11, 7:])


def test_physics_copies_are_independent_worlds(walk: Motion) -> None:
    a = Physics()
    a.reset(walk.qpos[0], walk.qvel[0])
    b = a.copy()
    np.testing.assert_allclose(b.qpos, a.qpos)
    meta = Action(targets=a.humanoid.joint_qpos(a.qpos), kp_scale=np.full(15, 0.5), kd_scale=np.full(15, 2.0))
    b.step(meta)
    assert not np.allclose(b.qpos, a.qpos)
    assert b.model is not a.model  # meta-PD edits gains in the copy's own model
    np.testing.assert_allclose(a.model.actuator_gainprm[:, 0], a.humanoid.kp)


def test_free_task_fails_only_on_instability_or_the_naive_height() -> None:
    physics = Physics()
    env = Environment(physics, FreeTask(min_head_height=2.0))
    env.reset()
    ts = env.step(Action(targets=physics.humanoid.joint_qpos(physics.qpos)))
    assert ts.failure == "low_head"  # the head of a standing 1.61 m humanoid is below 2 m
    env = Environment(physics, FreeTask())
    assert env.step(Action(targets=physics.humanoid.joint_qpos(physics.qpos))).failure is None


def test_failing_frames_mark_the_stretch_before_each_reset() -> None:
    n = 12
    saturated = np.zeros(n - 1, bool)
    healthy = np.ones(n, bool)
    healthy[6:9] = False  # tracking lost from frame 6 on
    flags = failing_frames(n, [9], saturated, healthy)
    assert np.flatnonzero(flags).tolist() == [6, 7, 8]
    assert failing_frames(n, [], saturated, healthy).sum() == 0


def test_track_reports_causes_and_resets_in_place(dataset: MotionDataset) -> None:
    physics = Physics()
    h = physics.humanoid
    jog = loop(dataset.motion("deepmimic/humanoid3d_jog", h), h, 8).window(0, 150)
    r = track(physics, jog)
    assert r.falls > 0 and set(r.reset_causes) <= {"head", "unstable"}
    assert len(r.reset_causes) == len(r.reset_frames) == len(r.jumps_m)
    assert all(0 < j < 2.0 for j in r.jumps_m)  # each reset is a teleport of some distance
    for k in r.reset_frames:  # the reset puts the body on the anchored reference, where it was
        np.testing.assert_allclose(r.qpos[k, :2], r.ref_qpos[k, :2], atol=0.16)
        assert r.failing[k - 1]
