"""Rollout workers of EgoPose training: episodes of the humanoid environment in worker processes.

Each worker holds the training (or val) sequences (the rendered ground truth, the frozen encoder's phi and
the state regressor's reading of each frame), the motion database, one Physics with the motion-matching
controller (physpose.egopose.matching), and a numpy copy of the policy network; the main process sends
episode specs and weights and gets arrays back. The controller's action is corrected by the policy's
output (physpose.policies.action.ActionSpace.correct). Episode kinds:
- `ppo`: a Gaussian around the policy's correction (fixed std) acts; rewards of
  physpose.humanoid.tasks.TrackingTask (EgoPose's reward and the residual penalty) against the ground truth;
- `value`: the mean correction, with a random push now and then, for fitting the fail-safe's value;
- `eval`: the mean correction from a ground-truth state; pose error against the ground truth.
Frames are global indices into a sequence; the step from frame g to g + 1 reads phi[g + 1 + L] and the
regressor's estimate of frame g + 1.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.egopose.card import EgoCard
from physpose.training.numpy_toolkit import NumpyMlp, spread

__all__ = ["EpisodeSpec", "NumpyMLP", "Pools", "Workers", "init_worker", "run_episodes"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class EpisodeSpec:
    kind: str
    seq: int
    segment: tuple[int, int]
    start: int
    horizon: int
    seed: int
    init_noise: float = 0.0
    push_prob: float = 0.0  # value: probability of a push per episode


class NumpyMLP:
    """The policy's MLP in numpy (physpose.training.numpy_toolkit.NumpyMlp) after the state's z-score,
    clipped to +-5, and phi."""

    def __init__(self, layers: list[tuple[Array, Array]], mean: Array, std: Array) -> None:
        self.mlp = NumpyMlp(layers)
        self.mean, self.std = mean, std

    def __call__(self, state: Array, phi: Array) -> Array:
        return self.mlp(np.concatenate([np.clip((state - self.mean) / self.std, -5.0, 5.0), phi]))


_W: dict[str, Any] = {}


def init_worker(paths: list[str], phi_dir: str, database: str, card: Any) -> None:
    """Loads the sequences, their phi and video estimates, and the database once per worker process."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from physpose.egopose.matching import MatchingController, MotionDatabase
    from physpose.egopose.sequences import load_sequence
    from physpose.humanoid.env import Physics

    seqs = [load_sequence(p) for p in paths]
    _W["seqs"] = seqs
    _W["phi"] = [np.load(os.path.join(phi_dir, f"{s.name}.phi.npy"), allow_pickle=False) for s in seqs]
    _W["video"] = [np.load(os.path.join(phi_dir, f"{s.name}.video.npy"), allow_pickle=False) for s in seqs]
    _W["card"] = card
    _W["physics"] = physics = Physics(bound=card.bound)
    _W["db"] = MotionDatabase.load(database)
    _W["controller"] = MatchingController(physics, _W["db"], card.match)
    _W["refs"] = {}


def _reference(seq: int, segment: tuple[int, int]) -> Any:
    from physpose.humanoid.motion import Motion
    from physpose.humanoid.reference import Anchor, Reference

    key = (seq, segment)
    ref = _W["refs"].get(key)
    if ref is None:
        s = _W["seqs"][seq]
        a, b = segment
        ref = Reference(Motion(f"{s.name}[{a}:{b}]", 30.0, s.qpos[a:b], s.qvel[a:b]), _W["physics"].humanoid)
        _W["refs"][key] = ref
    ref.anchor = Anchor()
    return ref


def _push(physics: Any, rng: np.random.Generator) -> None:
    """A shove: a horizontal root velocity of 1-3 m/s in a random direction (a kick of the state, not a step)."""
    ang = rng.uniform(0, 2 * np.pi)
    qvel = physics.qvel.copy()
    qvel[:2] += rng.uniform(1.0, 3.0) * np.array([np.cos(ang), np.sin(ang)])
    physics.reset(physics.qpos.copy(), qvel)


def _episode(spec: EpisodeSpec, nets: dict[str, Any]) -> dict[str, Any]:
    from physpose.humanoid.env import Environment
    from physpose.humanoid.tasks import TrackingTask

    rng = np.random.default_rng(spec.seed)
    physics, controller, card = _W["physics"], _W["controller"], _W["card"]
    phi, video, seq = _W["phi"][spec.seq], _W["video"][spec.seq], _W["seqs"][spec.seq]
    a, _ = spec.segment
    task = TrackingTask(
        _reference(spec.seq, spec.segment), start=spec.start - a, horizon=spec.horizon, init_noise=spec.init_noise
    )
    env = Environment(physics, task, rng)
    ts = env.reset()
    controller.reset()
    la = card.look_ahead
    policy: NumpyMLP = nets["policy"]
    std = nets.get("std")
    if "match" in nets:  # trying other match settings (their selection on val)
        controller.matcher.settings = nets["match"]
    push_at = int(rng.integers(10, max(11, spec.horizon - 30))) if rng.random() < spec.push_prob else -1
    out: dict[str, list[Any]] = {k: [] for k in ("frame", "state", "action", "reward", "pose_error")}
    failure = None
    for _ in range(spec.horizon):
        g = a + task.frame
        z = ts.observation
        act = policy(z, phi[g + 1 + la])
        if std is not None:
            act = act + std * rng.standard_normal(act.shape)
        action = card.action.correct(controller.act(z, video[g + 1]).action, act)
        out["frame"].append(g)
        out["state"].append(z)
        out["action"].append(act)
        if task.frame - (spec.start - a) == push_at:
            _push(physics, rng)
        ts = env.step(action)
        controller.followed()
        out["reward"].append(ts.reward)
        out["pose_error"].append(float(np.linalg.norm(ts.observation[:33] - seq.features[g + 1, :33])))
        if ts.failure is not None:
            failure = ts.failure
            break
        if ts.last:
            break
    result: dict[str, Any] = {k: np.asarray(v) for k, v in out.items() if v}
    result.update(
        seq=spec.seq,
        failure=failure,
        final_state=ts.observation,
        final_frame=a + task.frame,
        spec=spec,
        jumps=controller.matcher.jumps,
    )
    return result


def run_episodes(args: tuple[list[EpisodeSpec], dict[str, Any]]) -> list[dict[str, Any]]:
    specs, nets = args
    saved = _W["controller"].matcher.settings
    try:
        return [_episode(s, nets) for s in specs]
    finally:
        _W["controller"].matcher.settings = saved


class Workers:
    """A process pool holding sequences and the database; `run(specs, nets)` spreads episodes over it."""

    def __init__(self, paths: list[str], phi_dir: Path, database: Path, card: EgoCard, jobs: int) -> None:
        ctx = mp.get_context("spawn")
        self.jobs = max(1, jobs)
        self.pool = ctx.Pool(self.jobs, initializer=init_worker, initargs=(paths, str(phi_dir), str(database), card))

    def run(self, specs: list[EpisodeSpec], nets: dict[str, Any]) -> list[dict[str, Any]]:
        return spread(self.pool, run_episodes, specs, nets, self.jobs * 4)

    def close(self) -> None:
        self.pool.close()
        self.pool.join()


class Pools:
    """Rollouts on the training sequences' pool; `eval` episodes (validation) on the val sequences' pool."""

    def __init__(self, train: Workers, val: Workers) -> None:
        self.train, self.val = train, val

    def run(self, specs: list[EpisodeSpec], nets: dict[str, Any]) -> list[dict[str, Any]]:
        return (self.val if specs and specs[0].kind == "eval" else self.train).run(specs, nets)
