"""EgoPose (thesis ch. 4 and 7) on the CPU: a causal video-conditioned policy for the simulated humanoid.

One readable script in CleanRL's shape. Stages, each on a wall-clock budget:
0. data: egocentric sequences rendered by physpose.sim from the walking and turning clips of the
   training split (and concatenations of them), with the optical_flow node's own flow
   (physpose.egopose.data); fixed normalizers from them (flow, state features, action offsets/scales);
1. the visual encoder (CNN on the pooled flow + forward LSTM) trained with the state regressor head
   (MSE on the normalized heading-frame state, thesis §7.3.1 "initial state estimation"); then frozen,
   and its psi/phi precomputed for every frame (the thesis precomputes its CNN features the same way);
2. the policy by DAgger: the policy acts in the environment (mixed with the expert, beta decaying to 0),
   the inverse-dynamics expert labels every visited state, the policy regresses the aggregate;
3. PPO fine-tuning with the EgoPose reward (gamma 0.95) plus RFC's residual penalty, with the value
   function fitted on the returns; the policy kept is the best of DAgger and PPO on val;
4. the value function refitted on the kept policy's rollouts, with random pushes so it sees falls
   (the fail-safe of §7.3.3 reads it);
5. the forecasting policy (§7.3.2) by DAgger on 3 s futures from 1 s of context, and the kinematic
   recurrent baseline (ERD-like) on the same data;
6. ONNX export of the eight networks, each checked against PyTorch within 1e-4, and the model card.
What was cut to fit 90 minutes on two cores is in models/egopose/README.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from physpose.egopose.card import EgoCard, write_card
from physpose.egopose.data import EGO_SEQUENCES, EgoSequence, generate_sequences, load_sequence
from physpose.flow import DEFAULT_FLOW
from physpose.humanoid.control import DEFAULT_BOUND
from physpose.humanoid.features import mirror_features
from physpose.humanoid.model import Humanoid
from physpose.policies.action import ActionSpace
from physpose.training.common import Budget, Curves, Progress, loss_curve_png
from physpose.training.ego_config import EgoArgs, add_arguments, from_namespace
from physpose.training.ego_nets import (
    FlowEncoder,
    ForecastPolicy,
    KinematicBaseline,
    Normalizer,
    PolicyNet,
    StateRegressor,
    ValueNet,
    export_all,
)
from physpose.training.ego_rollouts import EpisodeSpec, NumpyLSTM, NumpyMLP, init_worker, run_episodes

Array = NDArray[np.float64]

# ----------------------------------------------------------------------------------------------
# 1. Arguments


# EgoArgs lives in physpose.training.ego_config (no torch) so that the CLI can list the options.


# ----------------------------------------------------------------------------------------------
# 2. Data and normalizers


@dataclass
class Data:
    train: list[EgoSequence]
    val: list[EgoSequence]
    train_paths: list[str]
    val_paths: list[str]
    flow_std: NDArray[np.float32]
    state_mean: Array
    state_std: Array
    space: ActionSpace


def load_data(a: EgoArgs) -> Data:
    specs = {"train": EGO_SEQUENCES["train"], "val": EGO_SEQUENCES["val"]}
    if a.quick:  # two short sequences: enough to run every stage, not to learn
        specs = {"train": (dataclasses.replace(specs["train"][3], name="quick_walk", seconds=8.0),),
                 "val": (dataclasses.replace(specs["val"][1], name="quick_turn", seconds=11.0),)}  # fmt: skip
    folder = Path(a.work) / "data"

    def progress(done: int, total: int, path: str) -> None:
        print(f"data: rendered {done}/{total} ({Path(path).stem})", flush=True)

    paths = {k: [str(p) for p in generate_sequences(v, folder, data=a.data, jobs=a.jobs, progress=progress)]
             for k, v in specs.items()}  # fmt: skip
    train = [load_sequence(p) for p in paths["train"]]
    val = [load_sequence(p) for p in paths["val"]]
    flows = np.concatenate([s.flow[s.flow_valid] for s in train])
    feats = np.concatenate([s.features for s in train])
    h = Humanoid()
    deltas = []
    for p in paths["train"]:
        with np.load(p, allow_pickle=False) as f:
            deltas.append(f["targets"] - f["qpos"][:-1, h.actuator_qpos])
    d = np.concatenate(deltas)
    space = ActionSpace(d.mean(0), np.maximum(d.std(0), 1e-3), DEFAULT_BOUND, h.weight, h.substeps)
    frames = sum(s.num_frames for s in train)
    print(f"data: {len(train)} training sequences ({frames} frames, {frames / 30 / 60:.1f} min), "
          f"{len(val)} val ({sum(s.num_frames for s in val)} frames)", flush=True)  # fmt: skip
    return Data(train, val, paths["train"], paths["val"], flows.reshape(-1, 2).std(0).astype(np.float32),
                feats.mean(0), feats.std(0), space)  # fmt: skip


def windows(seqs: list[EgoSequence], length: int, count: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """(sequence, first frame) of windows of flow frames inside reset-free segments (flow valid after a)."""
    pool = [(i, a, b) for i, s in enumerate(seqs) for a, b in s.segments if b - a - 1 >= length]
    weights = np.array([b - a - length for _, a, b in pool], dtype=float)
    pick = rng.choice(len(pool), size=count, p=weights / weights.sum())
    out = []
    for j in pick:
        i, a, b = pool[j]
        out.append((i, int(rng.integers(a + 1, b - length + 1))))
    return out


# ----------------------------------------------------------------------------------------------
# 3. Stage 1: encoder + state regressor


def train_encoder(
    a: EgoArgs, data: Data, curves: Curves, rng: np.random.Generator
) -> tuple[FlowEncoder, StateRegressor]:
    norm = Normalizer(data.state_mean, data.state_std)
    enc = FlowEncoder(data.flow_std, grid=(DEFAULT_FLOW.grid_height, DEFAULT_FLOW.grid_width))
    reg = StateRegressor(norm)
    params = list(enc.parameters()) + list(reg.net.parameters())
    opt = torch.optim.AdamW(params, lr=1e-3, weight_decay=1e-2)
    budget = Budget(60 * a.encoder_minutes)
    length, burn, batch = a.window, 10, 16
    perm, sign = mirror_features(Humanoid())

    def batch_of(
        seqs: list[EgoSequence], starts: list[tuple[int, int]], augment: bool = False
    ) -> tuple[Tensor, Tensor]:
        f = np.stack([seqs[i].flow[s : s + length] for i, s in starts])
        z = np.stack([seqs[i].features[s : s + length] for i, s in starts])
        if augment:  # half the windows mirrored left-right (flow and state), all with a random flow gain
            flip = rng.random(len(starts)) < 0.5
            f[flip] = f[flip][:, :, :, ::-1] * np.array([-1.0, 1.0], np.float32)
            z[flip] = z[flip][..., perm] * sign
            f *= rng.uniform(0.85, 1.15, (len(starts), 1, 1, 1, 1)).astype(np.float32)
        return torch.tensor(f), norm(torch.tensor(z, dtype=torch.float32))

    val_starts = windows(data.val, length, 48, np.random.default_rng(0))
    vf, vz = batch_of(data.val, val_starts)
    best, best_state, step, since = np.inf, None, 0, 0
    loss = torch.zeros(())
    while not budget.over():
        enc.train()
        for _ in range(50):
            budget.schedule(opt, 1e-3)
            f, z = batch_of(data.train, windows(data.train, length, batch, rng), augment=True)
            _, phi = enc(f)
            loss = ((reg.normalized(phi) - z)[:, burn:] ** 2).mean()
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            curves.add("encoder", state_mse=loss.item())
            step += 1
        enc.eval()
        with torch.no_grad():
            v = float(((reg.normalized(enc(vf)[1]) - vz)[:, burn:] ** 2).mean())
        curves.point("encoder", "val_mse", v)
        if v < best:
            best, best_state, since = v, ({k: t.clone() for k, t in enc.state_dict().items()},
                                          {k: t.clone() for k, t in reg.state_dict().items()}), 0  # fmt: skip
        else:
            since += 1
        sys.stderr.write(f"\rencoder step {step} train {loss.item():.4f} val {v:.4f} (best {best:.4f}) "
                         f"{budget.fraction() * 100:.0f}%")  # fmt: skip
        sys.stderr.flush()
        if since >= a.patience:
            print(f"\nencoder: val has not improved for {since} checks ({50 * since} steps): stopping", flush=True)
            break
    sys.stderr.write("\n")
    assert best_state is not None
    enc.load_state_dict(best_state[0])
    reg.load_state_dict(best_state[1])
    print(f"encoder: {step} steps, best val state MSE (normalized) {best:.4f}", flush=True)
    return enc, reg


@torch.no_grad()
def precompute(enc: FlowEncoder, seqs: list[EgoSequence], folder: Path) -> None:
    """psi and phi of every frame, the LSTM run from each segment's first flow (as a stream would)."""
    folder.mkdir(parents=True, exist_ok=True)
    enc.eval()
    for s in seqs:
        psi = np.zeros((s.num_frames, enc.hidden), np.float32)
        phi = np.zeros((s.num_frames, enc.hidden), np.float32)
        for a_, b in s.segments:
            if b - a_ < 2:
                continue
            p1, p2 = enc(torch.tensor(s.flow[a_ + 1 : b][None]))
            psi[a_ + 1 : b], phi[a_ + 1 : b] = p1[0].numpy(), p2[0].numpy()
        np.save(folder / f"{s.name}.psi.npy", psi)
        np.save(folder / f"{s.name}.phi.npy", phi)


# ----------------------------------------------------------------------------------------------
# 4. Rollouts


class Workers:
    """A process pool holding the sequences; `run(specs, nets)` spreads episodes over it."""

    def __init__(self, paths: list[str], phi_dir: Path, space: ActionSpace, look_ahead: int, jobs: int) -> None:
        ctx = mp.get_context("spawn")
        self.jobs = max(1, jobs)
        self.pool = ctx.Pool(self.jobs, initializer=init_worker, initargs=(paths, str(phi_dir), space, look_ahead))

    def run(self, specs: list[EpisodeSpec], nets: dict[str, Any]) -> list[dict[str, Any]]:
        chunks = [specs[i :: self.jobs * 4] for i in range(self.jobs * 4)]
        out: list[dict[str, Any]] = []
        for part in self.pool.imap_unordered(run_episodes, [(c, nets) for c in chunks if c]):
            out.extend(part)
        return out

    def close(self) -> None:
        self.pool.close()
        self.pool.join()


class Pools:
    """Rollouts on the training sequences' pool; `eval` episodes (validation) on the val sequences' pool."""

    def __init__(self, train: Workers, val: Workers) -> None:
        self.train, self.val = train, val

    def run(self, specs: list[EpisodeSpec], nets: dict[str, Any]) -> list[dict[str, Any]]:
        return (self.val if specs and specs[0].kind == "eval" else self.train).run(specs, nets)


def numpy_policy(net: PolicyNet) -> NumpyMLP:
    sd = {k: v.detach().numpy() for k, v in net.state_dict().items()}
    layers = [(sd[f"net.{i}.weight"], sd[f"net.{i}.bias"]) for i in (0, 2, 4)]
    return NumpyMLP(layers, sd["norm.mean"].astype(np.float64), sd["norm.std"].astype(np.float64))


def episode_specs(
    kind: str, seqs: list[EgoSequence], steps: int, horizon: int, rng: np.random.Generator, look_ahead: int,
    **kw: Any,
) -> list[EpisodeSpec]:  # fmt: skip
    """Episodes of `horizon` steps from random reset-free starts, about `steps` steps in all."""
    pool = [(i, a, b) for i, s in enumerate(seqs) for a, b in s.segments if b - a > horizon + look_ahead + 12]
    weights = np.array([b - a - horizon for _, a, b in pool], dtype=float)
    out = []
    for _ in range(max(1, steps // horizon)):
        i, a, b = pool[int(rng.choice(len(pool), p=weights / weights.sum()))]
        start = int(rng.integers(a + 10, b - horizon - look_ahead - 1))
        out.append(EpisodeSpec(kind, i, (a, b), start, horizon, int(rng.integers(2**31)), **kw))
    return out


def stack(results: list[dict[str, Any]], key: str) -> Array:
    return np.concatenate([r[key] for r in results if key in r])


def phis(results: list[dict[str, Any]], phi: list[NDArray[np.float32]], look_ahead: int) -> NDArray[np.float32]:
    return np.concatenate([phi[r["seq"]][r["frame"] + 1 + look_ahead] for r in results])


# ----------------------------------------------------------------------------------------------
# 5. Stage 2: DAgger, and validation


def action_weights(space: ActionSpace) -> Tensor:
    w = np.ones(space.size)
    w[space.nu + 6 :] = 0.1  # meta-PD: the expert's are all zero; keep them near, do not chase them
    return torch.tensor(w, dtype=torch.float32)


def fit(policy: PolicyNet, x: Tensor, p: Tensor, y: Tensor, w: Tensor, epochs: int, lr: float, label: str) -> float:
    opt = torch.optim.Adam(policy.net.parameters(), lr=lr)
    n = x.shape[0]
    loss = torch.zeros(())
    for e in range(epochs):
        perm = torch.randperm(n)
        bar = Progress(f"{label} epoch {e + 1}", (n + 1023) // 1024)
        total = 0.0
        for j, i in enumerate(range(0, n, 1024)):
            idx = perm[i : i + 1024]
            loss = (((policy(x[idx], p[idx]) - y[idx]) ** 2) * w).mean()
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            total += loss.item()
            bar.update(j, total / (j + 1))
    return float(loss)


def validate(workers: Pools, policy: PolicyNet, data: Data, a: EgoArgs) -> dict[str, float]:
    """Mean policy from ground-truth states on val: pose error per frame, falls, reward per step."""
    specs = episode_specs("eval", data.val, a.val_episodes * 300, 300, np.random.default_rng(123), a.look_ahead)
    res = workers.run(specs, {"policy": numpy_policy(policy)})
    errors = stack(res, "pose_error")
    return {"pose_error": float(errors.mean()), "falls": float(sum(r["failure"] is not None for r in res)),
            "episodes": float(len(res)), "reward": float(stack(res, "reward").mean())}  # fmt: skip


def dagger(a: EgoArgs, data: Data, workers: Pools, phi: list[NDArray[np.float32]], curves: Curves,
           rng: np.random.Generator) -> tuple[PolicyNet, dict[str, Any]]:  # fmt: skip
    norm = Normalizer(data.state_mean, data.state_std)
    policy = PolicyNet(norm, data.space.size)
    betas = [1.0, 0.5, 0.25, 0.1] + [0.0] * max(0, a.dagger_iterations - 4)
    xs, ps, ys = [], [], []
    w = action_weights(data.space)
    log: dict[str, Any] = {"iterations": []}
    best: tuple[float, dict[str, Tensor] | None] = (np.inf, None)
    for it, beta in enumerate(betas[: a.dagger_iterations]):
        t0 = time.monotonic()
        specs = episode_specs("dagger", data.train, a.dagger_steps, a.horizon, rng, a.look_ahead, beta=beta,
                              init_noise=0.02 if it else 0.0)  # fmt: skip
        res = workers.run(specs, {"policy": numpy_policy(policy)})
        xs.append(stack(res, "state"))
        ps.append(phis(res, phi, a.look_ahead))
        ys.append(stack(res, "label"))
        falls = sum(r["failure"] is not None for r in res)
        x, p, y = (torch.tensor(np.concatenate(v), dtype=torch.float32) for v in (xs, ps, ys))
        loss = fit(policy, x, p, y, w, a.dagger_epochs, 1e-3 if it < 3 else 3e-4, f"dagger {it + 1}")
        v = validate(workers, policy, data, a)
        curves.point("dagger", "imitation_mse", loss)
        curves.point("dagger", "val_pose_error", v["pose_error"])
        row = {"beta": beta, "steps": len(stack(res, "state")), "falls": falls, "episodes": len(res),
               "aggregate": int(x.shape[0]), "imitation_mse": round(loss, 5), "val": v,
               "seconds": round(time.monotonic() - t0, 1)}  # fmt: skip
        log["iterations"].append(row)
        print(f"dagger {it + 1}: beta {beta}, {row['steps']} steps, {falls}/{len(res)} episodes fell, "
              f"loss {loss:.4f}, val pose error {v['pose_error']:.4f} falls {v['falls']:.0f}/{v['episodes']:.0f} "
              f"({row['seconds']} s)", flush=True)  # fmt: skip
        score = v["pose_error"] + 0.05 * v["falls"]
        if score < best[0]:
            best = (score, {k: t.clone() for k, t in policy.state_dict().items()})
    assert best[1] is not None
    policy.load_state_dict(best[1])
    return policy, log


# ----------------------------------------------------------------------------------------------
# 6. Stage 3: PPO with the value function; stage 4: the fail-safe's value


def returns_and_advantages(res: list[dict[str, Any]], values: list[Array], finals: Array, gamma: float,
                           lam: float) -> tuple[Array, Array]:  # fmt: skip
    ret, adv = [], []
    for r, v, vf in zip(res, values, finals, strict=True):
        rew = r["reward"]
        terminal = r["failure"] is not None
        nxt = np.append(v[1:], 0.0 if terminal else vf)
        delta = rew + gamma * nxt - v
        gae = np.zeros_like(delta)
        acc = 0.0
        for t in range(len(delta) - 1, -1, -1):
            acc = delta[t] + gamma * lam * acc
            gae[t] = acc
        adv.append(gae)
        ret.append(gae + v)
    return np.concatenate(ret), np.concatenate(adv)


def action_std(space: ActionSpace) -> Array:
    std = np.full(space.size, 0.3)
    std[space.nu : space.nu + 6] = 0.15
    std[space.nu + 6 :] = 0.1
    return std


@torch.no_grad()
def value_of(value: ValueNet, states: Array, phi: NDArray[np.float32]) -> Array:
    return value(torch.tensor(states, dtype=torch.float32), torch.tensor(phi)).numpy()[:, 0].astype(np.float64)


def fit_value(value: ValueNet, opt: torch.optim.Optimizer, x: Tensor, p: Tensor, ret: Tensor, epochs: int) -> float:
    loss = torch.zeros(())
    for _ in range(epochs):
        perm = torch.randperm(x.shape[0])
        for i in range(0, x.shape[0], 1024):
            idx = perm[i : i + 1024]
            loss = ((value(x[idx], p[idx])[:, 0] - ret[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
    return float(loss)


def ppo(a: EgoArgs, data: Data, workers: Pools, phi: list[NDArray[np.float32]], policy: PolicyNet,
        curves: Curves, rng: np.random.Generator) -> tuple[PolicyNet, ValueNet, dict[str, Any]]:  # fmt: skip
    value = ValueNet(Normalizer(data.state_mean, data.state_std))
    vopt = torch.optim.Adam(value.net.parameters(), lr=a.value_lr)
    popt = torch.optim.Adam(policy.net.parameters(), lr=a.ppo_lr)
    std = action_std(data.space)
    std_t = torch.tensor(std, dtype=torch.float32)
    start_val = validate(workers, policy, data, a)
    best = (start_val["pose_error"] + 0.05 * start_val["falls"], {k: t.clone() for k, t in policy.state_dict().items()},
            "dagger")  # fmt: skip
    log: dict[str, Any] = {"start_val": start_val, "iterations": []}
    budget = Budget(60 * a.ppo_minutes)
    it = 0
    while a.ppo_minutes > 0 and not budget.over():
        it += 1
        t0 = time.monotonic()
        specs = episode_specs("ppo", data.train, a.ppo_steps, a.horizon, rng, a.look_ahead)
        res = workers.run(specs, {"policy": numpy_policy(policy), "std": std})
        states = [r["state"] for r in res]
        ph = [phi[r["seq"]][r["frame"] + 1 + a.look_ahead] for r in res]
        values = [value_of(value, s, p) for s, p in zip(states, ph, strict=True)]
        finals = value_of(value, np.stack([r["final_state"] for r in res]),
                          np.stack([phi[r["seq"]][min(r["final_frame"] + 1 + a.look_ahead, len(phi[r["seq"]]) - 1)]
                                    for r in res]))  # fmt: skip
        ret, adv = returns_and_advantages(res, values, finals, a.gamma, a.gae_lambda)
        x = torch.tensor(np.concatenate(states), dtype=torch.float32)
        p = torch.tensor(np.concatenate(ph))
        act = torch.tensor(np.concatenate([r["action"] for r in res]), dtype=torch.float32)
        ret_t = torch.tensor(ret, dtype=torch.float32)
        adv_t = torch.tensor((adv - adv.mean()) / (adv.std() + 1e-8), dtype=torch.float32)
        with torch.no_grad():
            old = -0.5 * (((act - policy(x, p)) / std_t) ** 2).sum(-1)
        # value first on these returns (a warm start on the first iterations), then the policy
        vloss = fit_value(value, vopt, x, p, ret_t, 3 if it > 2 else 10)
        if it > 2:
            for _ in range(4):
                perm = torch.randperm(x.shape[0])
                for i in range(0, x.shape[0], 2048):
                    idx = perm[i : i + 2048]
                    logp = -0.5 * (((act[idx] - policy(x[idx], p[idx])) / std_t) ** 2).sum(-1)
                    ratio = torch.exp(logp - old[idx])
                    surr = torch.min(ratio * adv_t[idx], torch.clamp(ratio, 0.8, 1.2) * adv_t[idx])
                    loss = -surr.mean()
                    popt.zero_grad()
                    loss.backward()  # type: ignore[no-untyped-call]
                    popt.step()
        rew = float(np.concatenate([r["reward"] for r in res]).mean())
        falls = sum(r["failure"] is not None for r in res)
        curves.point("ppo", "reward_per_step", rew)
        curves.point("ppo", "value_mse", vloss)
        row = {"iteration": it, "reward_per_step": round(rew, 4), "falls": falls, "episodes": len(res),
               "value_mse": round(vloss, 4), "seconds": round(time.monotonic() - t0, 1)}  # fmt: skip
        if it > 2 and it % 3 == 0:
            v = validate(workers, policy, data, a)
            row["val"] = v
            curves.point("ppo", "val_pose_error", v["pose_error"])
            score = v["pose_error"] + 0.05 * v["falls"]
            if score < best[0]:
                best = (score, {k: t.clone() for k, t in policy.state_dict().items()}, f"ppo {it}")
        log["iterations"].append(row)
        v = row.get("val")
        shown = f", val pose error {v['pose_error']:.4f} falls {v['falls']:.0f}" if v else ""
        print(f"ppo {it}: reward/step {rew:.3f}, {falls}/{len(res)} fell, value MSE {vloss:.3f}{shown} "
              f"({row['seconds']} s, {budget.fraction() * 100:.0f}% of budget)", flush=True)  # fmt: skip
    policy.load_state_dict(best[1])
    log["kept"] = best[2]
    print(f"ppo: kept the {best[2]} policy (val score {best[0]:.4f})", flush=True)
    return policy, value, log


def fit_failsafe_value(a: EgoArgs, data: Data, workers: Pools, phi: list[NDArray[np.float32]], policy: PolicyNet,
                       value: ValueNet, curves: Curves, rng: np.random.Generator) -> dict[str, Any]:  # fmt: skip
    """The value of the kept (mean) policy, with pushes so that falling states are in its data."""
    opt = torch.optim.Adam(value.net.parameters(), lr=a.value_lr)
    budget = Budget(60 * a.value_minutes)
    log: dict[str, Any] = {"iterations": []}
    while not budget.over():
        specs = episode_specs("value", data.train, a.ppo_steps, a.horizon, rng, a.look_ahead, push_prob=0.5)
        res = workers.run(specs, {"policy": numpy_policy(policy)})
        ph = [phi[r["seq"]][r["frame"] + 1 + a.look_ahead] for r in res]
        values = [value_of(value, r["state"], p) for r, p in zip(res, ph, strict=True)]
        finals = value_of(value, np.stack([r["final_state"] for r in res]),
                          np.stack([phi[r["seq"]][min(r["final_frame"] + 1 + a.look_ahead, len(phi[r["seq"]]) - 1)]
                                    for r in res]))  # fmt: skip
        ret, _ = returns_and_advantages(res, values, finals, a.gamma, 1.0)
        x = torch.tensor(np.concatenate([r["state"] for r in res]), dtype=torch.float32)
        loss = fit_value(value, opt, x, torch.tensor(np.concatenate(ph)), torch.tensor(ret, dtype=torch.float32), 4)
        falls = sum(r["failure"] is not None for r in res)
        curves.point("value", "value_mse", loss)
        log["iterations"].append({"value_mse": round(loss, 4), "falls": falls, "episodes": len(res)})
        print(f"value: MSE {loss:.4f}, {falls}/{len(res)} pushed episodes fell", flush=True)
    return log


# ----------------------------------------------------------------------------------------------
# 7. Stage 5: forecasting policy and kinematic baseline


def numpy_forecast(net: ForecastPolicy) -> dict[str, Any]:
    sd = {k: v.detach().numpy() for k, v in net.state_dict().items()}
    layers = [(sd[f"net.{i}.weight"], sd[f"net.{i}.bias"]) for i in (0, 2, 4)]
    lstm = NumpyLSTM(sd["state_lstm.weight_ih_l0"], sd["state_lstm.weight_hh_l0"], sd["state_lstm.bias_ih_l0"],
                     sd["state_lstm.bias_hh_l0"])  # fmt: skip

    return {
        "policy": NumpyMLP(layers, sd["norm.mean"].astype(np.float64), sd["norm.std"].astype(np.float64)),
        "state_lstm": lstm,
    }


def forecast_specs(seqs: list[EgoSequence], count: int, steps: int, frames: int, rng: np.random.Generator,
                   beta: float) -> list[EpisodeSpec]:  # fmt: skip
    pool = [(i, a, b) for i, s in enumerate(seqs) for a, b in s.segments if b - a > frames + steps + 3]
    out = []
    for _ in range(count):
        i, a, b = pool[int(rng.integers(len(pool)))]
        g0 = int(rng.integers(a + frames, b - steps - 1))
        out.append(EpisodeSpec("forecast", i, (a, b), g0, steps, int(rng.integers(2**31)), beta=beta,
                               context=tuple(range(g0 - frames + 1, g0 + 1))))  # fmt: skip
    return out


def train_forecast(a: EgoArgs, data: Data, workers: Pools, psi: list[NDArray[np.float32]], card: EgoCard,
                   curves: Curves, rng: np.random.Generator) -> tuple[ForecastPolicy, dict[str, Any]]:  # fmt: skip
    net = ForecastPolicy(Normalizer(data.state_mean, data.state_std), data.space.size)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    steps, frames = card.forecast_steps, card.forecast_context_frames
    decay = torch.tensor((steps - np.arange(steps)) / steps, dtype=torch.float32)  # thesis Eq. 7.7's beta
    w = action_weights(data.space)
    budget = Budget(60 * a.forecast_minutes)
    seqs: list[tuple[int, tuple[int, ...], Array, Array]] = []
    log: dict[str, Any] = {"iterations": []}
    betas = [1.0, 0.5, 0.25, 0.0]
    it = 0
    while not budget.over():
        beta = betas[min(it, len(betas) - 1)]
        it += 1
        specs = forecast_specs(data.train, max(8, a.dagger_steps // steps), steps, frames, rng, beta)
        with torch.no_grad():  # each episode's context, computed here and looked up by the episode's seed
            ctx = net.context(torch.tensor(np.stack([psi[s.seq][list(s.context)] for s in specs]))).numpy()
        res = workers.run(
            specs, {**numpy_forecast(net), "contexts": {s.seed: c for s, c in zip(specs, ctx, strict=True)}}
        )
        errs = []
        for r in res:
            seqs.append((r["seq"], r["spec"].context, r["state"], r["label"]))
            errs.append(r["pose_error"].mean())
        for _ in range(6):
            order = rng.permutation(len(seqs))
            for j in range(0, len(order), 32):
                batch = [seqs[k] for k in order[j : j + 32]]
                n = max(len(b[2]) for b in batch)
                x = torch.zeros(len(batch), n, card.state_size)
                y = torch.zeros(len(batch), n, data.space.size)
                mask = torch.zeros(len(batch), n)
                ctx_psi = torch.tensor(np.stack([psi[b[0]][list(b[1])] for b in batch]))
                for q, b in enumerate(batch):
                    m = len(b[2])
                    x[q, :m] = torch.tensor(b[2], dtype=torch.float32)
                    y[q, :m] = torch.tensor(b[3], dtype=torch.float32)
                    mask[q, :m] = 1.0
                pred = net(x, net.context(ctx_psi))
                loss = ((((pred - y) ** 2) * w).mean(-1) * mask * decay[:n]).sum() / mask.sum()
                opt.zero_grad()
                loss.backward()  # type: ignore[no-untyped-call]
                opt.step()
                curves.add("forecast", imitation_mse=loss.item())
            if budget.over():
                break
        row = {"beta": beta, "episodes": len(res), "falls": sum(r["failure"] is not None for r in res),
               "pose_error": round(float(np.mean(errs)), 4), "aggregate": len(seqs)}  # fmt: skip
        log["iterations"].append(row)
        print(f"forecast {it}: beta {beta}, {row['falls']}/{len(res)} fell, pose error over the rollout "
              f"{row['pose_error']:.4f}, {len(seqs)} sequences", flush=True)  # fmt: skip
    curves.flush("forecast")
    return net, log


def train_kinematic(a: EgoArgs, data: Data, card: EgoCard, curves: Curves,
                    rng: np.random.Generator) -> KinematicBaseline:  # fmt: skip
    norm = Normalizer(data.state_mean, data.state_std)
    net = KinematicBaseline(norm)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    past, fut = card.forecast_context_frames, card.forecast_steps
    budget = Budget(60 * a.kinematic_minutes)
    while not budget.over():
        for _ in range(20):
            budget.schedule(opt, 1e-3)
            starts = windows(data.train, past + fut, 32, rng)
            z = torch.tensor(np.stack([data.train[i].features[s : s + past + fut] for i, s in starts]),
                             dtype=torch.float32)  # fmt: skip
            noisy = z[:, :past] + 0.05 * torch.randn_like(z[:, :past]) * norm.std  # ERD: noisy input in training
            loss = ((net.rollout(noisy, fut) - norm(z[:, past:])) ** 2).mean()
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            curves.add("kinematic", future_mse=loss.item())
    curves.flush("kinematic")
    return net


# ----------------------------------------------------------------------------------------------
# 8. Export, checks, card


@torch.no_grad()
def check_exports(folder: Path, files: dict[str, str], nets: dict[str, nn.Module], card: EgoCard) -> dict[str, float]:
    """Largest |ONNX - PyTorch| of each network on random inputs; must stay within 1e-4."""
    from physpose.egopose.models import EgoModels

    models = EgoModels(folder)
    g = torch.Generator().manual_seed(0)
    hd, st = card.hidden, card.state_size
    gh, gw = card.flow.grid_height, card.flow.grid_width
    out: dict[str, float] = {}
    enc, reg, pol, val, fc, kin = (nets[k] for k in ("encoder", "regressor", "policy", "value", "forecast",
                                                       "kinematic"))  # fmt: skip
    flow = torch.randn(1, gh, gw, 2, generator=g) * 5
    h0, c0 = torch.randn(1, 1, hd, generator=g) * 0.5, torch.randn(1, 1, hd, generator=g) * 0.5
    state = torch.tensor(card.training["state_mean"], dtype=torch.float32)[None] + 0.1 * torch.randn(1, st, generator=g)
    phi = torch.randn(1, hd, generator=g) * 0.3
    psi_seq = torch.rand(1, card.forecast_context_frames, hd, generator=g)

    def diff(a: Any, b: Tensor) -> float:
        return float(np.abs(np.asarray(a) - b.numpy()).max())

    t = enc.step(flow, h0, c0)  # type: ignore[operator]
    o = models.nets["encoder"].run(flow=flow.numpy(), h=h0.numpy(), c=c0.numpy())
    out["encoder"] = max(diff(o["psi"], t[0]), diff(o["phi"], t[1]), diff(o["h_out"], t[2]), diff(o["c_out"], t[3]))
    out["regressor"] = diff(models.nets["regressor"].run(phi=phi.numpy())["state"], reg(phi))
    out["policy"] = diff(models.nets["policy"].run(state=state.numpy(), phi=phi.numpy())["action"], pol(state, phi))
    out["value"] = diff(models.nets["value"].run(state=state.numpy(), phi=phi.numpy())["value"], val(state, phi))
    out["forecast_context"] = diff(models.nets["forecast_context"].run(psi_seq=psi_seq.numpy())["context"],
                                   fc.context(psi_seq))  # type: ignore[operator]  # fmt: skip
    t = fc.step(state, phi, h0, c0)  # type: ignore[operator]
    o = models.nets["forecast_policy"].run(state=state.numpy(), context=phi.numpy(), h=h0.numpy(), c=c0.numpy())
    out["forecast_policy"] = max(diff(o["action"], t[0]), diff(o["h_out"], t[1]), diff(o["c_out"], t[2]))
    states = state[:, None].expand(1, card.forecast_context_frames, st).contiguous()
    out["kinematic_encoder"] = diff(models.nets["kinematic_encoder"].run(states=states.numpy())["h"],
                                    kin.encode(states)[None])  # type: ignore[operator]  # fmt: skip
    hk = kin.encode(states)  # type: ignore[operator]
    z2, h2 = kin.step_normalized(kin.norm(state), hk)  # type: ignore[operator]
    o = models.nets["kinematic_step"].run(state=state.numpy(), h=hk[None].numpy())
    out["kinematic_step"] = max(diff(o["next_state"], kin.norm.inverse(z2)), diff(o["h_out"], h2[None]))  # type: ignore[operator]
    return out


def main(argv: list[str] | None = None, args: EgoArgs | None = None) -> dict[str, Any]:
    a = args or parse(argv)
    if a.quick:
        a = dataclasses.replace(a, encoder_minutes=min(a.encoder_minutes, 0.1), dagger_iterations=2,
                                dagger_steps=600, dagger_epochs=1, horizon=60, ppo_minutes=min(a.ppo_minutes, 0.15),
                                ppo_steps=600, value_minutes=min(a.value_minutes, 0.05),
                                forecast_minutes=min(a.forecast_minutes, 0.05), kinematic_minutes=0.03,
                                val_episodes=2, window=40)  # fmt: skip
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    rng = np.random.default_rng(a.seed)
    started = time.monotonic()
    timings: dict[str, float] = {}
    out = Path(a.out)
    work = Path(a.work)
    curves = Curves(every=25)

    def stage(name: str, t0: float) -> None:
        timings[name] = round(time.monotonic() - t0, 1)
        print(f"== {name}: {timings[name]} s (total {time.monotonic() - started:.0f} s)", flush=True)

    t0 = time.monotonic()
    data = load_data(a)
    card = EgoCard(flow=DEFAULT_FLOW, action=data.space, look_ahead=a.look_ahead)
    stage("data", t0)

    t0 = time.monotonic()
    enc, reg = train_encoder(a, data, curves, rng)
    run_dir = work / f"run-{a.seed}"
    precompute(enc, data.train, run_dir)
    precompute(enc, data.val, run_dir / "val")
    stage("encoder", t0)

    phi = [np.load(run_dir / f"{s.name}.phi.npy") for s in data.train]
    psi = [np.load(run_dir / f"{s.name}.psi.npy") for s in data.train]
    train_pool = Workers(data.train_paths, run_dir, data.space, a.look_ahead, a.jobs)
    val_pool = Workers(data.val_paths, run_dir / "val", data.space, a.look_ahead, a.jobs)
    workers = Pools(train_pool, val_pool)
    try:
        t0 = time.monotonic()
        policy, dagger_log = dagger(a, data, workers, phi, curves, rng)
        stage("dagger", t0)
        t0 = time.monotonic()
        policy, value, ppo_log = ppo(a, data, workers, phi, policy, curves, rng)
        stage("ppo", t0)
        t0 = time.monotonic()
        value_log = fit_failsafe_value(a, data, workers, phi, policy, value, curves, rng)
        stage("value", t0)
        t0 = time.monotonic()
        forecast, forecast_log = train_forecast(a, data, workers, psi, card, curves, rng)
        stage("forecast", t0)
        t0 = time.monotonic()
        kinematic = train_kinematic(a, data, card, curves, rng)
        stage("kinematic", t0)
        final_val = validate(workers, policy, data, a)
    finally:
        train_pool.close()
        val_pool.close()

    t0 = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    grid = (DEFAULT_FLOW.grid_height, DEFAULT_FLOW.grid_width)
    card.files = export_all(out, enc, reg, policy, value, forecast, kinematic, grid, card.forecast_context_frames)
    card.training = {
        "arguments": dataclasses.asdict(a),
        "sequences": {"train": [_seq_entry(s) for s in data.train], "val": [_seq_entry(s) for s in data.val]},
        "frames": {"train": sum(s.num_frames for s in data.train), "val": sum(s.num_frames for s in data.val)},
        "state_mean": data.state_mean.tolist(),
        "state_std": data.state_std.tolist(),
        "flow_std": data.flow_std.tolist(),
        "dagger": dagger_log,
        "ppo": ppo_log,
        "value": value_log,
        "forecast": forecast_log,
        "seconds": timings,
        "curves": curves.series,
        "curve_every": curves.every,
    }
    card.metrics = {"val": final_val}
    write_card(card, out)
    errors = check_exports(out, card.files, {"encoder": enc, "regressor": reg, "policy": policy, "value": value,
                                             "forecast": forecast, "kinematic": kinematic}, card)  # fmt: skip
    card.training["onnx_max_abs_error"] = errors
    card.training["seconds"]["export"] = round(time.monotonic() - t0, 1)
    card.training["seconds"]["total"] = round(time.monotonic() - started, 1)
    write_card(card, out)
    bad = {k: v for k, v in errors.items() if not v <= 1e-4}
    if bad:
        raise RuntimeError(f"ONNX export differs from PyTorch by more than 1e-4: {bad}")
    loss_curve_png(out / "egopose_curves.png", curves.series, curves.every, f"seed {a.seed}", twin="val_pose_error",
                   twin_label="val pose error", ylabel="loss / reward / error", log=False)  # fmt: skip
    torch.save({"encoder": enc.state_dict(), "regressor": reg.state_dict(), "policy": policy.state_dict(),
                "value": value.state_dict(), "forecast": forecast.state_dict(), "kinematic": kinematic.state_dict()},
               work / f"egopose-{a.seed}.pt")  # fmt: skip
    print(f"egopose: wrote {out} in {time.monotonic() - started:.0f} s; val {json.dumps(final_val)}", flush=True)
    return {"card": str(out / "egopose.json"), "val": final_val, "seconds": card.training["seconds"]}


def _seq_entry(s: EgoSequence) -> dict[str, Any]:
    return {"name": s.name, "frames": s.num_frames, "sha256": s.hash}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return p


def parse(argv: list[str] | None) -> EgoArgs:
    return from_namespace(parser().parse_args(argv))


if __name__ == "__main__":
    main()
