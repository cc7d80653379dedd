"""SimPoE (thesis ch. 5) on the CPU: the kinematic refinement unit and the control generation unit.

One readable script in CleanRL's shape. Stages, each on a wall-clock budget:
0. data: the training split's motions (physpose.egopose.sequences.EGO_SEQUENCES["train"]: clips, mirrors,
   speed changes, concatenations) followed physically by the expert and seen by `cameras` randomised
   third-person cameras each (physpose.simpoe.training_data; no images: only the keypoints' projection); val: the
   val split's sequences with one camera each. Keypoints: the exact projection plus the detector-like
   noise fitted to BlazePose's errors (physpose.simpoe.noise), a seed per view;
1. KinPose (physpose.simpoe.kinfit) on every view: the refinement unit's input;
2. the refinement unit, pretrained with supervised learning (thesis §5.4 "Other details": MSE on the
   refined pose): n rounds, each training on the features of the iterates that the unit produced so far
   (the gradient feature of every iterate depends on the unit before it), each update trained to remove
   `refine_alpha` of the pose error left; the normaliser's running estimates frozen after round 0;
3. imitation of the expert (DAgger): rollouts of the estimator with the current policy; at every control
   step the label is the correction that turns the expert's action toward the refined fit into the
   expert's action toward the ground truth, from the same simulated state; the correction network is
   fitted by MSE on the aggregate; the round kept is the best on val (round 0: no correction);
4. PPO with SimPoE's multiplicative reward (Eq. 5.2-5.6) on the kept policy, a Gaussian of fixed std
   around its mean; the value network fitted on the returns; the policy kept is the best on val;
5. ONNX export, each network checked against the numpy copy within 1e-4, and the model card.
Val picks every choice (round, PPO iteration); the test split is never read here (`physpose eval body`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from physpose.humanoid.control import DEFAULT_BOUND
from physpose.humanoid.kinematics import body_positions
from physpose.humanoid.metrics import mpjpe
from physpose.humanoid.model import Humanoid
from physpose.policies.action import ActionSpace
from physpose.policies.normalizer import Normalizer, RunningNormalizer
from physpose.simpoe.card import SimpoeCard, write_card
from physpose.simpoe.features import (
    CONTROL_FEATURES,
    REFINE_FEATURES,
    REFINE_OUTPUT,
    apply_update,
    pose_update,
    refine_features,
)
from physpose.simpoe.kinfit import KinematicFit
from physpose.simpoe.training_data import BodySequence
from physpose.training.simpoe_config import SimpoeArgs, add_arguments, from_namespace
from physpose.training.simpoe_data import Data, View, kinpose_all, load_data, train_specs, val_specs
from physpose.training.simpoe_eval import calibrate_fail_safe, check_exports, export, score, summarize
from physpose.training.simpoe_rollouts import Rollouts, init_worker
from physpose.training.toolkit import (
    Budget,
    Curves,
    NumpyMlp,
    fit_mse,
    gae,
    gaussian_log_prob,
    linear_layers,
    loss_curve_png,
    mlp,
    ppo_update,
    require_close,
)

Array = NDArray[np.float64]

# The networks: two hidden ReLU layers of `hidden` (physpose.training.toolkit.mlp); the refinement and the
# correction start at zero (no update, no correction: training starts from KinPose and the expert).

# ----------------------------------------------------------------------------------------------
# 1. Data and KinPose: physpose.training.simpoe_data
# 2. The refinement unit


class RefineTrainer:
    """Features, labels and updates of the refinement unit over every view (numpy, main process)."""

    def __init__(self, a: SimpoeArgs, data: Data, fits: dict[View, tuple[Array, Array]]) -> None:
        self.a, self.data, self.h = a, data, Humanoid()
        self.fitters: dict[View, KinematicFit] = {}
        for key in fits:
            seq = self.seq(key)
            view = seq.views[key[2]]
            self.fitters[key] = KinematicFit(self.h, view.names, view.calibration, view.ground)
        self.kp = {k: v[1] for k, v in fits.items()}
        self.q0 = {k: v[0] for k, v in fits.items()}

    def seq(self, key: View) -> BodySequence:
        return (self.data.train if key[0] == "train" else self.data.val)[key[1]]

    def frames(self, key: View) -> NDArray[np.int64]:
        seq = self.seq(key)
        ok = ~(seq.failing | seq.resets)
        idx = np.flatnonzero(ok)
        return idx[:: self.a.refine_stride] if key[0] == "train" else idx

    def features(self, key: View, q: Array, idx: NDArray[np.int64]) -> tuple[Array, Array]:
        fit, seq = self.fitters[key], self.seq(key)
        z = np.array([refine_features(fit, q[k], self.kp[key][k]) for k in idx])
        y = np.array([self.a.refine_alpha * pose_update(self.h, q[k], seq.qpos[k]) for k in idx])
        return z.reshape(-1, REFINE_FEATURES), y.reshape(-1, REFINE_OUTPUT)

    def step(
        self, key: View, q: Array, idx: NDArray[np.int64], unit: NumpyMlp, norm: Normalizer, scale: Array
    ) -> Array:
        fit = self.fitters[key]
        out = q.copy()
        for k in idx:
            z = refine_features(fit, q[k], self.kp[key][k])
            out[k] = apply_update(self.h, fit, q[k], unit(norm(z)) * scale)
        return out

    def val_mpjpe(self, qs: dict[View, Array]) -> float:
        errs, counts = [], []
        for key, q in qs.items():
            if key[0] != "val":
                continue
            idx = self.frames(key)
            errs.append(mpjpe(body_positions(self.h, q[idx]), self.seq(key).body_positions[idx]))
            counts.append(len(idx))
        return float(np.average(errs, weights=counts))


def train_refinement(
    a: SimpoeArgs,
    data: Data,
    fits: dict[View, tuple[Array, Array]],
    curves: Curves,
) -> tuple[nn.Sequential, Normalizer, Array, dict[str, Any]]:
    rt = RefineTrainer(a, data, fits)
    budget = Budget(60 * a.refine_minutes)
    net = mlp(REFINE_FEATURES, REFINE_OUTPUT, (a.hidden, a.hidden), zero_last=True)
    q = dict(rt.q0)
    idx = {k: rt.frames(k) for k in q}
    zs, ys = [], []
    norm: Normalizer | None = None
    scale = np.ones(REFINE_OUTPUT)
    kin_val = rt.val_mpjpe(rt.q0)
    info: dict[str, Any] = {"rounds": [], "kinpose_val_mpjpe_mm": round(kin_val, 2)}
    for r in range(a.iterations):
        t0 = time.monotonic()
        feats = [rt.features(k, q[k], idx[k]) for k in q if k[0] == "train"]
        z = np.concatenate([f[0] for f in feats])
        y = np.concatenate([f[1] for f in feats])
        if norm is None:  # the running estimates of round 0, frozen (the features of later rounds shrink)
            running = RunningNormalizer(REFINE_FEATURES)
            running.update(z)
            norm = running.frozen()
            scale = np.maximum(y.std(0), 1e-4)
        zs.append(norm(z))
        ys.append(y / scale)
        left = Budget(max(budget.seconds - (time.monotonic() - budget.start), 1.0) / (a.iterations - r))
        mse = fit_mse(net, np.concatenate(zs), np.concatenate(ys), 30, 1e-3, left, curves, "refine")
        unit = NumpyMlp(linear_layers(net))
        q = {k: rt.step(k, q[k], idx[k], unit, norm, scale) for k in q}
        v = rt.val_mpjpe(q)
        curves.point("refine", "val", v)
        info["rounds"].append(
            {
                "samples": int(sum(len(x) for x in zs)),
                "train_mse": round(mse, 5),
                "val_mpjpe_mm_after": round(v, 2),
                "seconds": round(time.monotonic() - t0, 1),
            }
        )
        print(
            f"refine round {r}: {sum(len(x) for x in zs)} samples, mse {mse:.4f}, val MPJPE after round "
            f"{v:.1f} mm (KinPose {kin_val:.1f})",
            flush=True,
        )
    assert norm is not None
    # what inference does: the final unit applied n times from KinPose
    unit = NumpyMlp(linear_layers(net))
    qf = dict(rt.q0)
    for _ in range(a.iterations):
        qf = {k: rt.step(k, qf[k], idx[k], unit, norm, scale) for k in qf if k[0] == "val"}
    info["val_mpjpe_mm"] = round(rt.val_mpjpe(qf), 2)
    print(
        f"refine: val MPJPE {info['val_mpjpe_mm']:.1f} mm after {a.iterations} iterations of the final unit "
        f"(KinPose {kin_val:.1f})",
        flush=True,
    )
    return net, norm, scale, info


# ----------------------------------------------------------------------------------------------
# 3. DAgger, PPO (the episodes: physpose.training.simpoe_data; the val score, the fail-safe's calibration
# and the export: physpose.training.simpoe_eval)


def nets_for(
    space: ActionSpace,
    refine: tuple[nn.Sequential, Normalizer, Array],
    control_norm: Normalizer,
    control: nn.Sequential | None,
    value: nn.Sequential | None,
    iterations: int,
) -> dict[str, Any]:
    return {
        "space": space,
        "refine_norm": refine[1],
        "update_scale": refine[2],
        "refine": linear_layers(refine[0]),
        "control_norm": control_norm,
        "control": None if control is None else linear_layers(control),
        "value": None if value is None else linear_layers(value),
        "iterations": iterations,
    }


def imitation(
    a: SimpoeArgs,
    data: Data,
    ro: Rollouts,
    space: ActionSpace,
    refine: tuple[nn.Sequential, Normalizer, Array],
    curves: Curves,
    rng: np.random.Generator,
) -> tuple[nn.Sequential, Normalizer, dict[str, Any]]:
    budget = Budget(60 * a.imitation_minutes)
    dummy = Normalizer(np.zeros(CONTROL_FEATURES), np.ones(CONTROL_FEATURES))
    net = mlp(CONTROL_FEATURES, space.size, (a.hidden, a.hidden), zero_last=True)
    norm: Normalizer | None = None
    feats, labels = [], []
    info: dict[str, Any] = {"rounds": []}
    best: tuple[float, dict[str, Any] | None, dict[str, float]] = (np.inf, None, {})
    for r in range(a.dagger_rounds):
        t0 = time.monotonic()
        nets = nets_for(space, refine, norm or dummy, None if r == 0 else net, None, a.iterations)
        res = ro.run(train_specs(a, data, a.dagger_steps, rng), nets)
        f = np.concatenate([x["feature"] for x in res if "feature" in x])
        y = np.concatenate([x["label"] for x in res if "label" in x])
        if norm is None:
            running = RunningNormalizer(CONTROL_FEATURES)
            running.update(f)
            norm = running.frozen()
        # the policy as it rolled out this round, measured on val (round 0: the expert, refined targets)
        v = summarize(
            ro.run(val_specs(a, data), nets_for(space, refine, norm, None if r == 0 else net, None, a.iterations))
        )
        curves.point("imitation", "val", v["mpjpe_mm"])
        if score(v) < best[0]:
            best = (score(v), None if r == 0 else {k: t.clone() for k, t in net.state_dict().items()}, v)
        feats.append(norm(f))
        labels.append(y)
        left = Budget(max(budget.seconds - (time.monotonic() - budget.start), 1.0) / max(a.dagger_rounds - r, 1))
        mse = fit_mse(
            net, np.concatenate(feats), np.concatenate(labels), a.dagger_epochs, 3e-4, left, curves, "imitation"
        )
        train_mp = float(1000 * np.concatenate([x["mpjpe"] for x in res if "mpjpe" in x]).mean())
        info["rounds"].append(
            {
                "steps": len(f),
                "train_mpjpe_mm": round(train_mp, 2),
                "mse": round(mse, 5),
                "val_before_fit": {k: round(x, 3) for k, x in v.items()},
                "seconds": round(time.monotonic() - t0, 1),
            }
        )
        print(
            f"dagger round {r}: {len(f)} steps (train MPJPE {train_mp:.1f} mm), mse {mse:.4f}; val of the "
            f"policy that rolled out: MPJPE {v['mpjpe_mm']:.1f} mm, failures {v['failures']:.0f}",
            flush=True,
        )
        if budget.over():
            break
    assert norm is not None
    v = summarize(ro.run(val_specs(a, data), nets_for(space, refine, norm, net, None, a.iterations)))
    curves.point("imitation", "val", v["mpjpe_mm"])
    print(f"dagger final: val MPJPE {v['mpjpe_mm']:.1f} mm, failures {v['failures']:.0f}", flush=True)
    if score(v) < best[0]:
        best = (score(v), {k: t.clone() for k, t in net.state_dict().items()}, v)
    if best[1] is None:
        print("imitation: no correction beat the expert on val: the correction is kept at zero", flush=True)
        net = mlp(CONTROL_FEATURES, space.size, (a.hidden, a.hidden), zero_last=True)
    else:
        net.load_state_dict(best[1])
    info["kept_val"] = {k: round(x, 3) for k, x in best[2].items()}
    info["kept"] = "zero correction" if best[1] is None else "DAgger"
    return net, norm, info


def advantages(
    res: list[dict[str, Any]], value: nn.Sequential, norm: Normalizer, gamma: float, lam: float
) -> tuple[Array, Array]:
    """(advantages, returns) by GAE per episode (physpose.training.toolkit.gae): a failure is terminal; an
    episode cut at its horizon bootstraps from the value of the state it stopped in (the rollout's
    `final_feature`), one that ran out of sequence from the value of its last state (the nearest there is)."""
    adv, ret = [], []
    with torch.no_grad():
        for r in res:
            v = value(torch.tensor(norm(r["feature"]), dtype=torch.float32))[:, 0].numpy().astype(np.float64)
            if r["failure"]:
                last = 0.0
            elif "final_feature" in r:
                last = float(value(torch.tensor(norm(r["final_feature"])[None], dtype=torch.float32))[0, 0])
            else:
                last = float(v[-1])
            a_, r_ = gae(r["reward"], v, last, gamma, lam)
            adv.append(a_)
            ret.append(r_)
    return np.concatenate(adv), np.concatenate(ret)


def ppo_epochs(
    a: SimpoeArgs,
    res: list[dict[str, Any]],
    norm: Normalizer,
    policy: nn.Sequential,
    value: nn.Sequential,
    opts: tuple[torch.optim.Optimizer, torch.optim.Optimizer],
    curves: Curves,
) -> int:
    """One rollout's PPO update (physpose.training.toolkit.ppo_update: 4 epochs of minibatches of 512, the
    gradient norm clipped at 0.5), the value stepped on each of the policy's minibatches; returns the steps."""
    adv, ret = advantages(res, value, norm, a.gamma, a.gae_lambda)
    f = torch.tensor(np.concatenate([norm(r["feature"]) for r in res]), dtype=torch.float32)
    act = torch.tensor(np.concatenate([r["applied"] for r in res]), dtype=torch.float32)
    with torch.no_grad():
        old_logp = gaussian_log_prob(act, policy(f), a.ppo_std)
    ret_t = torch.tensor(ret, dtype=torch.float32)

    def value_step(idx: torch.Tensor, pl: torch.Tensor) -> None:
        vl = ((value(f[idx])[:, 0] - ret_t[idx]) ** 2).mean()
        opts[1].zero_grad()
        vl.backward()  # type: ignore[no-untyped-call]
        opts[1].step()
        curves.add("ppo", policy_loss=abs(pl.item()), value_loss=vl.item())

    ppo_update(
        lambda idx: gaussian_log_prob(act[idx], policy(f[idx]), a.ppo_std),
        old_logp,
        adv,
        opts[0],
        batch=512,
        max_grad_norm=0.5,
        after_step=value_step,
    )
    return len(f)


def ppo(
    a: SimpoeArgs,
    data: Data,
    ro: Rollouts,
    space: ActionSpace,
    refine: tuple[nn.Sequential, Normalizer, Array],
    norm: Normalizer,
    policy: nn.Sequential,
    curves: Curves,
    rng: np.random.Generator,
) -> tuple[nn.Sequential, nn.Sequential, dict[str, Any]]:
    value = mlp(CONTROL_FEATURES, 1, (a.hidden, a.hidden))
    budget = Budget(60 * a.ppo_minutes)
    pi_opt = torch.optim.Adam(policy.parameters(), lr=a.ppo_lr)
    v_opt = torch.optim.Adam(value.parameters(), lr=a.value_lr)
    start_val = summarize(ro.run(val_specs(a, data), nets_for(space, refine, norm, policy, None, a.iterations)))
    best = (score(start_val), {k: t.clone() for k, t in policy.state_dict().items()}, start_val, 0)
    info: dict[str, Any] = {"iterations": [], "start_val": {k: round(x, 3) for k, x in start_val.items()}}
    it = 0
    while a.ppo_minutes > 0 and not budget.over():
        t0 = time.monotonic()
        specs = train_specs(a, data, a.ppo_steps, rng, std=a.ppo_std, label=False, bootstrap=True)
        res = [r for r in ro.run(specs, nets_for(space, refine, norm, policy, None, a.iterations)) if "reward" in r]
        n = ppo_epochs(a, res, norm, policy, value, (pi_opt, v_opt), curves)
        it += 1
        rew = float(np.concatenate([r["reward"] for r in res]).mean())
        terms = np.concatenate([r["terms"] for r in res]).mean(0)
        entry: dict[str, Any] = {
            "iteration": it,
            "steps": n,
            "reward": round(rew, 4),
            "failures": int(sum(r["failure"] for r in res)),
            "seconds": round(time.monotonic() - t0, 1),
        }
        if it % a.val_every == 0 or budget.over():
            v = summarize(ro.run(val_specs(a, data), nets_for(space, refine, norm, policy, None, a.iterations)))
            curves.point("ppo", "val", v["mpjpe_mm"])
            entry["val"] = {k: round(x, 3) for k, x in v.items()}
            if score(v) < best[0]:
                best = (score(v), {k: t.clone() for k, t in policy.state_dict().items()}, v, it)
        info["iterations"].append(entry)
        entry["reward_terms"] = [round(float(x), 3) for x in terms]
        print(
            f"ppo {it}: {n} steps, reward {rew:.3f} (pose, vel, joints, kp {np.round(terms, 2).tolist()}), "
            f"failures {entry['failures']}"
            + (f"; val MPJPE {entry['val']['mpjpe_mm']:.1f} mm" if "val" in entry else ""),
            flush=True,
        )
    policy.load_state_dict(best[1])
    info["kept_iteration"] = best[3]
    info["kept_val"] = {k: round(x, 3) for k, x in best[2].items()}
    # the value of the kept policy: refitted on its own rollouts (mean actions), returns as targets
    res = [
        r
        for r in ro.run(
            train_specs(a, data, a.ppo_steps, rng, label=False, bootstrap=True),
            nets_for(space, refine, norm, policy, None, a.iterations),
        )
        if "reward" in r
    ]
    _, ret = advantages(res, value, norm, a.gamma, 1.0)
    f_all = np.concatenate([norm(r["feature"]) for r in res])
    fit_mse(value, f_all, ret[:, None], 20, a.value_lr, Budget(120.0), curves, "value")
    return policy, value, info


# ----------------------------------------------------------------------------------------------
# 4. Main


def main(args: SimpoeArgs | None = None) -> Path:
    a = args or from_namespace(_parser().parse_args())
    if a.quick:
        a = dataclasses.replace(
            a,
            refine_minutes=0.1,
            imitation_minutes=0.25,
            ppo_minutes=0.1,
            dagger_rounds=2,
            dagger_steps=120,
            dagger_epochs=2,
            ppo_steps=120,
            horizon=40,
            val_every=1,
            iterations=2,
            hidden=32,
        )
    torch.manual_seed(a.seed)
    torch.set_num_threads(max(1, a.threads))
    rng = np.random.default_rng(a.seed)
    t_start = time.monotonic()
    times: dict[str, float] = {}
    curves = Curves(every=10)
    data = load_data(a)
    times["data"] = time.monotonic() - t_start
    h = Humanoid()
    space = ActionSpace(np.zeros(h.model.nu), np.full(h.model.nu, 0.05), DEFAULT_BOUND, h.weight, h.substeps)
    ctx = mp.get_context("spawn")
    with ctx.Pool(max(1, a.jobs), initializer=init_worker, initargs=(data.paths,)) as pool:
        t = time.monotonic()
        fits = kinpose_all(a, data, pool)
        times["kinpose"] = time.monotonic() - t
        t = time.monotonic()
        refine_net, refine_norm, update_scale, refine_info = train_refinement(a, data, fits, curves)
        refine = (refine_net, refine_norm, update_scale)
        times["refine"] = time.monotonic() - t
        ro = Rollouts(pool, a.jobs)
        t = time.monotonic()
        control, control_norm, imitation_info = imitation(a, data, ro, space, refine, curves, rng)
        times["imitation"] = time.monotonic() - t
        t = time.monotonic()
        control, value, ppo_info = ppo(a, data, ro, space, refine, control_norm, control, curves, rng)
        times["ppo"] = time.monotonic() - t
        t = time.monotonic()
        kappa, consecutive, fail_info = calibrate_fail_safe(
            a, data, ro, nets_for(space, refine, control_norm, control, value, a.iterations)
        )
        times["fail_safe"] = time.monotonic() - t
        ablations = {}
        for name, settings in (
            ("expert (no policy, no refinement)", None),
            ("SimPoE", {}),
            ("w/o Refine", {"refine": False}),
            ("w/o Meta-PD", {"meta_pd": False}),
            ("w/o ResAngle", {"residual_angles": False}),
        ):
            nets = nets_for(space, refine, control_norm, control, None, a.iterations)
            if settings is None:
                nets["refine"], nets["control"], settings = None, None, {}
            ablations[name] = {k: round(x, 3) for k, x in summarize(ro.run(val_specs(a, data, settings), nets)).items()}
            print(f"val {name}: {ablations[name]}", flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    nets_t = {"refine": refine_net, "control": control, "value": value}
    card = SimpoeCard(
        space, refine_norm, control_norm, a.iterations, update_scale, 1.0, kappa, consecutive, files=export(out, nets_t)
    )
    card.training = {
        "args": dataclasses.asdict(a),
        "train_sequences": [
            {"name": s.name, "frames": s.num_frames, "views": [v.camera for v in s.views], "sha256": s.hash}
            for s in data.train
        ],
        "val_sequences": [{"name": s.name, "frames": s.num_frames, "sha256": s.hash} for s in data.val],
        "keypoints": "exact projection + physpose.simpoe.noise.KeypointNoise() (fitted to BlazePose on renders)",
        "stages": {"refine": refine_info, "imitation": imitation_info, "ppo": ppo_info, "fail_safe": fail_info},
        "wall_s": {k: round(v, 1) for k, v in times.items()} | {"total": round(time.monotonic() - t_start, 1)},
        "torch": torch.__version__,
        "machine": "2-core CPU",
    }
    card.metrics = {"val": ablations, "note": "val sequences with noisy keypoints (one noise draw, one camera each)"}
    write_card(card, out)
    diffs = check_exports(out, nets_t, rng)
    card.training["onnx_max_abs_diff"] = diffs
    write_card(card, out)
    require_close(diffs)
    loss_curve_png(
        out / "simpoe_curves.png",
        curves.series,
        curves.every,
        "SimPoE",
        stages=("refine", "imitation", "ppo", "value"),
        ylabel="loss",
        twin="val",
        twin_label="val MPJPE (mm)",
    )
    (out / "training.json").write_text(json.dumps({"curves": curves.series}, indent=1) + "\n")
    print(
        f"simpoe: wrote {out} in {time.monotonic() - t_start:.0f} s (ONNX max diff {max(diffs.values()):.1e})",
        flush=True,
    )
    return out


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    add_arguments(p)
    return p


if __name__ == "__main__":
    main()
