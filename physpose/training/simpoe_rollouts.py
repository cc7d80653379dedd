"""Rollout workers of SimPoE training (numpy only: no torch in the worker processes).

Each worker loads the sequences once (physpose.simpoe.training_data) and runs episodes of the real estimator
(physpose.simpoe.estimator.BodyEstimator: KinPose, the refinement unit, the expert, the control
generation unit, one simulated humanoid) over a stretch of one view, with detector-like noisy keypoints
(physpose.simpoe.noise, a seed per episode), and a numpy copy of the networks (`NumpyPolicy`). A hook in
the estimator records, per control step, the control feature, the mean correction, the correction
applied (the mean plus Gaussian exploration for PPO) and the imitation label: the correction that would
turn the expert's action toward the refined fit into the expert's action toward the ground truth of that
frame, from the same simulated state (DAgger's expert query). After each step: SimPoE's multiplicative
reward (thesis Eq. 5.2-5.6) against the ground truth, and the pose error.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.training.numpy_toolkit import NumpyMlp, spread

__all__ = ["EpisodeSpec", "NumpyPolicy", "RewardWeights", "Rollouts", "init_worker", "kinpose_fits", "run_episodes"]

Array = NDArray[np.float64]


@dataclass
class NumpyPolicy:
    """physpose.simpoe.estimator.ControlPolicy over numpy networks (None: a zero correction / no refinement)."""

    space: Any  # ActionSpace
    refine_norm: Any  # Normalizer
    control_norm: Any
    update_scale: Array
    refine_net: NumpyMlp | None = None
    control_net: NumpyMlp | None = None
    value_net: NumpyMlp | None = None
    iterations: int = 5

    @property
    def action(self) -> Any:
        return self.space

    def update(self, z: Array) -> Array:
        assert self.refine_net is not None
        return self.refine_net(self.refine_norm(z)) * self.update_scale

    def refine(self, fit: Any, qpos: Array, keypoints: Array, iterations: int | None = None) -> Array:
        from physpose.simpoe.features import apply_update, refine_features

        q = np.asarray(qpos, dtype=np.float64)
        if self.refine_net is None:
            return q
        for _ in range(self.iterations if iterations is None else iterations):
            q = apply_update(fit.humanoid, fit, q, self.update(refine_features(fit, q, keypoints)))
        return q

    def correction(self, feature: Array) -> Array:
        if self.control_net is None:
            return np.zeros(self.space.size)
        return self.control_net(self.control_norm(feature))

    def value(self, feature: Array) -> float:
        return 0.0 if self.value_net is None else float(self.value_net(self.control_norm(feature))[0])


@dataclass(frozen=True)
class RewardWeights:
    """alpha_p, alpha_v, alpha_j, alpha_k of Eq. 5.3-5.6 (the thesis gives no values)."""

    # chosen so that the expert's rollouts on the training views score about 0.3 (each term 0.5-0.9)
    pose: float = 0.5  # per rad^2 summed over hinges and the root's rotation
    velocity: float = 0.001  # per (rad/s)^2 summed over the dofs
    joints: float = 1.0  # per m^2 summed over the 15 bodies (world frame)
    keypoints: float = 20.0  # per (mean px error / person height)^2


@dataclass(frozen=True)
class EpisodeSpec:
    seq: int
    view: int
    start: int
    horizon: int
    seed: int
    std: float = 0.0  # exploration (normalised action units); 0: the mean action
    label: bool = True  # query the expert toward the ground truth (DAgger)
    settings: dict[str, Any] = field(default_factory=dict)  # BodySettings overrides (ablations in val)
    stop_on_failure: bool = True  # False (val): the estimator resets the humanoid and the episode goes on
    push_prob: float = 0.0  # probability of one shove in the episode (the fail-safe's calibration)
    values: bool = False  # record the value network's value of each control step
    bootstrap: bool = False  # one more control step's feature after the horizon (`final_feature`: GAE's V(s_T))


_W: dict[str, Any] = {}


def init_worker(paths: list[str]) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from physpose.simpoe.training_data import load_body_sequence

    _W["seqs"] = [load_body_sequence(p) for p in paths]
    _W["noisy"] = {}


def _keypoints(seq_i: int, view_i: int, seed: int) -> Array:
    """The view's keypoints with the detector-like noise of `seed` (seed < 0: the exact ones)."""
    from physpose.simpoe.noise import KeypointNoise, noisy_keypoints

    key = (seq_i, view_i, seed)
    kp = _W["noisy"].get(key)
    if kp is None:
        seq = _W["seqs"][seq_i]
        truth = seq.views[view_i].keypoints
        kp = (
            truth.copy()
            if seed < 0
            else noisy_keypoints(truth, seq.views[view_i].names, KeypointNoise(), np.random.default_rng(seed))
        )
        if len(_W["noisy"]) > 64:
            _W["noisy"].clear()
        _W["noisy"][key] = kp
    return np.asarray(kp)


def kinpose_fits(args: tuple[int, int, int]) -> tuple[int, int, Array, Array]:
    """KinPose over a whole view with noise seed: (seq, view, fits (T, nq), the keypoints used)."""
    from physpose.humanoid.model import Humanoid
    from physpose.simpoe.kinfit import KinematicFit

    seq_i, view_i, seed = args
    seq = _W["seqs"][seq_i]
    view = seq.views[view_i]
    kp = _keypoints(seq_i, view_i, seed)
    fit = KinematicFit(Humanoid(), view.names, view.calibration, view.ground)
    q = np.array([fit.fit(kp[k]).qpos for k in range(seq.num_frames)])
    return seq_i, view_i, q, kp


def _policy(nets: dict[str, Any]) -> NumpyPolicy:
    def mlp(name: str) -> NumpyMlp | None:
        return NumpyMlp(nets[name]) if nets.get(name) is not None else None

    return NumpyPolicy(
        nets["space"],
        nets["refine_norm"],
        nets["control_norm"],
        nets["update_scale"],
        mlp("refine"),
        mlp("control"),
        mlp("value"),
        int(nets.get("iterations", 5)),
    )


def _episode(spec: EpisodeSpec, nets: dict[str, Any]) -> dict[str, Any]:
    from physpose.humanoid import quat
    from physpose.humanoid.control import Action
    from physpose.simpoe.estimator import BodyEstimator, BodySettings, Person

    rng = np.random.default_rng(spec.seed)
    seq = _W["seqs"][spec.seq]
    view = seq.views[spec.view]
    kp = _keypoints(spec.seq, spec.view, spec.seed % 1000)
    policy = _policy(nets)
    space = policy.space
    weights: RewardWeights = nets.get("reward", RewardWeights())
    dt = 1.0 / 30.0
    limits = np.concatenate([np.full(3, space.bound.force_bw * space.weight), np.full(3, space.bound.torque_nm)])
    keys = ("feature", "mean", "applied", "label", "value", "reward", "terms", "mpjpe", "frame")
    rec: dict[str, list[Any]] = {k: [] for k in keys}
    frame = [spec.start]
    push_at = spec.start + int(rng.integers(15, max(16, spec.horizon - 30))) if rng.random() < spec.push_prob else -1

    def hook(person: Person, feature: Array, base: Action, x: Array) -> Array:
        k = frame[0]
        applied = x + spec.std * rng.standard_normal(x.shape) if spec.std > 0 else x
        rec["feature"].append(feature)
        rec["mean"].append(x)
        rec["applied"].append(applied)
        if spec.values:
            rec["value"].append(policy.value(feature))
        if k == push_at and person.physics is not None:  # a shove: 1-3 m/s of root velocity sideways
            ang = rng.uniform(0, 2 * np.pi)
            qvel = person.physics.qvel.copy()
            qvel[:2] += rng.uniform(1.0, 3.0) * np.array([np.cos(ang), np.sin(ang)])
            person.physics.reset(person.physics.qpos.copy(), qvel)
        if spec.label:
            assert person.expert is not None
            a_ff = (seq.qvel[k] - seq.qvel[k - 1]) / dt if k > 0 else None
            gt = person.expert.act_to(seq.qpos[k], seq.qvel[k], a_ff).action
            label = np.zeros(space.size)
            label[: space.nu] = (np.asarray(gt.targets) - np.asarray(base.targets)) / space.target_scale
            res_gt = np.zeros(6) if gt.residual is None else np.asarray(gt.residual)
            res_base = np.zeros(6) if base.residual is None else np.asarray(base.residual)
            label[space.nu : space.nu + 6] = (res_gt - res_base) / np.maximum(limits, 1e-9)
            rec["label"].append(np.clip(label, -3.0, 3.0))
        return applied

    settings = BodySettings(**spec.settings)
    est = BodyEstimator(view.calibration, view.ground, settings, policy=policy, hook=hook)
    names = view.names
    failure = False
    failures = 0
    steps = 0
    cut = True  # the episode ran to its horizon (or the sequence's end)
    for k in range(spec.start, min(spec.start + spec.horizon, seq.num_frames)):
        frame[0] = k
        n_before = len(rec["feature"])
        out = est.step(int(seq.stamps_ns[k]), {0: (kp[k], names)})
        e = out.get(0)
        if e is None:
            cut = False
            break
        gt_b = seq.body_positions[k]
        root_c = (e.bodies - e.bodies[:1]) - (gt_b - gt_b[:1])
        mp = float(np.linalg.norm(root_c, axis=1).mean())
        if len(rec["feature"]) == n_before:  # the first frame (no control step) or physics off
            continue
        steps += 1
        rec["frame"].append(k)
        rec["mpjpe"].append(mp)
        q, g = e.qpos, seq.qpos[k]
        hq = slice(7, None)
        dtheta = np.concatenate([q[hq] - g[hq], [quat.angle_between(q[3:7], g[3:7])]])
        r_p = np.exp(-weights.pose * float(dtheta @ dtheta))
        r_v = np.exp(-weights.velocity * float(np.sum((e.qvel - seq.qvel[k]) ** 2)))
        r_j = np.exp(-weights.joints * float(np.sum((e.bodies - gt_b) ** 2)))
        vis = view.keypoints[k, :, 2] > 0
        height = float(np.ptp(view.keypoints[k, vis, 1])) if vis.sum() > 1 else 100.0
        err = est._reprojection(est.people[0], e.qpos, view.keypoints[k])
        r_k = np.exp(-weights.keypoints * (err / max(height, 1.0)) ** 2) if np.isfinite(err) else 0.0
        rec["reward"].append(float(r_p * r_v * r_j * r_k))
        rec["terms"].append((r_p, r_v, r_j, r_k))
        if e.failing:
            failures += 1
            if spec.stop_on_failure:
                failure = True
                break
    k_next = spec.start + spec.horizon
    if spec.bootstrap and cut and not failure and steps and k_next < seq.num_frames:
        frame[0] = k_next  # the state the horizon cut the episode in, as the policy would see it (no reward)
        est.step(int(seq.stamps_ns[k_next]), {0: (kp[k_next], names)})
    n = len(rec["reward"])
    out_d: dict[str, Any] = {k: np.asarray(v) for k, v in rec.items() if v}
    if len(rec["feature"]) > n and not failure:
        out_d["final_feature"] = np.asarray(rec["feature"][n])
    for name in ("feature", "mean", "applied", "label", "value"):  # the last control step may have no reward (ended)
        if name in out_d:
            out_d[name] = out_d[name][:n]
    resets = est.people[0].resets if 0 in est.people else 0
    out_d.update(spec=spec, failure=failure, failures=failures, steps=steps, resets=resets)
    return out_d


def run_episodes(args: tuple[list[EpisodeSpec], dict[str, Any]]) -> list[dict[str, Any]]:
    specs, nets = args
    return [_episode(s, nets) for s in specs]


class Rollouts:
    """Episodes spread over the worker pool (the main process's side)."""

    def __init__(self, pool: Any, jobs: int) -> None:
        self.pool, self.jobs = pool, max(1, jobs)

    def run(self, specs: list[EpisodeSpec], nets: dict[str, Any]) -> list[dict[str, Any]]:
        return spread(self.pool, run_episodes, specs, nets, self.jobs * 2)
