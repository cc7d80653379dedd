"""EgoPose (thesis ch. 4 and 7) on the CPU: a causal video-conditioned controller for the simulated humanoid.

One readable script in CleanRL's shape. Stages, each on a wall-clock budget:
0. data: egocentric sequences rendered by physpose.sim from the walking and turning clips of the
   training split (mirrored, faster and slower, and concatenations of them), with the optical_flow node's
   own flow (physpose.egopose.sequences); fixed normalizers from them;
1. the visual encoder (CNN on the pooled flow + forward LSTM) trained with the state regressor head
   (MSE on the normalized heading-frame state, thesis §7.3.1 "initial state estimation"), with mirrored
   windows and flow gain as augmentation and early stopping on val; then frozen, and phi and the
   regressor's estimate precomputed for every frame (the thesis precomputes its CNN features the same way);
2. the motion database (the training sequences' simulated ground truth) and the matching weights,
   chosen on val (physpose.egopose.matching);
3. PPO on the policy network's correction of the controller's action (PD target offsets, residual
   wrench, meta-PD gains; zero at the start, so training starts from the controller) with the EgoPose
   reward (gamma 0.95) plus RFC's residual penalty, the value function fitted on the returns; the
   correction kept is the best on val (zero if none beats it);
4. the value function refitted on the kept controller's rollouts, with random pushes so it sees falls
   (the fail-safe of §7.3.3 reads it);
5. the kinematic recurrent baseline (ERD-like) for the forecasting table;
6. ONNX export, each network checked against PyTorch within 1e-4, and the model card;
7. the tracked mode's learned forecaster on the exported folder (physpose.training.ego_forecaster).
Why the policy is a correction of a motion-matching controller and not the thesis's policy from scratch,
and what was cut to fit 90 minutes on two cores, is in models/egopose/README.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor

from physpose.egopose.card import EgoCard, write_card
from physpose.egopose.matching import MotionDatabase
from physpose.egopose.sequences import EgoSequence
from physpose.flow import DEFAULT_FLOW
from physpose.humanoid.control import DEFAULT_BOUND
from physpose.humanoid.features import mirror_features
from physpose.humanoid.model import Humanoid
from physpose.policies.action import ActionSpace
from physpose.training.ego_config import EgoArgs, ForecasterArgs, add_arguments, from_namespace
from physpose.training.ego_data import Data, build_database, episode_specs, load_data, precompute, windows
from physpose.training.ego_eval import choose_matching, score, validate
from physpose.training.ego_forecaster import train_forecaster
from physpose.training.ego_nets import (
    FlowEncoder,
    KinematicBaseline,
    PolicyNet,
    StateRegressor,
    ValueNet,
    check_exports,
    export_all,
    numpy_policy,
    state_normalizer,
)
from physpose.training.ego_rollouts import Pools, Workers
from physpose.training.toolkit import (
    Budget,
    Curves,
    Stages,
    gae,
    gaussian_log_prob,
    loss_curve_png,
    minibatches,
    ppo_update,
    require_close,
)

Array = NDArray[np.float64]

# ----------------------------------------------------------------------------------------------
# 1. Arguments: EgoArgs lives in physpose.training.ego_config (no torch), so the CLI can list them.

# ----------------------------------------------------------------------------------------------
# 2. Data and normalizers, the episodes, the precomputed phi and the motion database: physpose.training.ego_data

# ----------------------------------------------------------------------------------------------
# 3. Stage 1: encoder + state regressor


def train_encoder(
    a: EgoArgs, data: Data, curves: Curves, rng: np.random.Generator
) -> tuple[FlowEncoder, StateRegressor, dict[str, Any]]:
    norm = state_normalizer(data.state_mean, data.state_std)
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
            if budget.over():
                break
        enc.eval()
        with torch.no_grad():
            v = float(((reg.normalized(enc(vf)[1]) - vz)[:, burn:] ** 2).mean())
        curves.point("encoder", "val_mse", v)
        if v < best:
            best, best_state, since = (
                v,
                (
                    {k: t.clone() for k, t in enc.state_dict().items()},
                    {k: t.clone() for k, t in reg.state_dict().items()},
                ),
                0,
            )
        else:
            since += 1
        sys.stderr.write(
            f"\rencoder step {step} train {loss.item():.4f} val {v:.4f} (best {best:.4f}) "
            f"{budget.fraction() * 100:.0f}%"
        )
        sys.stderr.flush()
        if since >= a.patience:
            print(f"\nencoder: val has not improved for {since} checks ({50 * since} steps): stopping", flush=True)
            break
    sys.stderr.write("\n")
    assert best_state is not None
    enc.load_state_dict(best_state[0])
    reg.load_state_dict(best_state[1])
    print(f"encoder: {step} steps, best val state MSE (normalized) {best:.4f}", flush=True)
    info = {"steps": step, "batch_windows": batch, "window": length, "best_val_state_mse": round(best, 5)}
    return enc, reg, info


# ----------------------------------------------------------------------------------------------
# 4. Rollouts: the workers in physpose.training.ego_rollouts, the policy's numpy copy in ego_nets, validation
# and the choice of the matching weights in physpose.training.ego_eval

# ----------------------------------------------------------------------------------------------
# 5. PPO on the correction, with the value function; the fail-safe's value


def advantages(
    res: list[dict[str, Any]], values: list[Array], finals: Array, gamma: float, lam: float
) -> tuple[Array, Array]:
    """(advantages, returns) by GAE per episode (physpose.training.toolkit.gae): a fall is terminal, an
    episode cut at its horizon bootstraps from the value of its final state."""
    out = [
        gae(r["reward"], v, 0.0 if r["failure"] is not None else float(vf), gamma, lam)
        for r, v, vf in zip(res, values, finals, strict=True)
    ]
    return np.concatenate([o[0] for o in out]), np.concatenate([o[1] for o in out])


@torch.no_grad()
def value_of(value: ValueNet, states: Array, phi: NDArray[np.float32]) -> Array:
    out: Array = value(torch.tensor(states, dtype=torch.float32), torch.tensor(phi)).numpy()[:, 0].astype(np.float64)
    return out


def fit_value(value: ValueNet, opt: torch.optim.Optimizer, x: Tensor, p: Tensor, ret: Tensor, epochs: int) -> float:
    loss = torch.zeros(())
    for _ in range(epochs):
        for idx in minibatches(x.shape[0], 1024):
            loss = ((value(x[idx], p[idx])[:, 0] - ret[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
    return float(loss.item())


def rollout_arrays(
    res: list[dict[str, Any]], phi: list[NDArray[np.float32]], la: int, value: ValueNet
) -> tuple[list[NDArray[np.float32]], list[Array], Array]:
    """Per episode: the phi each step read, the values of its states; the values of the final states."""
    ph = [phi[r["seq"]][r["frame"] + 1 + la] for r in res]
    values = [value_of(value, r["state"], p) for r, p in zip(res, ph, strict=True)]
    last = [phi[r["seq"]][min(r["final_frame"] + 1 + la, len(phi[r["seq"]]) - 1)] for r in res]
    finals = value_of(value, np.stack([r["final_state"] for r in res]), np.stack(last))
    return ph, values, finals


def _log_prob(policy: PolicyNet, x: Tensor, p: Tensor, act: Tensor, std: Tensor, idx: Tensor) -> Tensor:
    return gaussian_log_prob(act[idx], policy(x[idx], p[idx]), std)


PPO_STD = 0.05  # std of the Gaussian correction (normalized action units: 0.05 rad-scale target offsets)


def ppo(
    a: EgoArgs,
    data: Data,
    workers: Pools,
    phi: list[NDArray[np.float32]],
    policy: PolicyNet,
    curves: Curves,
    rng: np.random.Generator,
) -> tuple[PolicyNet, ValueNet, dict[str, Any]]:
    value = ValueNet(state_normalizer(data.state_mean, data.state_std))
    vopt = torch.optim.Adam(value.net.parameters(), lr=a.value_lr)
    popt = torch.optim.Adam(policy.net.parameters(), lr=a.ppo_lr)
    std = np.full(policy.action_size, PPO_STD)
    std_t = torch.tensor(std, dtype=torch.float32)
    start_val = validate(workers, policy, data, a)
    best = (score(start_val), {k: t.clone() for k, t in policy.state_dict().items()}, "the controller alone")
    log: dict[str, Any] = {"start_val": start_val, "iterations": []}
    budget = Budget(60 * a.ppo_minutes)
    it = 0
    while a.ppo_minutes > 0 and not budget.over():
        it += 1
        t0 = time.monotonic()
        specs = episode_specs("ppo", data.train, a.ppo_steps, a.horizon, rng, a.look_ahead)
        res = workers.run(specs, {"policy": numpy_policy(policy), "std": std})
        ph, values, finals = rollout_arrays(res, phi, a.look_ahead, value)
        adv, ret = advantages(res, values, finals, a.gamma, a.gae_lambda)
        x = torch.tensor(np.concatenate([r["state"] for r in res]), dtype=torch.float32)
        p = torch.tensor(np.concatenate(ph))
        act = torch.tensor(np.concatenate([r["action"] for r in res]), dtype=torch.float32)
        ret_t = torch.tensor(ret, dtype=torch.float32)
        with torch.no_grad():
            old = gaussian_log_prob(act, policy(x, p), std_t)
        vloss = fit_value(value, vopt, x, p, ret_t, 3 if it > 2 else 10)
        if it > 2:  # the value first (a warm start), then the policy
            ppo_update(partial(_log_prob, policy, x, p, act, std_t), old, adv, popt, batch=2048)
        rew = float(np.concatenate([r["reward"] for r in res]).mean())
        falls = sum(r["failure"] is not None for r in res)
        curves.point("ppo", "reward_per_step", rew)
        curves.point("ppo", "value_mse", vloss)
        row: dict[str, Any] = {
            "iteration": it,
            "reward_per_step": round(rew, 4),
            "falls": falls,
            "episodes": len(res),
            "value_mse": round(vloss, 4),
            "seconds": round(time.monotonic() - t0, 1),
        }
        if it > 2 and it % 3 == 0:
            v = validate(workers, policy, data, a)
            row["val"] = v
            curves.point("ppo", "val_pose_error", v["pose_error"])
            if score(v) < best[0]:
                best = (score(v), {k: t.clone() for k, t in policy.state_dict().items()}, f"ppo iteration {it}")
        log["iterations"].append(row)
        shown = ""
        if "val" in row:
            shown = f", val pose error {row['val']['pose_error']:.4f} falls {row['val']['falls']:.0f}"
        print(
            f"ppo {it}: reward/step {rew:.3f}, {falls}/{len(res)} fell, value MSE {vloss:.3f}{shown} "
            f"({row['seconds']} s, {budget.fraction() * 100:.0f}% of budget)",
            flush=True,
        )
    policy.load_state_dict(best[1])
    log["kept"] = best[2]
    print(f"ppo: kept {best[2]} (val score {best[0]:.4f})", flush=True)
    return policy, value, log


def fit_failsafe_value(
    a: EgoArgs,
    data: Data,
    workers: Pools,
    phi: list[NDArray[np.float32]],
    policy: PolicyNet,
    value: ValueNet,
    curves: Curves,
    rng: np.random.Generator,
) -> dict[str, Any]:
    """The value of the kept controller, with pushes so that falling states are in its data."""
    opt = torch.optim.Adam(value.net.parameters(), lr=a.value_lr)
    budget = Budget(60 * a.value_minutes)
    log: dict[str, Any] = {"iterations": []}
    while not budget.over():
        specs = episode_specs("value", data.train, a.ppo_steps, a.horizon, rng, a.look_ahead, push_prob=0.5)
        res = workers.run(specs, {"policy": numpy_policy(policy)})
        ph, values, finals = rollout_arrays(res, phi, a.look_ahead, value)
        _, ret = advantages(res, values, finals, a.gamma, 1.0)
        x = torch.tensor(np.concatenate([r["state"] for r in res]), dtype=torch.float32)
        loss = fit_value(value, opt, x, torch.tensor(np.concatenate(ph)), torch.tensor(ret, dtype=torch.float32), 4)
        falls = sum(r["failure"] is not None for r in res)
        curves.point("value", "value_mse", loss)
        log["iterations"].append({"value_mse": round(loss, 4), "falls": falls, "episodes": len(res)})
        print(f"value: MSE {loss:.4f}, {falls}/{len(res)} pushed episodes fell", flush=True)
    return log


def calibrate_fail_safe(
    a: EgoArgs, data: Data, val_pool: Workers, val_phi: list[NDArray[np.float32]], policy: PolicyNet, value: ValueNet
) -> tuple[float, int, dict[str, Any]]:
    """kappa and the low frames in a row of the value fail-safe, on val (physpose.policies.failsafe.calibrate,
    SimPoE's too): the rule runs over the values of pushed and unpushed val episodes; a firing within 1.5 s
    before a fall detects it, any other is a false alarm; the best of detections - false alarms wins. The
    card cannot say "off" (EgoPose's kappa is in (0, 1)): a rule that is not accepted (no more detections
    than false alarms) is still written, with a warning, and the calibration records `accepted`."""
    from physpose.policies.failsafe import calibrate

    specs = episode_specs(
        "value",
        data.val,
        a.val_episodes * 2 * a.horizon,
        a.horizon,
        np.random.default_rng(7),
        a.look_ahead,
        push_prob=0.5,
    )
    res = val_pool.run(specs, {"policy": numpy_policy(policy)})
    _, values, _ = rollout_arrays(res, val_phi, a.look_ahead, value)
    falls = sum(r["failure"] is not None for r in res)
    best, rows = calibrate([(list(v), r["failure"] is not None) for r, v in zip(res, values, strict=True)])
    print(
        f"fail-safe: {falls} of {len(res)} val episodes fell; kappa {best['kappa']}, {best['consecutive']} "
        f"frame(s): {best['detected']} detected, {best['false_alarms']} false alarms"
        + ("" if best["accepted"] else " (not better than none: run ego_pose with fail_safe: off)"),
        flush=True,
    )
    info = {"episodes": len(res), "falls": falls, "accepted": best["accepted"], "candidates": rows}
    return float(best["kappa"]), int(best["consecutive"]), info


# ----------------------------------------------------------------------------------------------
# 6. The kinematic baseline


def train_kinematic(
    a: EgoArgs, data: Data, card: EgoCard, curves: Curves, rng: np.random.Generator
) -> KinematicBaseline:
    norm = state_normalizer(data.state_mean, data.state_std)
    net = KinematicBaseline(norm)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    past, fut = card.forecast_context_frames, card.forecast_steps
    budget = Budget(60 * a.kinematic_minutes)
    while not budget.over():
        for _ in range(20):
            budget.schedule(opt, 1e-3)
            starts = windows(data.train, past + fut, 32, rng)
            z = torch.tensor(
                np.stack([data.train[i].features[s : s + past + fut] for i, s in starts]), dtype=torch.float32
            )
            noisy = z[:, :past] + 0.05 * torch.randn_like(z[:, :past]) * norm.std  # ERD: noisy input in training
            loss = ((net.rollout(noisy, fut) - norm(z[:, past:])) ** 2).mean()
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            curves.add("kinematic", future_mse=loss.item())
    curves.flush("kinematic")
    return net


# ----------------------------------------------------------------------------------------------
# 7. Export, checks, card


def main(argv: list[str] | None = None, args: EgoArgs | None = None) -> dict[str, Any]:
    a = args or parse(argv)
    if a.quick:
        a = dataclasses.replace(
            a,
            encoder_minutes=min(a.encoder_minutes, 0.06),
            horizon=60,
            ppo_minutes=min(a.ppo_minutes, 0.08),
            ppo_steps=600,
            value_minutes=min(a.value_minutes, 0.05),
            kinematic_minutes=0.03,
            forecaster_minutes=0.04,
            val_episodes=2,
            window=40,
        )
    stages = Stages(a.seed, a.threads)
    rng = stages.rng
    out, work = Path(a.out), Path(a.work)
    curves = Curves(every=25)
    data = load_data(a)
    h = Humanoid()
    space = ActionSpace(np.zeros(h.model.nu), np.full(h.model.nu, 0.05), DEFAULT_BOUND, h.weight, h.substeps)
    card = EgoCard(flow=DEFAULT_FLOW, action=space, look_ahead=a.look_ahead)
    stages.done("data")

    enc, reg, encoder_log = train_encoder(a, data, curves, rng)
    run_dir = work / f"run-{a.seed}"
    precompute(enc, reg, data.train, run_dir)
    precompute(enc, reg, data.val, run_dir / "val")
    out.mkdir(parents=True, exist_ok=True)
    db_path = out / card.database
    build_database(data, db_path)
    stages.done("encoder")

    phi = [np.load(run_dir / f"{s.name}.phi.npy") for s in data.train]
    train_pool = Workers(data.train_paths, run_dir, db_path, card, a.jobs)
    val_pool = Workers(data.val_paths, run_dir / "val", db_path, card, a.jobs)
    workers = Pools(train_pool, val_pool)
    policy = PolicyNet(state_normalizer(data.state_mean, data.state_std), space.size)
    try:
        stages.restart()
        card.match, match_log = choose_matching(a, data, workers, policy)
        train_pool.close()
        val_pool.close()
        train_pool = Workers(data.train_paths, run_dir, db_path, card, a.jobs)  # the workers' card: the chosen match
        val_pool = Workers(data.val_paths, run_dir / "val", db_path, card, a.jobs)
        workers = Pools(train_pool, val_pool)
        stages.done("matching")
        policy, value, ppo_log = ppo(a, data, workers, phi, policy, curves, rng)
        stages.done("ppo")
        value_log = fit_failsafe_value(a, data, workers, phi, policy, value, curves, rng)
        val_phi = [np.load(run_dir / "val" / f"{s.name}.phi.npy") for s in data.val]
        card.fail_safe_kappa, card.fail_safe_consecutive, value_log["calibration"] = calibrate_fail_safe(
            a, data, val_pool, val_phi, policy, value
        )
        stages.done("value")
        kinematic = train_kinematic(a, data, card, curves, rng)
        stages.done("kinematic")
        final_val = validate(workers, policy, data, a)
    finally:
        train_pool.close()
        val_pool.close()

    t0 = time.monotonic()
    grid = (DEFAULT_FLOW.grid_height, DEFAULT_FLOW.grid_width)
    card.files = export_all(out, enc, reg, policy, value, kinematic, grid, card.forecast_context_frames)
    card.training = {
        "arguments": dataclasses.asdict(a),
        "sequences": {"train": [_seq_entry(s) for s in data.train], "val": [_seq_entry(s) for s in data.val]},
        "frames": {"train": sum(s.num_frames for s in data.train), "val": sum(s.num_frames for s in data.val)},
        "database_frames": int(MotionDatabase.load(db_path).size),
        "state_mean": data.state_mean.tolist(),
        "state_std": data.state_std.tolist(),
        "flow_std": data.flow_std.tolist(),
        "encoder": encoder_log,
        "matching": match_log,
        "ppo": ppo_log,
        "value": value_log,
        "seconds": stages.seconds,
        "curves": curves.series,
        "curve_every": curves.every,
    }
    card.metrics = {"val": final_val}
    write_card(card, out)
    nets = {"encoder": enc, "regressor": reg, "policy": policy, "value": value, "kinematic": kinematic}
    errors = check_exports(out, nets, card)
    card.training["onnx_max_abs_error"] = errors
    card.training["seconds"]["export"] = round(time.monotonic() - t0, 1)
    card.training["seconds"]["total"] = round(time.monotonic() - stages.started, 1)
    write_card(card, out)
    require_close(errors)
    loss_curve_png(
        out / "egopose_curves.png",
        curves.series,
        curves.every,
        f"seed {a.seed}",
        twin="val_pose_error",
        twin_label="val pose error",
        ylabel="loss / reward / error",
        log=False,
    )
    forecaster = ForecasterArgs(
        models=str(out),
        data=a.data,
        work=a.work,
        seed=a.seed,
        threads=a.threads,
        minutes=a.forecaster_minutes,
        members=2 if a.quick else ForecasterArgs.members,
        val_every=30 if a.quick else ForecasterArgs.val_every,
    )
    train_forecaster(forecaster, data.train, data.val)
    torch.save({k: n.state_dict() for k, n in nets.items()}, work / f"egopose-{a.seed}.pt")
    print(f"egopose: wrote {out} in {time.monotonic() - stages.started:.0f} s; val {json.dumps(final_val)}", flush=True)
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
