"""Rollout workers of EgoPose training: episodes of the humanoid environment in worker processes.

Each worker holds the training sequences (the rendered ground truth and the frozen encoder's psi/phi),
one Physics, and a numpy copy of the networks it needs; the main process sends episode specs and
weights and gets arrays back. Episode kinds:
- `dagger`: the policy (or, with probability beta per step, the expert) acts; every visited state is
  labelled with the expert's action (DAgger: the expert knows the reference, the policy sees only the
  flow context and its own state);
- `ppo`: the Gaussian policy (fixed std) acts; rewards of physpose.humanoid.tasks.TrackingTask;
- `value`: the mean policy acts, with a random push now and then, for fitting the fail-safe's value;
- `forecast`: the forecasting policy rolls out from a ground-truth state with the past frames' context
  held fixed, labelled by the expert following the true future;
- `eval`: the mean policy from a ground-truth state; pose error against the ground truth.
Frames are global indices into a sequence; the context of the step from frame g to g + 1 is phi[g + 1 + L].
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["EpisodeSpec", "NumpyLSTM", "NumpyMLP", "init_worker", "run_episodes"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class EpisodeSpec:
    kind: str
    seq: int
    segment: tuple[int, int]
    start: int
    horizon: int
    seed: int
    beta: float = 0.0  # dagger/forecast: probability that the expert's action is executed
    init_noise: float = 0.0
    push_prob: float = 0.0  # value: probability of a push per episode
    context: tuple[int, ...] = ()  # forecast: the frames whose psi form the context


class NumpyMLP:
    """ReLU MLP from torch state-dict arrays (weight (out, in), bias) with a z-score input normalizer."""

    def __init__(self, layers: list[tuple[Array, Array]], mean: Array | None = None, std: Array | None = None) -> None:
        self.layers = [(np.asarray(w, np.float64).T.copy(), np.asarray(b, np.float64)) for w, b in layers]
        self.mean, self.std = mean, std

    def normalize(self, z: Array) -> Array:
        assert self.mean is not None and self.std is not None
        return np.asarray(np.clip((z - self.mean) / self.std, -5.0, 5.0))

    def __call__(self, x: Array) -> Array:
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = np.maximum(x, 0.0)
        return x


class NumpyLSTM:
    """One torch nn.LSTM layer (gates i, f, g, o), stepped."""

    def __init__(self, w_ih: Array, w_hh: Array, b_ih: Array, b_hh: Array) -> None:
        self.w_ih, self.w_hh = np.asarray(w_ih, np.float64).T.copy(), np.asarray(w_hh, np.float64).T.copy()
        self.b = np.asarray(b_ih, np.float64) + np.asarray(b_hh, np.float64)
        self.n = self.w_hh.shape[0]

    def step(self, x: Array, h: Array, c: Array) -> tuple[Array, Array]:
        g = x @ self.w_ih + h @ self.w_hh + self.b
        n = self.n
        i, f = 1 / (1 + np.exp(-g[:n])), 1 / (1 + np.exp(-g[n : 2 * n]))
        gg, o = np.tanh(g[2 * n : 3 * n]), 1 / (1 + np.exp(-g[3 * n :]))
        c2 = f * c + i * gg
        return o * np.tanh(c2), c2


_W: dict[str, Any] = {}


def init_worker(paths: list[str], phi_dir: str, space: Any, look_ahead: int) -> None:
    """Loads the sequences and their psi/phi once per worker process."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from physpose.egopose.data import load_sequence

    seqs = [load_sequence(p) for p in paths]
    _W["seqs"] = seqs
    _W["phi"] = [np.load(os.path.join(phi_dir, f"{s.name}.phi.npy"), allow_pickle=False) for s in seqs]
    _W["psi"] = [np.load(os.path.join(phi_dir, f"{s.name}.psi.npy"), allow_pickle=False) for s in seqs]
    _W["space"] = space
    _W["look_ahead"] = look_ahead
    _W["refs"] = {}
    _W["physics"] = None


def _physics() -> Any:
    if _W["physics"] is None:
        from physpose.humanoid.env import Physics

        _W["physics"] = Physics(bound=_W["space"].bound)
    return _W["physics"]


def _reference(seq: int, segment: tuple[int, int]) -> Any:
    from physpose.humanoid.motion import Motion
    from physpose.humanoid.reference import Anchor, Reference

    key = (seq, segment)
    ref = _W["refs"].get(key)
    if ref is None:
        s = _W["seqs"][seq]
        a, b = segment
        ref = Reference(Motion(f"{s.name}[{a}:{b}]", 30.0, s.qpos[a:b], s.qvel[a:b]), _physics().humanoid)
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
    from physpose.humanoid.expert import Expert
    from physpose.humanoid.tasks import TrackingTask

    rng = np.random.default_rng(spec.seed)
    physics = _physics()
    h = physics.humanoid
    space = _W["space"]
    phi = _W["phi"][spec.seq]
    seq = _W["seqs"][spec.seq]
    a, _ = spec.segment
    ref = _reference(spec.seq, spec.segment)
    task = TrackingTask(ref, start=spec.start - a, horizon=spec.horizon, init_noise=spec.init_noise)
    env = Environment(physics, task, rng)
    ts = env.reset()
    need_expert = spec.kind in ("dagger", "forecast")
    expert = Expert(physics, ref) if need_expert else None
    la = _W["look_ahead"]
    policy: NumpyMLP = nets["policy"]
    std = nets.get("std")
    push_at = int(rng.integers(10, max(11, spec.horizon - 30))) if rng.random() < spec.push_prob else -1
    out: dict[str, list[Any]] = {k: [] for k in ("frame", "state", "label", "action", "reward", "pose_error")}
    failure = None
    hc = None
    if spec.kind == "forecast":
        ctx = np.asarray(nets["contexts"][spec.seed], np.float64)
        lstm: NumpyLSTM = nets["state_lstm"]
        hc = (np.zeros(lstm.n), np.zeros(lstm.n))
    for _ in range(spec.horizon):
        k = task.frame
        g = a + k
        z = ts.observation
        joints = physics.qpos[h.actuator_qpos]
        if spec.kind == "forecast":
            assert hc is not None
            zn = policy.normalize(z)
            hh, cc = lstm.step(zn, *hc)
            hc = (hh, cc)
            mean = policy(np.concatenate([zn, hh, ctx]))
        else:
            mean = policy(np.concatenate([policy.normalize(z), phi[g + 1 + la]]))
        act = mean
        if spec.kind == "ppo":
            assert std is not None
            act = mean + std * rng.standard_normal(mean.shape)
        action = space.decode(act, joints)
        if expert is not None:
            ea = expert.act(k)
            out["label"].append(space.encode(ea.action, joints))
            if rng.random() < spec.beta:
                action = ea.action
        out["frame"].append(g)
        out["state"].append(z)
        out["action"].append(act)
        if k == push_at:
            _push(physics, rng)
        ts = env.step(action)
        out["reward"].append(ts.reward)
        if spec.kind in ("eval", "forecast"):
            out["pose_error"].append(float(np.linalg.norm(ts.observation[:33] - seq.features[g + 1, :33])))
        if ts.failure is not None:
            failure = ts.failure
            break
        if ts.last:
            break
    result: dict[str, Any] = {k: np.asarray(v) for k, v in out.items() if v}
    result.update(seq=spec.seq, failure=failure, final_state=ts.observation, final_frame=a + task.frame,
                  spec=spec)  # fmt: skip
    return result


def run_episodes(args: tuple[list[EpisodeSpec], dict[str, Any]]) -> list[dict[str, Any]]:
    specs, nets = args
    return [_episode(s, nets) for s in specs]
