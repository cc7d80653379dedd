"""Diverse human motion forecasting on the CPU: a CVAE of the future body motion with the DLow and DSF
samplers (thesis ch. 8 and 9), reimplemented from the thesis text.

One readable script in CleanRL's shape. Stages, each on a wall-clock budget:
0. data: windows of 0.5 s past and 2 s future joint positions at 30 Hz (physpose.forecasting.windows) from the
   motion library's training clips, mirrored and played at several speeds; val windows from the val clips;
1. CVAE (§9.4, Eq. 9.15): a GRU encoder of the past (the context c), a GRU encoder of the future, the
   Gaussian posterior q(z | x, c), the prior N(0, I), a GRU decoder of the future given (c, z); loss = summed
   squared error + beta * KL; kept: the best val best-of-K ADE of prior samples (fixed noise), early stop;
2. DLow (§9.3, §9.4.1): the CVAE frozen, a K-head network Q(c) gives diagonal A_k(c) and b_k(c); one shared
   eps ~ N(0, I) maps to z_k = A_k eps + b_k; loss = beta * sum_k KL(N(b_k, A_k A_k^T) || N(0, I)) (Eq. 9.11)
   + lambda_d * E_d (Eq. 9.14, RBF energy over the K decoded samples) + lambda_r * E_r (Eq. 9.17, the squared
   distance of the closest sample to the ground truth), Eq. 9.16; kept: the best val objective (fixed eps);
3. DSF (ch. 8, §8.4): the CVAE frozen, a network S(c) gives N latent codes; loss = -E[|Y|] of the DPP with
   kernel L = Diag(r) S Diag(r) (Eq. 8.4, 8.8-8.11) + lambda_r * E_r; at inference greedy MAP (Alg. 5,
   physpose.forecasting.dpp) picks K of the N samples;
4. ONNX export (past encoder, decoder, DLow, DSF), each checked against PyTorch within 1e-4 on random
   inputs; val metrics (APD, ADE, FDE, MMADE, MMFDE at K) of random CVAE sampling, DLow and DSF; the model
   card (physpose.forecasting.card) and the loss curves.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from physpose.forecasting import metrics
from physpose.forecasting.card import MotionCard, write_card
from physpose.forecasting.dpp import latent_radius, select
from physpose.forecasting.metrics import ForecastError
from physpose.forecasting.windows import FUTURE_FRAMES, JOINTS, LEG_COLUMNS, MotionWindows, load_windows
from physpose.humanoid.model import Humanoid
from physpose.training.motion_config import MotionArgs, add_arguments, from_namespace
from physpose.training.motion_nets import CVAE, DLowNet, DSFNet, check_exports, export_all
from physpose.training.toolkit import (
    Budget,
    Curves,
    Stages,
    Standardize,
    loss_curve_png,
    require_close,
)

F32 = NDArray[np.float32]

QUICK_TRAIN = ("deepmimic/humanoid3d_walk", "walker/turn_left0")
QUICK_VAL = ("walker/turn_left1",)
SAMPLERS = ("cvae", "dlow", "dsf")  # random CVAE sampling, DLow, DSF

# ----------------------------------------------------------------------------------------------
# 1. Losses (the networks, their export and its check: physpose.training.motion_nets)


def squared_error(samples: Tensor, gt: Tensor) -> Tensor:
    """||x_k - x^||^2 over all frames and coordinates: (B, K) for samples (B, K, T, V) and gt (B, T, V)."""
    return ((samples - gt[:, None]) ** 2).sum(dim=(2, 3))


def pairwise_sq(samples: Tensor) -> Tensor:
    """D^2(x_i, x_j) (B, K, K) of flattened samples (B, K, T, V)."""
    flat = samples.flatten(2)
    sq = (flat * flat).sum(-1)
    return (sq[:, :, None] + sq[:, None, :] - 2.0 * flat @ flat.transpose(1, 2)).clamp_min(0.0)


def dlow_kl(a: Tensor, b: Tensor) -> Tensor:
    """Eq. 9.11 with diagonal A_k: 0.5 (tr(A A^T) + b^T b - n_z - log det(A A^T)), summed over k: (B,)."""
    a2 = a * a
    kl = 0.5 * (a2.sum(-1) + (b * b).sum(-1) - a.shape[-1] - torch.log(a2 + 1e-8).sum(-1))
    return kl.sum(-1)


def energy_d(samples: Tensor, sigma_d: float) -> Tensor:
    """E_d of Eq. 9.14: the mean over pairs i != j of exp(-D^2 / sigma_d): (B,)."""
    k = samples.shape[1]
    off = 1.0 - torch.eye(k, dtype=samples.dtype)
    return (torch.exp(-pairwise_sq(samples) / sigma_d) * off).sum(dim=(1, 2)) / (k * (k - 1))


def dpp_quality(z: Tensor, radius: float, omega: float) -> Tensor:
    """r of Eq. 8.9 (as physpose.forecasting.dpp.quality): omega inside ||z|| <= R, else omega exp(-z^T z + R^2)."""
    sq = (z * z).sum(-1)
    return torch.where(sq <= radius * radius, torch.full_like(sq, omega), omega * torch.exp(-sq + radius * radius))


def expected_cardinality(samples: Tensor, z: Tensor, scale: float, radius: float, omega: float) -> Tensor:
    """E[|Y|] = tr(I - (L + I)^-1) (Eq. 8.10) of L = Diag(r) S Diag(r), S_ij = exp(-k D^2) (Eq. 8.4, 8.8): (B,)."""
    s = torch.exp(-scale * pairwise_sq(samples))
    r = dpp_quality(z, radius, omega)
    kernel = r[:, :, None] * s * r[:, None, :]
    eye = torch.eye(kernel.shape[-1], dtype=kernel.dtype).expand_as(kernel)
    inv = torch.linalg.solve(kernel + eye, eye)
    out: Tensor = (eye - inv).diagonal(dim1=1, dim2=2).sum(-1)
    return out


def dsf_select(samples: NDArray[np.floating], z: NDArray[np.floating], count: int, dsf: dict[str, float]) -> list[int]:
    """Alg. 5: greedy DPP MAP over the N DSF samples (N, T, V) and their codes (N, nz), exactly `count` items."""
    return select(samples, z, count, dsf["scale"], dsf["radius"], dsf["omega"])


# ----------------------------------------------------------------------------------------------
# 2. Data


@dataclasses.dataclass
class Data:
    train: MotionWindows
    val_past: F32
    val_future: F32
    val_clips: list[dict[str, Any]]
    mean: NDArray[np.float64]
    std: NDArray[np.float64]


def load_data(a: MotionArgs) -> Data:
    h = Humanoid()
    speeds = [float(s) for s in a.speeds.split(",") if s.strip()]
    files = [f.strip() for f in a.motions.split(",") if f.strip()]
    train = load_windows(
        "train", h, data=a.data, keys=QUICK_TRAIN if a.quick else None, files=files, augment=True, speeds=speeds
    )
    val = load_windows("val", h, data=a.data, keys=QUICK_VAL if a.quick else None, stride=a.val_stride)
    vp, vf, _ = val.take()
    rng = np.random.default_rng(0)
    rows = rng.choice(len(train), size=min(len(train), 4000), replace=False)
    tp, tf, _ = train.take(rows)
    both = np.concatenate([tp, tf], axis=1).reshape(-1, tp.shape[-1]).astype(np.float64)
    print(
        f"data: {len(train)} training windows from {len(train.names)} sequences ({train.frames} frames), "
        f"{len(vp)} val windows",
        flush=True,
    )
    return Data(train, vp, vf, [c.to_json() for c in val.clips], both.mean(0), both.std(0))


def batch(data: Data, size: int, rng: np.random.Generator) -> tuple[Tensor, Tensor]:
    past, future, _ = data.train.take(rng.integers(0, len(data.train), size))
    return torch.from_numpy(past), torch.from_numpy(future)


# ----------------------------------------------------------------------------------------------
# 3. Training stages


def train_loop(
    name: str,
    a: MotionArgs,
    minutes: float,
    lr: float,
    batch_size: int,
    params: list[nn.Parameter],
    step_fn: Callable[[], dict[str, Tensor]],
    val_fn: Callable[[], float],
    modules: list[nn.Module],
    curves: Curves,
) -> dict[str, Any]:
    """Adam on `params` until the budget is spent or val (lower is better) stops improving; keeps the best."""
    opt = torch.optim.Adam(params, lr=lr)
    budget = Budget(60 * minutes)
    best, best_state, since, steps = math.inf, [m.state_dict() for m in modules], 0, 0
    best_state = [{k: t.clone() for k, t in s.items()} for s in best_state]
    history: list[float] = []
    terms: dict[str, Tensor] = {}
    while not budget.over():
        for m in modules:
            m.train()
        for _ in range(a.check_every):
            budget.schedule(opt, lr)
            terms = step_fn()
            opt.zero_grad()
            terms["loss"].backward()  # type: ignore[no-untyped-call]
            nn.utils.clip_grad_norm_(params, 100.0)
            opt.step()
            curves.add(name, **{k: v.item() for k, v in terms.items()})
            steps += 1
            if budget.over():
                break
        for m in modules:
            m.eval()
        with torch.no_grad():
            v = val_fn()
        history.append(round(v, 5))
        curves.point(name, "val", v)
        if v < best:
            best, since = v, 0
            best_state = [{k: t.clone() for k, t in m.state_dict().items()} for m in modules]
        else:
            since += 1
        shown = " ".join(f"{k} {t.item():.3f}" for k, t in terms.items())
        sys.stderr.write(f"\r{name} step {steps} {shown} val {v:.4f} (best {best:.4f}) {budget.fraction() * 100:.0f}%")
        sys.stderr.flush()
        if since >= a.patience:
            sys.stderr.write(f"\n{name}: val has not improved for {since} checks: stopping")
            break
    sys.stderr.write("\n")
    curves.flush(name)
    for m, s in zip(modules, best_state, strict=True):
        m.load_state_dict(s)
        m.eval()
    seconds = round(time.monotonic() - budget.start, 1)
    print(f"{name}: {steps} steps in {seconds} s, best val {best:.4f}", flush=True)
    return {
        "steps": steps,
        "seconds": seconds,
        "best_val": round(best, 5),
        "val_history": history,
        "checks": len(history),
        "windows_seen": steps * batch_size,
    }


def val_batches(data: Data, size: int = 128) -> list[tuple[Tensor, Tensor]]:
    return [
        (torch.from_numpy(data.val_past[i : i + size]), torch.from_numpy(data.val_future[i : i + size]))
        for i in range(0, len(data.val_past), size)
    ]


def best_of_k_ade(samples: Tensor, gt: Tensor) -> Tensor:
    """Best-of-K ADE (physpose.forecasting.metrics.ade) per window: (B,)."""
    out: Tensor = torch.linalg.vector_norm(samples - gt[:, None], dim=-1).mean(-1).min(-1).values
    return out


def train_cvae(a: MotionArgs, data: Data, curves: Curves, rng: np.random.Generator) -> tuple[CVAE, dict[str, Any]]:
    norm = Standardize(data.mean, data.std)
    v = data.val_past.shape[-1]
    model = CVAE(norm, v, a.hidden, a.nz, FUTURE_FRAMES)
    init: dict[str, Any] = {}
    if a.cvae_init:
        try:
            state = torch.load(a.cvae_init, map_location="cpu", weights_only=True)["cvae"]
            model.load_state_dict(state)
        except (OSError, KeyError, RuntimeError) as err:
            raise ForecastError(f"--cvae-init {a.cvae_init}: not a motion checkpoint of this shape: {err}") from err
        init = {"init": str(a.cvae_init)}
        if a.cvae_minutes <= 0:
            for p in model.parameters():
                p.requires_grad_(False)
            model.eval()
            print(f"cvae: loaded from {a.cvae_init}, not trained further", flush=True)
            return model, {**init, "steps": 0, "seconds": 0.0, "windows_seen": 0}
    vb = val_batches(data)
    g = torch.Generator().manual_seed(123)
    val_z = [torch.randn(p.shape[0], a.k, a.nz, generator=g) for p, _ in vb]

    def step() -> dict[str, Tensor]:
        past, future = batch(data, a.batch, rng)
        c, mu, logvar = model.encode(past, future)
        z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)
        x = model.decoder(c, past[:, -1], z)
        recon = ((x - future) ** 2).sum(dim=(1, 2)).mean()
        kl = (-0.5 * (1 + logvar - mu * mu - logvar.exp()).sum(-1)).mean()
        return {"loss": recon + a.beta * kl, "recon": recon, "kl": kl}

    def val() -> float:
        ades = [
            best_of_k_ade(model.decode_many(model.past_encoder(p), p[:, -1], z), f)
            for (p, f), z in zip(vb, val_z, strict=True)
        ]
        return float(torch.cat(ades).mean())

    log = train_loop(
        "cvae", a, a.cvae_minutes, a.cvae_lr, a.batch, list(model.parameters()), step, val, [model], curves
    )
    log["selection"] = f"val best-of-{a.k} ADE of prior samples (fixed noise), m"
    log.update(init)
    for p in model.parameters():
        p.requires_grad_(False)
    return model, log


def train_dlow(
    a: MotionArgs, data: Data, cvae: CVAE, curves: Curves, rng: np.random.Generator
) -> tuple[DLowNet, dict[str, Any]]:
    net = DLowNet(Standardize(data.mean, data.std), data.val_past.shape[-1], a.hidden, a.nz, a.k)
    vb = val_batches(data)
    g = torch.Generator().manual_seed(321)
    val_eps = [torch.randn(p.shape[0], a.nz, generator=g) for p, _ in vb]

    legs = LEG_COLUMNS if a.lambda_s > 0 else None
    upper = None if legs is None else np.setdiff1d(np.arange(data.val_past.shape[-1]), legs)

    def objective(past: Tensor, future: Tensor, eps: Tensor) -> dict[str, Tensor]:
        a_k, b_k = net.mappings(past)
        z = a_k * eps[:, None, :] + b_k
        x = cvae.decode_many(cvae.past_encoder(past), past[:, -1], z)
        kl = dlow_kl(a_k, b_k).mean()
        e_r = squared_error(x, future).min(-1).values.mean()
        if legs is None:
            e_d = energy_d(x, a.sigma_d).mean()
            loss = a.dlow_beta * kl + a.lambda_d * e_d + a.lambda_r * e_r
            return {"loss": loss, "kl": kl, "e_d": e_d, "e_r": e_r}
        # controllable (Eq. 9.18-9.19): diverse upper body (E_d on J_d), legs alike (E_s on J_s)
        e_d = energy_d(x[..., upper], a.sigma_d).mean()
        k = x.shape[1]
        e_s = (pairwise_sq(x[..., legs]).sum(dim=(1, 2)) / (k * (k - 1))).mean()
        loss = a.dlow_beta * kl + a.lambda_d * e_d + a.lambda_s * e_s + a.lambda_r * e_r
        return {"loss": loss, "kl": kl, "e_d": e_d, "e_s": e_s, "e_r": e_r}

    def step() -> dict[str, Tensor]:
        past, future = batch(data, a.dlow_batch, rng)
        return objective(past, future, torch.randn(past.shape[0], a.nz))

    def val() -> float:
        total = sum(float(objective(p, f, e)["loss"]) * p.shape[0] for (p, f), e in zip(vb, val_eps, strict=True))
        return total / len(data.val_past)

    log = train_loop(
        "dlow", a, a.dlow_minutes, a.dlow_lr, a.dlow_batch, list(net.parameters()), step, val, [net], curves
    )
    log["selection"] = "val DLow objective (Eq. 9.9 with the energy of Eq. 9.16), fixed eps"
    if legs is not None:
        log["controllable"] = {"same": "legs (thighs, shins, feet)", "diverse": "the rest", "lambda_s": a.lambda_s}
    return net, log


def dsf_settings(a: MotionArgs, data: Data, cvae: CVAE, rng: np.random.Generator) -> dict[str, float]:
    """k (Eq. 8.8; automatic: 1 / the mean squared distance of random CVAE samples), omega, R (Eq. 8.9)."""
    scale = a.dsf_scale
    if scale <= 0:
        with torch.no_grad():
            past, _ = batch(data, 64, rng)
            x = cvae.decode_many(cvae.past_encoder(past), past[:, -1], torch.randn(past.shape[0], a.dsf_n, a.nz))
            d2 = pairwise_sq(x)
            n = x.shape[1]
            mean = float(d2.sum() / (past.shape[0] * n * (n - 1)))
        scale = 1.0 / max(mean, 1e-6)
    return {"scale": scale, "omega": a.dsf_omega, "radius": latent_radius(a.nz, a.dsf_rho), "rho": a.dsf_rho}


def train_dsf(
    a: MotionArgs, data: Data, cvae: CVAE, dsf: dict[str, float], curves: Curves, rng: np.random.Generator
) -> tuple[DSFNet, dict[str, Any]]:
    net = DSFNet(Standardize(data.mean, data.std), data.val_past.shape[-1], a.hidden, a.nz, a.dsf_n, a.dsf_init)
    vb = val_batches(data)
    size = a.dsf_batch if a.dsf_batch > 0 else a.dlow_batch
    lambda_r = a.lambda_r if a.dsf_lambda_r < 0 else a.dsf_lambda_r

    def objective(past: Tensor, future: Tensor) -> dict[str, Tensor]:
        z = net(past)
        x = cvae.decode_many(cvae.past_encoder(past), past[:, -1], z)
        card = expected_cardinality(x, z, dsf["scale"], dsf["radius"], dsf["omega"]).mean()
        e_r = squared_error(x, future).min(-1).values.mean()
        return {"loss": -card + lambda_r * e_r, "cardinality": card, "e_r": e_r}

    def step() -> dict[str, Tensor]:
        return objective(*batch(data, size, rng))

    def val() -> float:
        return sum(float(objective(p, f)["loss"]) * p.shape[0] for p, f in vb) / len(data.val_past)

    log = train_loop("dsf", a, a.dsf_minutes, a.dsf_lr, size, list(net.parameters()), step, val, [net], curves)
    log["selection"] = "val DSF objective (-E[|Y|] + lambda_r E_r)"
    return net, log


# ----------------------------------------------------------------------------------------------
# 4. Val metrics of the three samplers


@torch.no_grad()
def sample_sets(
    a: MotionArgs, data: Data, cvae: CVAE, dlow: DLowNet, dsf_net: DSFNet, dsf: dict[str, float]
) -> dict[str, NDArray[np.float64]]:
    """K samples per val window (N, K, T, V) of random CVAE sampling, DLow (one eps) and DSF (greedy MAP)."""
    g = torch.Generator().manual_seed(7)
    out: dict[str, list[NDArray[np.float64]]] = {"cvae": [], "dlow": [], "dsf": []}
    for p, _ in val_batches(data):
        c, last = cvae.past_encoder(p), p[:, -1]
        out["cvae"].append(cvae.decode_many(c, last, torch.randn(p.shape[0], a.k, a.nz, generator=g)).double().numpy())
        out["dlow"].append(
            cvae.decode_many(c, last, dlow(p, torch.randn(p.shape[0], a.nz, generator=g))).double().numpy()
        )
        z = dsf_net(p)
        x = cvae.decode_many(c, last, z).double().numpy()
        picks = [dsf_select(x[i], z[i].double().numpy(), min(a.k, a.dsf_n), dsf) for i in range(len(x))]
        out["dsf"].append(np.stack([x[i][idx] for i, idx in enumerate(picks)]))
    return {k: np.concatenate(v) for k, v in out.items()}


def val_metrics(a: MotionArgs, data: Data, sets: dict[str, NDArray[np.float64]]) -> dict[str, Any]:
    gt = data.val_future.astype(np.float64)
    groups = metrics.multimodal_groups(data.val_past, a.mm_threshold, window="last")
    res: dict[str, Any] = {
        "windows": len(gt),
        "k": a.k,
        "mm_threshold": a.mm_threshold,
        "mm_mean_group_size": round(float(np.mean([len(x) for x in groups])), 2),
    }
    for name, s in sets.items():
        res[name] = {
            "apd": round(float(np.mean([metrics.apd(x) for x in s])), 4),
            "ade": round(float(np.mean([metrics.ade(x, y) for x, y in zip(s, gt, strict=True)])), 4),
            "fde": round(float(np.mean([metrics.fde(x, y) for x, y in zip(s, gt, strict=True)])), 4),
            "mmade": round(metrics.mmade(s, gt, groups), 4),
            "mmfde": round(metrics.mmfde(s, gt, groups), 4),
        }
    return res


# ----------------------------------------------------------------------------------------------
# 5. Main


def quick(a: MotionArgs) -> MotionArgs:
    return dataclasses.replace(
        a,
        cvae_minutes=min(a.cvae_minutes, 0.1),
        dlow_minutes=min(a.dlow_minutes, 0.06),
        dsf_minutes=min(a.dsf_minutes, 0.06),
        check_every=10,
        batch=16,
        dlow_batch=8,
        hidden=32,
        nz=8,
        k=min(a.k, 5),
        dsf_n=min(a.dsf_n, 8),
        val_stride=10,
    )


def main(argv: list[str] | None = None, args: MotionArgs | None = None) -> dict[str, Any]:
    a = args or parse(argv)
    if a.quick:
        a = quick(a)
    if a.k < 2 or a.dsf_n < a.k:
        raise ForecastError(f"need --k >= 2 and --dsf-n >= --k, got k={a.k}, dsf_n={a.dsf_n}")
    stages = Stages(a.seed, a.threads)
    rng = stages.rng
    out, work = Path(a.out), Path(a.work)
    curves = Curves(every=25)
    data = load_data(a)
    stages.done("data")
    cvae, cvae_log = train_cvae(a, data, curves, rng)
    stages.done("cvae")
    dlow, dlow_log = train_dlow(a, data, cvae, curves, rng)
    stages.done("dlow")
    dsf = dsf_settings(a, data, cvae, rng)
    dsf_net, dsf_log = train_dsf(a, data, cvae, dsf, curves, rng)
    stages.done("dsf")

    val = val_metrics(a, data, sample_sets(a, data, cvae, dlow, dsf_net, dsf))
    shown = [f"{m} APD {val[m]['apd']:.3f} ADE {val[m]['ade']:.3f} FDE {val[m]['fde']:.3f}" for m in SAMPLERS]
    print(f"val (K = {a.k}): " + ", ".join(shown), flush=True)
    stages.done("val")
    t0 = time.monotonic()
    out.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    pose_dim = data.val_past.shape[-1]
    card = MotionCard(
        joints=list(JOINTS),
        nz=a.nz,
        context_size=a.hidden,
        k=a.k,
        dsf_n=a.dsf_n,
        dsf={k: round(v, 6) for k, v in dsf.items()},
        normaliser={"mean": data.mean.round(6).tolist(), "std": np.maximum(data.std, 1e-3).round(6).tolist()},
    )
    # the graphs hold the float32 statistics; the card's are those rounded to 1e-6 (m)
    card.files = export_all(out, cvae, dlow, dsf_net, a, pose_dim)
    card.clips = {"train": [c.to_json() for c in data.train.clips], "val": data.val_clips}
    card.training = {
        "arguments": dataclasses.asdict(a),
        "windows": {
            "train": len(data.train),
            "train_sequences": data.train.names,
            "train_frames": data.train.frames,
            "val": len(data.val_past),
        },
        "cvae": cvae_log,
        "dlow": dlow_log,
        "dsf": dsf_log,
        "epochs": {
            k: round(v["windows_seen"] / max(len(data.train), 1), 2)
            for k, v in (("cvae", cvae_log), ("dlow", dlow_log), ("dsf", dsf_log))
        },
        "seconds": stages.seconds,
        "curves": curves.series,
        "curve_every": curves.every,
    }
    card.metrics = {"val": val}
    write_card(card, out)
    errors = check_exports(out, card, cvae, dlow, dsf_net)
    card.training["onnx_max_abs_error"] = errors
    card.training["seconds"]["export"] = round(time.monotonic() - t0, 1)
    card.training["seconds"]["total"] = round(time.monotonic() - stages.started, 1)
    write_card(card, out)
    require_close(errors)
    loss_curve_png(
        out / "motion_curves.png",
        curves.series,
        curves.every,
        f"seed {a.seed}",
        twin="val",
        twin_label="val (selection metric)",
        ylabel="loss terms",
        log=False,
    )
    torch.save(
        {"cvae": cvae.state_dict(), "dlow": dlow.state_dict(), "dsf": dsf_net.state_dict()},
        work / f"motion-{a.seed}.pt",
    )
    print(f"motion: wrote {out} in {time.monotonic() - stages.started:.0f} s; val {json.dumps(val)}", flush=True)
    return {"card": str(out / "motion.json"), "val": val, "seconds": card.training["seconds"]}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return p


def parse(argv: list[str] | None) -> MotionArgs:
    return from_namespace(parser().parse_args(argv))


if __name__ == "__main__":
    main()
