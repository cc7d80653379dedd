"""The synthetic crossroad of thesis §8.5.1 (Table 8.1's shape): cVAE, MCL and DSF with a budget of N samples.

One readable script in CleanRL's shape; PyTorch on the CPU, a few minutes for everything. Per setting
(balanced, imbalanced) and seed:

0. data (physpose.forecasting.crossroad): 1,100 training and 1,000 test examples from the seed, and 500 val
   examples from a stream of their own (choices on val); the context psi is the past step (relative to the
   current position), the current position and the 16x16 obstacle map; futures are relative to the current
   position;
1. cVAE: an MLP context encoder, a posterior q(z | x, psi), the prior N(0, I), an MLP decoder g(z, psi);
   loss = squared error + beta KL; kept: the best val multi-modal ADE of N prior samples (fixed noise);
2. the samplers S(psi) -> N latent codes, each an MLP on the frozen cVAE's context, decoded by its decoder:
   - MCL (multiple choice learning, [163]): loss = min over the N samples of the squared error;
   - DSF (§8.4, Alg. 4): loss = -E[|Y|] (Eq. 8.10-8.11) of the DPP kernel L = Diag(r) S Diag(r) over the N
     decoded samples (similarity Eq. 8.8 with scale k = 1 / the mean squared distance of prior samples,
     quality Eq. 8.9 with omega = 1 and R^2 = chi2.ppf(0.9, n_z)), plus lambda_r times MCL's loss (0: the
     thesis's pure diversity loss); kept: the best val multi-modal ADE;
   and two references, bounds rather than methods: "fixed codes" (N codes shared by every context, on
   MCL's loss: the best the decoder gives a sampler that ignores the context) and "best fixed set" (N
   futures fitted to the training futures by k-medians: since the routes do not depend on the context, the
   best any N samples can do);
3. test, once: for each method N samples per example (cVAE: prior draws; MCL and DSF: their N codes, all of
   them: the sampling budget), ADE and FDE against each example's multi-modal ground truth (the futures of
   all test examples whose past lies within --mm-eps, §8.5 Metrics; L2 distances, physpose.forecasting.
   metrics), ASD and FSD (larger: more diverse). Printed as a markdown table (mean ± std over seeds), with a
   JSON of every number and a PNG of samples.

    physpose train crossroad --seeds 1 2 3 --json crossroad.json --png crossroad.png
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from physpose.forecasting import metrics
from physpose.forecasting.crossroad import CrossroadData, crossroad_splits, make_crossroad
from physpose.forecasting.dpp import latent_radius
from physpose.training.crossroad_config import CrossroadArgs, from_namespace, parser
from physpose.training.toolkit import mlp

__all__ = ["METHODS", "REFERENCES", "best_fixed_set", "main"]

METHODS = ("cVAE", "MCL", "DSF")
# Bounds, not methods: what the shared decoder allows at best, and what any N futures allow at best.
REFERENCES = ("fixed codes", "best fixed set")
F64 = NDArray[np.float64]


# ----------------------------------------------------------------------------------------------
# 1. Data as tensors


@dataclasses.dataclass
class Split:
    context: Tensor  # (n, 4 + M*M): past step, current position, map
    future: Tensor  # (n, 6): the 3 future positions relative to the current one
    data: CrossroadData


def tensors(d: CrossroadData) -> Split:
    past = d.pasts[:, 0] - d.pasts[:, 1]
    ctx = np.concatenate([past, d.pasts[:, 1], d.maps.reshape(len(d), -1).astype(np.float64)], axis=1)
    fut = (d.futures - d.pasts[:, 1:2]).reshape(len(d), -1)
    return Split(torch.tensor(ctx, dtype=torch.float32), torch.tensor(fut, dtype=torch.float32), d)


# ----------------------------------------------------------------------------------------------
# 2. Networks


class CVAE(nn.Module):
    def __init__(self, context: int, hidden: int, nz: int) -> None:
        super().__init__()
        self.nz = nz
        self.encoder = mlp(context, hidden, (hidden, hidden))
        self.posterior = mlp(hidden + 6, 2 * nz, (hidden, hidden))
        self.decoder = mlp(hidden + nz, 6, (hidden, hidden))

    def decode(self, c: Tensor, z: Tensor) -> Tensor:
        """Futures (B, N, 6) of codes z (B, N, nz) for contexts c (B, hidden)."""
        b, n, _ = z.shape
        out: Tensor = self.decoder(torch.cat([c[:, None].expand(b, n, c.shape[-1]), z], -1))
        return out


class Sampler(nn.Module):
    """S(psi): N latent codes from the cVAE's context (MCL and DSF share this shape)."""

    def __init__(self, hidden: int, nz: int, n: int) -> None:
        super().__init__()
        self.n, self.nz = n, nz
        self.net = mlp(hidden, n * nz, (hidden, hidden))

    def forward(self, c: Tensor) -> Tensor:
        out: Tensor = self.net(c).reshape(-1, self.n, self.nz)
        return out


class FixedCodes(nn.Module):
    """N codes shared by every context (the "fixed codes" reference): a sampler that ignores psi."""

    def __init__(self, nz: int, n: int, seed: int) -> None:
        super().__init__()
        self.codes = nn.Parameter(torch.randn(n, nz, generator=torch.Generator().manual_seed(seed)))

    def forward(self, c: Tensor) -> Tensor:
        return self.codes.expand(c.shape[0], *self.codes.shape)


def expected_cardinality(x: Tensor, z: Tensor, scale: float, radius: float) -> Tensor:
    """E[|Y|] = tr(I - (L + I)^-1) of L = Diag(r) S Diag(r) (Eq. 8.4, 8.8-8.10), omega = 1: (B,)."""
    d2 = ((x[:, :, None] - x[:, None, :]) ** 2).sum(-1)
    s = torch.exp(-scale * d2)
    sq = (z * z).sum(-1)
    r = torch.where(sq <= radius * radius, torch.ones_like(sq), torch.exp(-sq + radius * radius))
    kernel = r[:, :, None] * s * r[:, None, :]
    eye = torch.eye(kernel.shape[-1]).expand_as(kernel)
    out: Tensor = (eye - torch.linalg.solve(kernel + eye, eye)).diagonal(dim1=1, dim2=2).sum(-1)
    return out


# ----------------------------------------------------------------------------------------------
# 3. Metrics


def evaluate(samples: F64, split: Split, eps: float) -> dict[str, float]:
    """Multi-modal ADE/FDE, ASD/FSD of samples (n, N, 6) relative to the current positions."""
    s = samples.reshape(samples.shape[0], samples.shape[1], 3, 2)
    gt = split.future.numpy().astype(np.float64).reshape(-1, 3, 2)
    groups = metrics.multimodal_groups(split.data.pasts, eps)
    return {
        "ade": metrics.mmade(s, gt, groups),
        "fde": metrics.mmfde(s, gt, groups),
        "asd": float(np.mean([metrics.asd(x) for x in s])),
        "fsd": float(np.mean([metrics.fsd(x) for x in s])),
        "group_size": float(np.mean([len(g) for g in groups])),
    }


def best_fixed_set(futures: F64, n: int, rng: np.random.Generator, restarts: int = 5, iters: int = 40) -> F64:
    """The N futures (n, T, 2) that minimise the mean best-of-N ADE over `futures` (M, T, 2): k-medians.

    The crossroad's futures do not depend on the context (the route is drawn apart from the past and the
    map), so one fixed set fitted on the training futures is the best any sampler can give, up to the fit's
    local optimum and the split's noise: the reference row "best fixed set" of the table. Lloyd iterations:
    each future goes to its closest centre by ADE, then each centre's step t is the geometric median
    (Weiszfeld) of its members' step t, which minimises the members' summed ADE since ADE is a sum over
    steps. Restarts from k-means++ draws; the lowest training objective is kept.
    """
    x = np.asarray(futures, dtype=np.float64)
    if x.ndim != 3 or len(x) < n:
        raise ValueError(f"futures must be (M >= {n}, T, D), got {x.shape}")

    def dist(c: F64) -> F64:  # (M, n) ADE of every future to every centre
        out: F64 = np.linalg.norm(x[:, None] - c[None], axis=-1).mean(-1)
        return out

    best, best_cost = x[:n].copy(), math.inf
    for _ in range(restarts):
        c = x[[int(rng.integers(len(x)))]]
        while len(c) < n:  # k-means++: the next centre drawn in proportion to the distance to the nearest
            d = dist(c).min(1)
            c = np.concatenate([c, x[[int(rng.choice(len(x), p=d / d.sum()))]]])
        for _ in range(iters):
            owner = dist(c).argmin(1)
            for k in range(n):
                members = x[owner == k]
                if len(members) == 0:
                    continue
                g = c[k].copy()
                for _ in range(20):  # Weiszfeld, per step
                    w = 1.0 / np.maximum(np.linalg.norm(members - g, axis=-1), 1e-9)  # (m, T)
                    g = (w[..., None] * members).sum(0) / w.sum(0)[:, None]
                c[k] = g
        cost = float(dist(c).min(1).mean())
        if cost < best_cost:
            best, best_cost = c.copy(), cost
    return best


# ----------------------------------------------------------------------------------------------
# 4. Training


def fit(
    name: str,
    params: list[nn.Parameter],
    steps: int,
    lr: float,
    step_fn: Any,
    val_fn: Any,
    modules: list[nn.Module],
    every: int,
) -> dict[str, Any]:
    """Adam for `steps`; val (lower is better) every `every` steps; the best state is kept."""
    opt = torch.optim.Adam(params, lr=lr)
    best, state, history = math.inf, None, []
    for it in range(1, steps + 1):
        for m in modules:
            m.train()
        loss = step_fn()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if it % every == 0 or it == steps:
            for m in modules:
                m.eval()
            with torch.no_grad():
                v = float(val_fn())
            history.append(round(v, 5))
            if v < best:
                best, state = v, [{k: t.clone() for k, t in m.state_dict().items()} for m in modules]
            sys.stderr.write(f"\r{name} step {it}/{steps} loss {loss.item():.4f} val {v:.4f} (best {best:.4f})")
    sys.stderr.write("\n")
    assert state is not None
    for m, s in zip(modules, state, strict=True):
        m.load_state_dict(s)
        m.eval()
    return {"steps": steps, "best_val": round(best, 5), "val_history": history}


def run_one(a: CrossroadArgs, setting: str, seed: int) -> dict[str, Any]:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    sp = crossroad_splits(rng, setting)  # type: ignore[arg-type]
    val = tensors(make_crossroad(np.random.default_rng(10_000 + seed), a.val_n, setting))  # type: ignore[arg-type]
    train, test = tensors(sp.train), tensors(sp.test)
    ctx = train.context.shape[1]
    model = CVAE(ctx, a.hidden, a.nz)
    g = torch.Generator().manual_seed(seed)
    val_z = torch.randn(len(val.future), a.n, a.nz, generator=g)
    log: dict[str, Any] = {}

    def batch() -> tuple[Tensor, Tensor]:
        idx = torch.randint(0, len(train.future), (a.batch,))
        return train.context[idx], train.future[idx]

    def cvae_step() -> Tensor:
        c_in, x = batch()
        c = model.encoder(c_in)
        mu, logvar = model.posterior(torch.cat([c, x], -1)).chunk(2, -1)
        z = mu + torch.exp(0.5 * logvar) * torch.randn_like(mu)
        recon = ((model.decode(c, z[:, None])[:, 0] - x) ** 2).sum(-1).mean()
        kl = (-0.5 * (1 + logvar - mu * mu - logvar.exp()).sum(-1)).mean()
        loss: Tensor = recon + a.beta * kl
        return loss

    def val_ade(z_fn: Any) -> float:
        c = model.encoder(val.context)
        return evaluate(model.decode(c, z_fn(c)).double().numpy(), val, a.mm_eps)["ade"]

    t0 = time.monotonic()
    log["cVAE"] = fit(
        f"{setting} s{seed} cVAE",
        list(model.parameters()),
        a.cvae_steps,
        a.lr,
        cvae_step,
        lambda: val_ade(lambda c: val_z),
        [model],
        a.val_every,
    )
    for p in model.parameters():
        p.requires_grad_(False)
    with torch.no_grad():
        c = model.encoder(train.context[:512])
        x = model.decode(c, torch.randn(c.shape[0], a.n, a.nz, generator=g))
        d2 = ((x[:, :, None] - x[:, None, :]) ** 2).sum(-1)
        scale = a.dsf_scale if a.dsf_scale > 0 else float(1.0 / d2[d2 > 0].mean())
    radius = latent_radius(a.nz, 0.9)
    # The references come after the methods, so that the methods' draws and numbers do not depend on them:
    # - "fixed codes": N codes shared by every context, trained on MCL's loss: the decoder's best fixed set;
    # - "best fixed set": N futures fitted to the training futures outside any network (best_fixed_set).
    samplers: dict[str, nn.Module] = {}
    for method in ("MCL", "DSF", "fixed codes"):
        net: nn.Module = FixedCodes(a.nz, a.n, seed) if method == "fixed codes" else Sampler(a.hidden, a.nz, a.n)

        def step(net: nn.Module = net, method: str = method) -> Tensor:
            c_in, x = batch()
            c = model.encoder(c_in)
            z = net(c)
            y = model.decode(c, z)
            mcl = ((y - x[:, None]) ** 2).sum(-1).min(-1).values.mean()
            if method != "DSF":
                return mcl
            loss: Tensor = -expected_cardinality(y, z, scale, radius).mean() + a.lambda_r * mcl
            return loss

        lr = 10 * a.lr if method == "fixed codes" else a.lr  # free codes: no network between them and the loss
        log[method] = fit(
            f"{setting} s{seed} {method}",
            list(net.parameters()),
            a.sampler_steps,
            lr,
            step,
            lambda net=net: val_ade(lambda c: net(c)),
            [net],
            a.val_every,
        )
        samplers[method] = net
    train_futures = sp.train.futures - sp.train.pasts[:, 1:2]
    fixed = torch.tensor(best_fixed_set(train_futures, a.n, np.random.default_rng(seed)).reshape(a.n, 6))
    log["seconds"] = round(time.monotonic() - t0, 1)
    log["dsf"] = {"scale": scale, "radius": radius, "omega": 1.0}
    out: dict[str, Any] = {"train": log}
    if a.eval_split == "val":  # hyperparameter search: the test set stays unseen
        test = val
    with torch.no_grad():
        c = model.encoder(test.context)
        sets = {
            "cVAE": model.decode(c, torch.randn(len(test.future), a.n, a.nz, generator=g)),
            **{m: model.decode(c, samplers[m](c)) for m in ("MCL", "DSF", "fixed codes")},
            "best fixed set": fixed[None].expand(len(test.future), a.n, 6).float(),
        }
    out["test"] = {m: evaluate(s.double().numpy(), test, a.mm_eps) for m, s in sets.items()}
    out["examples"] = {m: s[:6].numpy().tolist() for m, s in sets.items()}
    out["example_pasts"] = test.data.pasts[:6].tolist()
    return out


# ----------------------------------------------------------------------------------------------
# 5. Tables and the picture


def table(results: dict[str, dict[int, dict[str, Any]]], a: CrossroadArgs) -> str:
    split = "test (1,000 examples per seed)" if a.eval_split == "test" else f"VAL ({a.val_n} examples per seed)"
    lines = [
        f"Crossroad (§8.5.1), N = {a.n} samples, {split}, mean ± std over seeds "
        f"{a.seeds}; multi-modal ground truth within {a.mm_eps} of the past; "
        "ADE/FDE lower is better, ASD/FSD higher is more diverse:",
        "",
    ]
    head = "| method | " + " | ".join(f"{s} {m}" for s in results for m in ("ADE", "FDE", "ASD", "FSD")) + " |"
    lines += [head, "|---" * (1 + 4 * len(results)) + "|"]
    for method in METHODS + REFERENCES:
        cells = []
        for setting in results:
            for m in ("ade", "fde", "asd", "fsd"):
                v = np.array([r["test"][method][m] for r in results[setting].values()])
                cells.append(f"{v.mean():.3f} ± {v.std():.3f}")
        name = method if method in METHODS else f"*{method}* (reference)"
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "References: *fixed codes* are N codes shared by every context, trained on MCL's loss (the best "
        "the shared decoder gives any sampler that ignores the context); *best fixed set* is N futures fitted "
        "to the training futures (the routes do not depend on the context, so this is the best any N "
        "samples can do, up to the fit).",
    ]
    return "\n".join(lines)


def picture(results: dict[str, dict[int, dict[str, Any]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    settings = list(results)
    fig, axes = plt.subplots(
        len(settings), len(METHODS), figsize=(3.2 * len(METHODS), 3.2 * len(settings)), squeeze=False
    )
    for i, setting in enumerate(settings):
        r = next(iter(results[setting].values()))
        past = np.asarray(r["example_pasts"][0])
        for j, method in enumerate(METHODS):
            ax = axes[i][j]
            w = 2.0
            for sx in (-1, 1):
                for sy in (-1, 1):
                    ax.add_patch(Rectangle((min(sx * w, sx * 6), min(sy * w, sy * 6)), 4, 4, color="0.85"))
            ax.plot(past[:, 0], past[:, 1], "o-", color="tab:blue")
            for s in np.asarray(r["examples"][method][0]).reshape(-1, 3, 2):
                path_xy = np.vstack([past[-1], past[-1] + s])
                ax.plot(path_xy[:, 0], path_xy[:, 1], "-", color="tab:red", alpha=0.6)
            ax.set_xlim(-4, 4)
            ax.set_ylim(-2, 5)
            ax.set_aspect("equal")
            ax.set_title(f"{method} ({setting})")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None, args: CrossroadArgs | None = None) -> dict[str, Any]:
    a = args or from_namespace(parser().parse_args(argv))
    torch.set_num_threads(a.threads)
    results: dict[str, dict[int, dict[str, Any]]] = {}
    for setting in a.setting_list:
        results[setting] = {seed: run_one(a, setting, seed) for seed in a.seed_list}
    text = table(results, a)
    print(text, flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps({"arguments": dataclasses.asdict(a), "results": results}, indent=1))
    if a.png:
        picture(results, Path(a.png))
    return {"results": results, "table": text}


if __name__ == "__main__":
    main()
