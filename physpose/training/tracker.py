"""A learned tracking policy (issue 22; DeepMimic's and PHC's recipe) trained by PPO on batches of humanoids.

One readable script in CleanRL's shape; what it steps is physpose.training.tracker_env.TrackingBatch:
- data: the motion library's clips of `clip_types` (train split to learn, val split to choose), at 30 Hz,
  looping clips repeated to 20 s; with `simulated`, also each clip as the data generator's ground truth moves
  (`simulated`: the expert's body at the 0.4 BW bound, held up by its residual where it needs to be); with
  `mirror`, also the left-right mirror image of each clip the library has none of (its right turns);
- reward: EgoPose's imitation reward in the heading frame plus `alive` per step, and with `root_weight` a term
  for the root staying on the reference's horizontally (the heading-frame terms do not see where the body is);
- policy: an MLP from the z-scored observation to the servo-target offsets' mean, a Gaussian of fixed `std`
  around it, its output layer starting at zero (the untrained policy is PD toward the reference); value: an
  MLP of the same width fitted on the returns;
- PPO (physpose.training.toolkit.ppo_update) on `envs` x `rollout_steps` control steps per iteration, GAE
  over them, a truncated episode bootstrapped from the value of the state it was cut in, a fall a terminal;
- observation normaliser: running estimates (physpose.policies.normalizer) until `norm_steps`, then frozen;
- val every `val_every` iterations: each val clip from its first frame for `val_seconds`, the mean action,
  falls per minute (a fall restarts the clip there) and the mean joint error; the iteration with the fewest
  falls (then the least joint error) is kept, among the checks of the current `val_seconds` (a longer val
  set later replaces the kept one);
- stops and resumes: physpose.training.checkpoint every `checkpoint_minutes`, at the sitting's end
  (`sitting_minutes`, `stop_after_steps`) and at the end of the budget; `--resume` goes on (the episodes in
  flight start over); `--export` with `--resume` writes the kept policy of a run in progress and stops;
- a curriculum stage is a new run from another's checkpoint (`init_from`: its policy, value and observation
  statistics, fresh optimisers), e.g. the clean-reference tracker trained on noisy references;
- at the end of the budget: the kept policy as ONNX (`tracker.onnx`: normalised-feature input folded in,
  feature -> action mean), `training.json` (the curve, the val history, samples, CPU time) and `curves.png`.
With `base="reference"` the residual force is not used at all: the policy keeps the body up with its own
joints; with `base="expert"` it corrects a priced-out expert whose residual is bounded by the card.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from physpose.errors import CheckpointError
from physpose.humanoid.dataset import MotionDataset
from physpose.humanoid.expert import track
from physpose.humanoid.model import Humanoid
from physpose.humanoid.motion import Motion
from physpose.humanoid.retarget import loop, mirror
from physpose.policies.normalizer import Normalizer, RunningNormalizer
from physpose.policies.onnx import OnnxNet
from physpose.policies.tracker import TrackerCard
from physpose.resources import data_dir
from physpose.training.checkpoint import Checkpointer, rng_state, set_rng_state
from physpose.training.toolkit import (
    Budget,
    Standardize,
    export_onnx,
    gaussian_log_prob,
    mlp,
    onnx_error,
    ppo_update,
    require_close,
)
from physpose.training.tracker_config import TrackerArgs
from physpose.training.tracker_env import EnvSettings, TrackingBatch

__all__ = ["NOT_THE_RUN", "clips", "env_settings", "main", "simulated", "validate"]

# arguments that do not shape what a run learns: a resumed run may change them (where it writes, how long it
# sits, how many processes plan the expert: the same plans either way)
NOT_THE_RUN = (
    "out",
    "checkpoint",
    "checkpoint_minutes",
    "resume",
    "sitting_minutes",
    "stop_after_steps",
    "minutes",
    "expert_workers",
    "data",
    "val_every",  # val only watches: a longer or more frequent val picks among more, it does not change the run
    "val_seconds",
    "export",
)

Array = NDArray[np.float64]


def clips(args: TrackerArgs, split: str, humanoid: Humanoid) -> list[Motion]:
    """The split's clips of `clip_types` at 30 Hz, looping ones repeated to at least 20 s (with `mirror`, also
    the mirror image of each that has none; with `simulated`, also each as the data generator moves it)."""
    ds = MotionDataset(data_dir(args.data))
    types = {t.strip() for t in args.clip_types.split(",") if t.strip()}
    out = []
    for info in ds.split(split):
        if info.type not in types:
            continue
        mo = ds.motion(info.key, humanoid)
        if mo.loop:
            mo = loop(mo, humanoid, int(np.ceil(20.0 / max(mo.duration, 1e-3))))
        if mo.num_frames >= 60:
            out.append(mo)
    if not out:
        raise FileNotFoundError(f"no {split} clips of types {sorted(types)} in {ds.root}")
    if args.mirror:
        names = {mo.name for mo in out}
        own = [mo for mo in out if not mo.name.endswith("_mirror") and f"{mo.name}_mirror" not in names]
        out += [mirror(mo, humanoid) for mo in own]
    return out + [simulated(mo) for mo in out] if args.simulated else out


def simulated(motion: Motion) -> Motion:
    """`motion` as the data generator's ground truth moves: physpose.sim.generate's physics pass (the expert at
    the default bound and price, resets in place), its qpos and qvel as a clip."""
    tracked = track(None, motion)
    return dataclasses.replace(motion, name=f"{motion.name} (simulated)", qpos=tracked.qpos, qvel=tracked.qvel)


def _gae(
    rewards: Array,
    values: Array,
    terminated: NDArray[np.bool_],
    truncated: NDArray[np.bool_],
    boot: Array,
    last: Array,
    gamma: float,
    lam: float,
) -> tuple[Array, Array]:
    """GAE over (T, B): a terminal step has no future; a truncated one's future is `boot`, and the
    advantage does not run across either (the row restarts)."""
    t_len = len(rewards)
    adv = np.zeros_like(rewards)
    run = np.zeros(rewards.shape[1])
    for t in reversed(range(t_len)):
        nxt = last if t == t_len - 1 else values[t + 1]
        nxt = np.where(truncated[t], boot[t], nxt)
        nxt = np.where(terminated[t], 0.0, nxt)
        delta = rewards[t] + gamma * nxt - values[t]
        cont = ~(terminated[t] | truncated[t])
        run = delta + gamma * lam * cont * run
        adv[t] = run
    return adv, adv + values


def _update(
    policy: nn.Module,
    value: nn.Module,
    opt: torch.optim.Optimizer,
    vopt: torch.optim.Optimizer,
    x: torch.Tensor,
    a: torch.Tensor,
    adv: Array,
    rt: torch.Tensor,
    args: TrackerArgs,
) -> float:
    """PPO's epochs over one batch, a value step on each minibatch; returns the last policy loss."""
    with torch.no_grad():
        old = gaussian_log_prob(a, policy(x), args.std)

    def value_step(idx: torch.Tensor, _loss: torch.Tensor) -> None:
        vloss = ((value(x[idx])[:, 0] - rt[idx]) ** 2).mean()
        vopt.zero_grad()
        vloss.backward()  # type: ignore[no-untyped-call]
        vopt.step()

    return ppo_update(
        lambda idx: gaussian_log_prob(a[idx], policy(x[idx]), args.std),
        old,
        adv,
        opt,
        epochs=args.epochs,
        batch=args.minibatch,
        max_grad_norm=1.0,
        after_step=value_step,
    )


def env_settings(args: TrackerArgs) -> EnvSettings:
    """The training environment's settings from the arguments."""
    return EnvSettings(
        envs=args.envs,
        horizon=args.horizon,
        action_scale=args.action_scale,
        init_noise=args.init_noise,
        alive=args.alive,
        threads=args.threads,
        expert_workers=args.expert_workers,
        ref_noise_m=args.ref_noise_m,
        ref_noise_rad=args.ref_noise_rad,
        ref_noise_rho=args.ref_noise_rho,
        ref_noise_velocity=args.ref_noise_velocity,
        root_weight=args.root_weight,
        base=args.base,
        expert_cost=args.expert_cost,
        yaw_omega=args.yaw_omega,
        xy_omega=args.xy_omega,
        bound_bw=args.bound_bw,
        bound_nm=args.bound_nm,
    )


def validate(
    policy: nn.Module, norm: Normalizer, humanoid: Humanoid, motions: list[Motion], args: TrackerArgs
) -> dict[str, float]:
    """Each val clip from its first frame for `val_seconds` under the mean action: falls per minute (a fall
    restarts the clip at its first frame) and the mean joint error (deg). A run with reference noise is
    also validated on the clips seen through its full noise (`noisy_falls_per_min`, and the rest so named)."""
    clean = _validate(policy, norm, humanoid, motions, args, noisy=False)
    if not (args.ref_noise_m > 0 or args.ref_noise_rad > 0):
        return clean
    noisy = _validate(policy, norm, humanoid, motions, args, noisy=True)
    return clean | {f"noisy_{k}": v for k, v in noisy.items()}


def _rank(v: dict[str, float]) -> tuple[float, float]:
    """What the kept iteration minimises: falls (clean plus noisy where validated on both), then joint error."""
    return (v["falls_per_min"] + v.get("noisy_falls_per_min", 0.0), v["joint_error_deg"])


def _validate(
    policy: nn.Module, norm: Normalizer, humanoid: Humanoid, motions: list[Motion], args: TrackerArgs, noisy: bool
) -> dict[str, float]:
    steps = round(args.val_seconds * 30)
    s = dataclasses.replace(  # the same base, on the clips from their first frames, in this process
        env_settings(args),
        envs=len(motions),
        horizon=steps,
        init_noise=0.0,
        alive=0.0,
        threads=1,
        random_start=False,
        expert_workers=0,
        ref_noise_m=args.ref_noise_m if noisy else 0.0,
        ref_noise_rad=args.ref_noise_rad if noisy else 0.0,
        ref_noise_full=True,  # every clip through the full noise (training draws its size per episode)
    )
    env = TrackingBatch(humanoid, motions, s, np.random.default_rng(0))
    falls, err, reward, force = 0, [], [], []
    try:
        obs = env.observe()
        for _ in range(steps):
            with torch.no_grad():
                a = policy(torch.as_tensor(norm(obs), dtype=torch.float32)).numpy()
            r = env.step(a)
            falls += int(r.terminated.sum())
            err.append(r.joint_error[~r.terminated])
            reward.append(r.reward[~r.terminated])
            force.append(r.force_bw)
            obs = env.observe()
    finally:
        env.close()
    minutes = steps * len(motions) / 30 / 60
    return {
        "falls_per_min": falls / minutes,
        "joint_error_deg": float(np.degrees(np.mean(np.concatenate(err)))),
        "reward": float(np.mean(np.concatenate(reward))),
        "residual_bw": float(np.mean(np.concatenate(force))),
    }


def _load_norm(running: RunningNormalizer, saved: dict[str, Any]) -> None:
    running.count, running.mean, running.m2 = saved["count"], np.asarray(saved["mean"]), np.asarray(saved["m2"])


def _export(policy: nn.Module, norm: Normalizer, out: Path, dim: int) -> dict[str, float]:
    net = nn.Sequential(Standardize(norm.mean, norm.std, norm.clip), policy)
    x = torch.randn(8, dim, dtype=torch.float32) * torch.as_tensor(norm.std, dtype=torch.float32) + torch.as_tensor(
        norm.mean, dtype=torch.float32
    )
    export_onnx(
        net, (x,), out / "tracker.onnx", ["feature"], ["action"], {"feature": {0: "batch"}, "action": {0: "batch"}}
    )
    with torch.no_grad():
        want = net(x)
    return require_close({"tracker": onnx_error(OnnxNet(out / "tracker.onnx"), {"feature": x}, {"action": want})})


def main(args: TrackerArgs | None = None) -> Path:
    args = args if args is not None else TrackerArgs()
    if args.quick:
        args.envs, args.rollout_steps, args.horizon, args.val_every, args.val_seconds = 8, 16, 40, 2, 1.0
        args.norm_steps = 256
    out = Path(args.out)  # made when the model is written (a sitting with its own --checkpoint leaves it alone)
    if args.export and not args.resume:
        raise ValueError("--export writes a checkpoint's kept policy: give --resume (and its --checkpoint)")
    torch.manual_seed(args.seed)
    torch.set_num_threads(max(1, args.threads))
    rng = np.random.default_rng(args.seed)
    h = Humanoid()
    train, val = clips(args, "train", h), clips(args, "val", h)
    env = TrackingBatch(h, train, env_settings(args), rng)
    obs = env.observe()
    dim, nu = obs.shape[1], h.model.nu
    policy = mlp(dim, nu, [args.hidden, args.hidden], zero_last=True)
    value = mlp(dim, 1, [args.hidden, args.hidden])
    opt = torch.optim.Adam(policy.parameters(), lr=args.lr)
    vopt = torch.optim.Adam(value.parameters(), lr=args.value_lr)
    running = RunningNormalizer(dim)
    run = {k: v for k, v in vars(args).items() if k not in NOT_THE_RUN}
    ck = Checkpointer(
        Path(args.checkpoint or out / "tracker.ckpt"),
        60 * args.checkpoint_minutes,
        60 * args.sitting_minutes,
        args.stop_after_steps,
    )
    st: dict[str, Any] = {"iteration": 0, "samples": 0, "spent": 0.0, "cpu": 0.0, "curve": [], "val": [], "best": None}
    if args.init_from and not args.resume:  # a new stage: the other run's networks, this run's arguments
        source = Checkpointer(Path(args.init_from)).load()
        try:
            policy.load_state_dict(source["policy"])
            value.load_state_dict(source["value"])
        except (KeyError, RuntimeError) as err:  # another width, observation or action size
            raise CheckpointError(f"{args.init_from}: not a tracker of this shape ({err})") from err
        _load_norm(running, source["norm"])
        print(f"starting from {args.init_from} ({source['state']['samples']} control steps there)", flush=True)
    if args.resume:
        defaults = {f.name: f.default for f in dataclasses.fields(TrackerArgs) if f.name not in NOT_THE_RUN}
        saved = ck.load(run, defaults)
        policy.load_state_dict(saved["policy"])
        value.load_state_dict(saved["value"])
        opt.load_state_dict(saved["opt"])
        vopt.load_state_dict(saved["vopt"])
        _load_norm(running, saved["norm"])
        set_rng_state(rng, saved["rng"])
        torch.set_rng_state(saved["torch_rng"])
        st = saved["state"]
        print(f"resumed at iteration {st['iteration']} ({st['samples']} control steps)", flush=True)
    budget = Budget(60 * args.minutes, st["spent"])
    t_wall = time.monotonic()
    if args.export:  # a sitting's kept policy, to measure it before the run is over
        env.close()
        return _finish(st, policy, dim, out, t_wall, args)
    cpu_mark = [time.process_time()]  # CPU time is added to the state at each save
    b, t_len = args.envs, args.rollout_steps

    def save() -> None:
        st["spent"] = budget.spent()
        st["cpu"] += time.process_time() - cpu_mark[0]
        cpu_mark[0] = time.process_time()
        ck.save(
            {
                "stage": "ppo",
                "run": run,
                "state": st,
                "policy": policy.state_dict(),
                "value": value.state_dict(),
                "opt": opt.state_dict(),
                "vopt": vopt.state_dict(),
                "rng": rng_state(rng),
                "torch_rng": torch.get_rng_state(),
                "norm": {"count": running.count, "mean": running.mean.tolist(), "m2": running.m2.tolist()},
            }
        )
        _plot(st, ck.path.with_suffix(".png"))  # the curves so far, beside the checkpoint

    try:
        while not budget.over():
            norm = running.frozen()
            bufs = {
                k: np.zeros((t_len, b, *shape))
                for k, shape in (("obs", (dim,)), ("act", (nu,)), ("rew", ()), ("val", ()), ("boot", ()))
            }
            term = np.zeros((t_len, b), dtype=bool)
            trunc = np.zeros((t_len, b), dtype=bool)
            lengths: list[int] = []
            for t in range(t_len):
                if st["samples"] < args.norm_steps:
                    running.update(obs)
                z = torch.as_tensor(norm(obs), dtype=torch.float32)
                with torch.no_grad():
                    mean = policy(z).numpy()
                    bufs["val"][t] = value(z).numpy()[:, 0]
                act = mean + args.std * rng.standard_normal(mean.shape)
                r = env.step(act)
                bufs["obs"][t], bufs["act"][t], bufs["rew"][t] = obs, act, r.reward
                term[t], trunc[t] = r.terminated, r.truncated
                if r.truncated.any():
                    with torch.no_grad():
                        zf = torch.as_tensor(norm(r.final_obs[r.truncated]), dtype=torch.float32)
                        bufs["boot"][t, r.truncated] = value(zf).numpy()[:, 0]
                lengths += r.episodes
                obs = env.observe()
                st["samples"] += b
            with torch.no_grad():
                last = value(torch.as_tensor(norm(obs), dtype=torch.float32)).numpy()[:, 0]
            adv, ret = _gae(bufs["rew"], bufs["val"], term, trunc, bufs["boot"], last, args.gamma, args.gae_lambda)
            x = torch.as_tensor(norm(bufs["obs"].reshape(-1, dim)), dtype=torch.float32)
            a = torch.as_tensor(bufs["act"].reshape(-1, nu), dtype=torch.float32)
            rt = torch.as_tensor(ret.reshape(-1), dtype=torch.float32)
            loss = _update(policy, value, opt, vopt, x, a, adv.reshape(-1), rt, args)
            st["iteration"] += 1
            ck.step()
            point = {
                "iteration": st["iteration"],
                "samples": st["samples"],
                "seconds": round(budget.spent(), 1),
                "reward": float(bufs["rew"].mean()),
                "falls_per_min": float(term.sum() / (term.size / 30 / 60)),
                "episode_steps": float(np.mean(lengths)) if lengths else float(t_len),
                "loss": loss,
            }
            st["curve"].append(point)
            line = (
                f"iteration {point['iteration']:5d}  {point['samples']:9d} steps  reward {point['reward']:.3f}  "
                f"falls/min {point['falls_per_min']:5.1f}  episode {point['episode_steps']:5.1f} steps"
            )
            if st["iteration"] % args.val_every == 0:
                v = validate(policy, norm, h, val, args) | {
                    "iteration": st["iteration"],
                    "samples": st["samples"],
                    "val_seconds": args.val_seconds,
                }
                st["val"].append(v)
                best = st["best"]  # one kept from a val of another length is not comparable: the new one replaces it
                if (
                    best is None
                    or best.get("val_seconds", TrackerArgs.val_seconds) != args.val_seconds
                    or _rank(v) < _rank(best)
                ):
                    st["best"] = v | {
                        "policy": {k: t.tolist() for k, t in policy.state_dict().items()},
                        "norm": norm.to_dict(),
                    }
                line += (
                    f"  | val falls/min {v['falls_per_min']:.1f}, joint error {v['joint_error_deg']:.2f} deg, "
                    f"residual {v['residual_bw']:.3f} BW"
                )
                if "noisy_falls_per_min" in v:
                    line += (
                        f"; noisy: falls/min {v['noisy_falls_per_min']:.1f}, joint error "
                        f"{v['noisy_joint_error_deg']:.2f} deg, residual {v['noisy_residual_bw']:.3f} BW"
                    )
            print(line, flush=True)
            if ck.due() or ck.sitting_over():
                save()
            if ck.sitting_over():
                print(f"stopped after {ck.steps} iterations this sitting; go on with --resume ({ck.path})", flush=True)
                return ck.path
        save()
    finally:
        env.close()
    return _finish(st, policy, dim, out, t_wall, args)


def _finish(st: dict[str, Any], policy: nn.Module, dim: int, out: Path, t_wall: float, args: TrackerArgs) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    best = st["best"]
    kept = None if best is None else {k: v for k, v in best.items() if k not in ("policy", "norm")}
    if best is not None:
        policy.load_state_dict({k: torch.as_tensor(v) for k, v in best["policy"].items()})
        norm = Normalizer.from_dict(best["norm"])
        errors = _export(policy, norm, out, dim)
        TrackerCard(
            base=args.base,
            expert_cost=args.expert_cost,
            yaw_omega=args.yaw_omega,
            xy_omega=args.xy_omega,
            bound_bw=args.bound_bw,
            bound_nm=args.bound_nm,
            action_scale=args.action_scale,
            feature_size=dim,
            files={"tracker": "tracker.onnx"},
            licence="Apache-2.0 (trained here on the motion library's clips; see ../shared/data/README.md for theirs)",
            training={
                "control_steps": st["samples"],
                "iterations": st["iteration"],
                "wall_seconds": round(st["spent"], 1),
                "cpu_seconds": round(st["cpu"], 1),
                "clip_types": args.clip_types,
                "seed": args.seed,
            },
            metrics=kept or {},
        ).save(out)
    else:
        errors = {}
    summary = {
        "iterations": st["iteration"],
        "control_steps": st["samples"],
        "wall_seconds": round(st["spent"], 1),
        "cpu_seconds": round(st["cpu"], 1),
        "kept": kept,
        "val": st["val"],
        "curve": st["curve"],
        "onnx_error": errors,
    }
    (out / "training.json").write_text(json.dumps(summary, indent=1) + "\n")
    _plot(st, out / "curves.png")
    print(f"wrote {out} ({st['samples']} control steps, {time.monotonic() - t_wall:.0f} s this sitting)", flush=True)
    return out


def _plot(st: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.5))
    c = st["curve"]
    if c:
        axes[0].plot([p["samples"] / 1e6 for p in c], [p["episode_steps"] for p in c], label="episode (steps)")
        axes[0].set_xlabel("million control steps")
        axes[0].set_ylabel("control steps between falls (train)")
    v = st["val"]
    if v:
        axes[1].plot([p["samples"] / 1e6 for p in v], [p["falls_per_min"] for p in v], "o-", label="clean")
        noisy = [p for p in v if "noisy_falls_per_min" in p]
        if noisy:
            axes[1].plot(
                [p["samples"] / 1e6 for p in noisy], [p["noisy_falls_per_min"] for p in noisy], "s-", label="noisy"
            )
            axes[1].legend()
        axes[1].set_xlabel("million control steps")
        axes[1].set_ylabel("val falls per minute")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
