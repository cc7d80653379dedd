"""The learned tracker's trainer: its batched environment (rewards, falls, truncation), GAE across falls and
cuts, and a quick run in two sittings (stopped after 3 iterations, resumed) that exports an ONNX policy equal
to the trained network."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="training needs the [train] extra")

from physpose.errors import CheckpointError  # noqa: E402
from physpose.humanoid.model import Humanoid  # noqa: E402
from physpose.policies.onnx import OnnxNet  # noqa: E402
from physpose.policies.tracker import TrackerCard  # noqa: E402
from physpose.training.tracker import _gae, clips, main, simulated  # noqa: E402
from physpose.training.tracker_config import TrackerArgs  # noqa: E402
from physpose.training.tracker_env import EnvSettings, TrackingBatch  # noqa: E402


def test_gae_stops_at_falls_and_bootstraps_cut_episodes() -> None:
    r = np.ones((3, 2))
    v = np.zeros((3, 2))
    term = np.array([[False, False], [True, False], [False, False]])
    trunc = np.array([[False, False], [False, True], [False, False]])
    boot = np.array([[0.0, 0.0], [0.0, 10.0], [0.0, 0.0]])
    adv, ret = _gae(r, v, term, trunc, boot, np.array([5.0, 5.0]), 0.5, 1.0)
    # column 0 falls at t=1: t=0 sees 1 + 0.5 * 1, t=1 just 1; t=2 (a new episode) 1 + 0.5 * 5
    np.testing.assert_allclose(adv[:, 0], [1.5, 1.0, 3.5])
    # column 1 is cut at t=1: its future there is the bootstrap value 10
    np.testing.assert_allclose(adv[:, 1], [1.0 + 0.5 * 6.0, 6.0, 3.5])
    np.testing.assert_allclose(ret, adv + v)


def test_the_environment_rewards_tracking_ends_falls_and_cuts_episodes() -> None:
    h = Humanoid()
    walk = [m for m in clips(TrackerArgs(clip_types="walk"), "train", h) if "humanoid3d_walk" in m.name][:1]
    env = TrackingBatch(h, walk, EnvSettings(envs=4, horizon=20, init_noise=0.0), np.random.default_rng(0))
    try:
        obs = env.observe()
        assert obs.shape[0] == 4 and np.isfinite(obs).all()
        ends, falls, rewards = 0, 0, []
        for _ in range(45):
            r = env.step(np.zeros((4, h.model.nu)))  # PD toward the reference, nothing learned
            rewards.append(r.reward[~r.terminated])
            falls += int(r.terminated.sum())
            ends += int(r.truncated.sum())
            if r.truncated.any():
                assert np.isfinite(r.final_obs[r.truncated]).all() and r.final_obs.shape[1] == obs.shape[1]
        assert 0.3 < float(np.mean(np.concatenate(rewards))) < 1.3 + 1e-9  # alive 0.3 + a reward in [0, 1]
        assert ends + falls >= 4  # every humanoid's 20-step episode ended at least once, cut or fallen
        # a shove the servos cannot absorb: every humanoid falls, and is put back on a reference
        for _ in range(40):
            r = env.step(np.full((4, h.model.nu), 8.0))
            falls += int(r.terminated.sum())
        assert falls >= 4 and (env.steps < 40).all()
    finally:
        env.close()


def test_the_expert_base_plans_the_targets_and_a_small_bounded_residual() -> None:
    h = Humanoid()
    walk = [m for m in clips(TrackerArgs(clip_types="walk"), "train", h) if "humanoid3d_walk" in m.name][:1]
    s = EnvSettings(envs=3, horizon=30, init_noise=0.0, base="expert", expert_cost=30.0, bound_bw=0.05)
    env = TrackingBatch(h, walk, s, np.random.default_rng(1))
    try:
        force, falls = [], 0
        for _ in range(30):
            r = env.step(np.zeros((3, h.model.nu)))
            force.append(r.force_bw)
            falls += int(r.terminated.sum())
        f = np.concatenate(force)
        assert f.max() <= 0.05 + 1e-9 and f.mean() > 0  # the expert's help, within the bound
        assert falls <= 3  # 1 s of a walk from reference states: the expert mostly holds on
    finally:
        env.close()
    pooled = TrackingBatch(h, walk, replace(s, expert_workers=2), np.random.default_rng(1))
    serial = TrackingBatch(h, walk, s, np.random.default_rng(1))
    try:  # the same rows planned in two worker processes and here: the same plan
        for a, b in zip(pooled._base(), serial._base(), strict=True):
            np.testing.assert_array_equal(a, b)
    finally:
        pooled.close()
        serial.close()
    with pytest.raises(ValueError, match="base must be"):
        TrackingBatch(h, walk, EnvSettings(envs=1, base="nope"), np.random.default_rng(0))


def test_the_reference_can_be_seen_through_correlated_noise() -> None:
    h = Humanoid()
    walk = [m for m in clips(TrackerArgs(clip_types="walk"), "train", h) if "humanoid3d_walk" in m.name][:1]
    s = EnvSettings(envs=16, horizon=100, ref_noise_rad=0.1, ref_noise_m=0.05, ref_noise_rho=0.9)
    env = TrackingBatch(h, walk, s, np.random.default_rng(2))
    clean = TrackingBatch(h, walk, replace(s, ref_noise_rad=0.0, ref_noise_m=0.0), np.random.default_rng(2))
    try:
        hq = h.actuator_qpos
        seen = []
        for _ in range(12):
            seen.append([env.goal(i)[0][hq] - env.refs[i].qpos(int(env.frame[i]) + 1)[hq] for i in range(16)])
            env.step(np.zeros((16, h.model.nu)))
        err = np.asarray(seen)  # (steps, rows, joints)
        rms = np.sqrt((err**2).mean(axis=(0, 2)))
        assert 0.0 < rms.max() <= 0.2 and rms.min() < rms.max() / 2  # sizes drawn per episode, up to 0.1 rad
        corr = np.corrcoef(err[:-1].ravel(), err[1:].ravel())[0, 1]
        assert 0.8 < corr < 0.97  # rho 0.9 from one step to the next
        q, _ = clean.goal(0)
        np.testing.assert_array_equal(q, clean.refs[0].qpos(int(clean.frame[0]) + 1))  # no noise: the frame
    finally:
        env.close()
        clean.close()
    # the velocity as the estimator differences and smooths the noisy fits
    fast = TrackingBatch(h, walk, replace(s, envs=2, ref_noise_velocity=True), np.random.default_rng(3))
    try:
        w, dt = 0.7, h.control_dt
        smoothed = np.zeros((2, h.nv))
        for _ in range(10):
            before = fast.noise.copy()
            fast.step(np.zeros((2, h.model.nu)))
            smoothed = w * smoothed + (1 - w) * (fast.noise - before) / dt
        for i in range(2):
            _, v = fast.goal(i)
            clean_v = fast.refs[i].qvel(int(fast.frame[i]) + 1)
            np.testing.assert_allclose(v - clean_v, smoothed[i], atol=1e-9)
        assert np.abs(smoothed).max() > 0.05  # rad/s: the jitter a differenced noisy fit has
    finally:
        fast.close()


def test_simulated_references_are_the_generators_ground_truth_bodies() -> None:
    """--simulated: each clip also as physpose.sim.generate's physics pass moves it (the expert at the 0.4 BW
    bound), so the tracker learns on references held up by a residual, as the estimator's are."""
    from physpose.humanoid.expert import track

    h = Humanoid()
    clip = clips(TrackerArgs(clip_types="turn_left"), "val", h)[0].window(0, 90)
    sim = simulated(clip)
    assert sim.name.endswith("(simulated)") and sim.qpos.shape == clip.qpos.shape and sim.fps == clip.fps
    np.testing.assert_allclose(sim.qpos, track(None, clip).qpos)  # the generator's body, frame for frame
    assert 0.001 < np.abs(sim.qpos[:, 7:] - clip.qpos[:, 7:]).mean() < 0.2  # near the clip, not the clip
    both = clips(TrackerArgs(clip_types="turn_left", simulated=True), "val", h)
    assert len(both) == 2 * len(clips(TrackerArgs(clip_types="turn_left"), "val", h))


def test_a_quick_run_in_two_sittings_exports_the_policy(tmp_path: Path) -> None:
    out = tmp_path / "tracker"
    main(TrackerArgs(quick=True, out=str(out), stop_after_steps=3, threads=1, clip_types="walk,turn_left"))
    ck = out / "tracker.ckpt"
    assert ck.is_file() and ck.with_suffix(".png").is_file() and not (out / "tracker.onnx").exists()
    first_saved = torch.load(ck, weights_only=True)
    first, first_norm = first_saved["state"], first_saved["norm"]
    assert first["iteration"] == 3 and first["samples"] == 3 * 8 * 16
    saved = torch.load(ck, weights_only=True)  # as written before the noise arguments existed
    for key in ("ref_noise_m", "ref_noise_rad", "ref_noise_rho"):
        del saved["run"][key]
    torch.save(saved, ck)
    with pytest.raises(CheckpointError, match=r"other arguments \(std\)"):
        main(TrackerArgs(quick=True, out=str(out), resume=True, std=0.5, threads=1, clip_types="walk,turn_left"))
    # a sitting's kept policy exported without training on (to measure it before the run is over)
    main(
        TrackerArgs(
            quick=True,
            out=str(tmp_path / "kept"),
            checkpoint=str(ck),
            resume=True,
            export=True,
            threads=1,
            clip_types="walk,turn_left",
        )
    )
    assert TrackerCard.from_file(tmp_path / "kept").metrics["iteration"] == 2
    assert torch.load(ck, weights_only=True)["state"]["iteration"] == 3  # the checkpoint itself untouched
    with pytest.raises(ValueError, match="give --resume"):
        main(TrackerArgs(quick=True, out=str(tmp_path / "kept2"), export=True, threads=1))
    # a new stage from this run: its networks and observation statistics, a count of its own
    stage = tmp_path / "stage2"
    main(TrackerArgs(quick=True, out=str(stage), stop_after_steps=2, threads=1, init_from=str(ck), ref_noise_rad=0.05))
    second = torch.load(stage / "tracker.ckpt", weights_only=True)
    assert second["state"]["samples"] == 2 * 8 * 16 and second["norm"]["count"] > first_norm["count"]
    v = second["state"]["val"][-1]  # a run with reference noise is validated clean and through the noise
    assert v["iteration"] == 2 and v["noisy_falls_per_min"] >= 0 and v["noisy_joint_error_deg"] > 0
    assert second["state"]["best"]["iteration"] == 2
    elsewhere = tmp_path / "unmade"  # a sitting checkpointed elsewhere makes no model folder
    main(TrackerArgs(quick=True, out=str(elsewhere), checkpoint=str(tmp_path / "ck" / "t.ckpt"), stop_after_steps=1))
    assert (tmp_path / "ck" / "t.ckpt").is_file() and not elsewhere.exists()
    with pytest.raises(CheckpointError, match="not a tracker of this shape"):
        main(TrackerArgs(quick=True, out=str(stage / "x"), stop_after_steps=1, threads=1, init_from=str(ck), hidden=8))
    main(TrackerArgs(quick=True, out=str(out), resume=True, minutes=1e-6, threads=1, clip_types="walk,turn_left"))
    summary = json.loads((out / "training.json").read_text())
    assert summary["iterations"] == 3 and summary["control_steps"] == 384  # resumed, then the budget was over
    assert summary["kept"]["iteration"] == 2 and summary["onnx_error"]["tracker"] < 1e-4
    assert (out / "curves.png").stat().st_size > 1000
    net = OnnxNet(out / "tracker.onnx")
    dim = int(net.session.get_inputs()[0].shape[1])
    x = np.zeros((2, dim), np.float32)
    assert net.run(feature=x)["action"].shape == (2, Humanoid().model.nu)
    # its card reads back (hash checked), and `motion track --tracker` follows a clip with it
    card = TrackerCard.from_file(out)
    assert card.base == "reference" and card.feature_size == dim and card.training["control_steps"] == 384
    from physpose.cli.main import main as cli

    assert cli(["motion", "track", "walker/0walk_forward", "--seconds", "1", "--tracker", str(out)]) == 0
    # the same network on the expert base: the expert plans, its residual is held to the card's bound
    expert_card = replace(card, base="expert", bound_bw=0.05, bound_nm=10.0, expert_cost=30.0)
    expert_card.save(out)
    from physpose.humanoid.control import ResidualBound
    from physpose.humanoid.env import Physics
    from physpose.humanoid.expert import ExpertSettings, track
    from physpose.policies.tracker import TrackerPolicy

    policy = TrackerPolicy(out)
    h = Humanoid()
    walk = next(m for m in clips(TrackerArgs(clip_types="walk"), "train", h) if "humanoid3d_walk" in m.name)
    r = track(
        Physics(h, bound=ResidualBound(0.05, 10.0)),
        walk.window(0, 20),
        settings=ExpertSettings(residual_cost=30.0),
        policy=policy,
    )
    force = np.linalg.norm(r.residuals[:, :3], axis=1) / h.weight
    assert 0 < force.max() <= 0.05 + 1e-9
    (out / "tracker.onnx").write_bytes(b"not a network")
    assert cli(["motion", "track", "walker/0walk_forward", "--seconds", "1", "--tracker", str(out)]) == 2


def test_the_root_reward_asks_a_drifting_body_back() -> None:
    """--root-weight: a reward for the root on the reference's, which the heading-frame imitation reward is
    blind to; the same steps earn more with the body on its reference than 10 cm off it."""
    h = Humanoid()
    walk = [m for m in clips(TrackerArgs(clip_types="walk"), "train", h) if "humanoid3d_walk" in m.name][:1]

    def first_reward(weight: float, shift: float) -> float:
        s = EnvSettings(envs=1, horizon=20, init_noise=0.0, random_start=False, root_weight=weight)
        env = TrackingBatch(h, walk, s, np.random.default_rng(0))
        try:
            env.refs[0].anchor.offset = env.refs[0].anchor.offset + np.array([shift, 0.0])  # the reference moved
            return float(env.step(np.zeros((1, h.model.nu))).reward[0])
        finally:
            env.close()

    plain, on, off = first_reward(0.0, 0.0), first_reward(1.0, 0.0), first_reward(1.0, 0.1)
    assert on - plain == pytest.approx(1.0, abs=0.05)  # on its reference: the whole weight
    assert off - first_reward(0.0, 0.1) == pytest.approx(np.exp(-50 * 0.1**2), abs=0.05)  # 10 cm off: 0.61


def test_mirrored_references_add_the_right_turns_the_library_lacks() -> None:
    """--mirror: each clip without a mirror in the library also as its mirror image (a left turn turns right)."""
    from physpose.humanoid import quat

    h = Humanoid()
    plain = clips(TrackerArgs(clip_types="turn_left"), "val", h)
    both = clips(TrackerArgs(clip_types="turn_left", mirror=True), "val", h)
    assert len(both) == 2 * len(plain) and both[len(plain)].name == f"{plain[0].name}_mirror"
    heading = [np.unwrap([quat.yaw(q[3:7]) for q in mo.qpos]) for mo in (plain[0], both[len(plain)])]
    turned = [float(y[-1] - y[0]) for y in heading]
    assert turned[0] > 1.0 and turned[1] == pytest.approx(-turned[0], abs=0.05)  # radians: the other way
    walks = clips(TrackerArgs(clip_types="walk"), "train", h)
    names = {mo.name for mo in walks}
    mirrored = clips(TrackerArgs(clip_types="walk", mirror=True), "train", h)
    # a clip the library mirrors already is not mirrored again, nor is its mirror
    assert {mo.name for mo in mirrored} - names == {
        f"{n}_mirror" for n in names if not n.endswith("_mirror") and f"{n}_mirror" not in names
    }


def test_the_expert_bases_root_gains_go_from_the_arguments_to_the_planner_and_the_card(tmp_path: Path) -> None:
    """--yaw-omega / --xy-omega: the expert base's heading and place gains, in the planners (here and in the
    workers) and on the card, which the run-time policy builds its expert from; a card from before has the
    gains it was trained with."""
    from physpose.policies.tracker import TrackerPolicy
    from physpose.training.tracker import env_settings

    s = env_settings(TrackerArgs(base="expert", yaw_omega=20.0, xy_omega=4.0, envs=2))
    assert (s.yaw_omega, s.xy_omega) == (20.0, 4.0)
    h = Humanoid()
    turn = clips(TrackerArgs(clip_types="turn_left"), "val", h)[:1]
    stiff = TrackingBatch(h, turn, replace(s, expert_workers=1), np.random.default_rng(2))
    soft = TrackingBatch(h, turn, replace(s, yaw_omega=2.0, xy_omega=1.0), np.random.default_rng(2))
    try:
        assert stiff._expert is None  # planned in the worker
        a, b = stiff._base(), soft._base()  # the same rows and states, other gains: other plans
        assert not np.allclose(a[0], b[0]) or not np.allclose(a[1], b[1])
    finally:
        stiff.close()
        soft.close()
    out = tmp_path / "t"
    run = TrackerArgs(quick=True, out=str(out), threads=1, clip_types="walk,turn_left", yaw_omega=20.0)
    main(replace(run, stop_after_steps=3))
    main(replace(run, resume=True, export=True))  # the kept policy's card, as the run writes it
    card = TrackerCard.from_file(out)
    assert (card.yaw_omega, card.xy_omega) == (20.0, 1.0)
    settings = TrackerPolicy(out).expert_settings
    assert (settings.yaw_omega, settings.xy_omega, settings.residual_cost) == (20.0, 1.0, card.expert_cost)
    data = json.loads((out / "tracker.json").read_text())
    del data["yaw_omega"], data["xy_omega"]  # a card written before the fields
    (out / "tracker.json").write_text(json.dumps(data))
    assert (TrackerCard.from_file(out).yaw_omega, TrackerCard.from_file(out).xy_omega) == (2.0, 1.0)
