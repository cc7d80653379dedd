"""AgentFormer (thesis ch. 10) as a CVAE with a DLow trajectory sampler (ch. 9), trained on the CPU.

One readable script in CleanRL style: arguments, data, model, CVAE training, sampler training,
export to ONNX, evaluation on val. Reimplemented from the thesis text. Sizes are small so that a fold
trains in minutes on two cores; training stops on a wall-clock budget per stage.

Choices made for two shared CPU cores (see models/agentformer/README.md): d_model 64, 4 heads, one
encoder and one decoder layer, d_z 16. Both the CVAE and the sampler train on autoregressive
rollouts: teacher forcing (tried first) reduces training to one-step prediction, which the past
explains almost alone, so the latent code learned nothing and the samples lacked diversity. Each
decoded step is the constant-velocity step plus the decoder's offset (the thesis: an offset from the
current position x_0), starting at zero, so training starts from constant velocity and learns the
deviations. The sampler's A_k, b_k are parametrised relative to the prior so that it starts there.

Sequences are time-major: element i is agent i mod N at timestep i // N. Several scenes are batched
as one sequence whose agents are unconnected across scenes (the thesis' agent connectivity mask).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from physpose.errors import CheckpointError, ForecastError
from physpose.training import toolkit
from physpose.training.agentformer_batches import batches, gauss_kl, scene_sum
from physpose.training.agentformer_config import SAMPLER_ARGS, SITTING_ARGS, Args, add_arguments
from physpose.training.checkpoint import Checkpointer, rng_state, set_rng_state
from physpose.training.toolkit import Budget, Curves, Progress, loss_curve_png, mlp
from physpose.trajectories.eth_ucy import FUTURE_STEPS, PAST_STEPS, Sample, load_fold
from physpose.trajectories.metrics import agent_errors, summarize

# ----------------------------------------------------------------------------------------------
# 1. Arguments


# Args lives in physpose.training.agentformer_config (no torch) so that the CLI can list the options.


# ----------------------------------------------------------------------------------------------
# 2. Model


def timestamps(steps: Tensor, dim: int) -> Tensor:
    """Sinusoidal timestamp features (L, dim) of integer steps (L,), as the Transformer's positions."""
    k = torch.arange(0, dim, 2, dtype=torch.float32)
    freq = torch.pow(10000.0, -k / dim)
    angle = steps.to(torch.float32)[:, None] * freq[None, :]
    return torch.stack([torch.sin(angle), torch.cos(angle)], dim=-1).reshape(steps.shape[0], dim)


class TimeEncoder(nn.Module):
    """x̄ = W2(W1 x ⊕ τ(t)): a timestamp instead of a position in the sequence."""

    def __init__(self, d_in: int, d: int) -> None:
        super().__init__()
        self.w1 = nn.Linear(d_in, d)
        self.w2 = nn.Linear(2 * d, d)
        self.d = d

    def forward(self, x: Tensor, steps: Tensor) -> Tensor:
        tau = timestamps(steps, self.d).expand(x.shape[0], -1, -1)
        result: Tensor = self.w2(torch.cat([self.w1(x), tau], dim=-1))
        return result


class AgentAwareAttention(nn.Module):
    """Multi-head attention with separate same-agent and other-agent query/key projections (Eq. 10.2)."""

    def __init__(self, d: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.h, self.dk = heads, d // heads
        self.q_self, self.k_self = nn.Linear(d, d), nn.Linear(d, d)
        self.q_other, self.k_other = nn.Linear(d, d), nn.Linear(d, d)
        self.v, self.o = nn.Linear(d, d), nn.Linear(d, d)
        self.drop = nn.Dropout(dropout)

    def _split(self, x: Tensor) -> Tensor:
        return x.reshape(x.shape[0], x.shape[1], self.h, self.dk).transpose(1, 2)

    def keys(self, kv: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The keys' projections (same-agent key, other-agent key, value), each (B, heads, Lk, dk).

        Computed once per key: the autoregressive decoder keeps them from step to step, and the
        context's once for all samples (its batch of 1 broadcasts against the queries' B)."""
        return self._split(self.k_self(kv)), self._split(self.k_other(kv)), self._split(self.v(kv))

    def attend(self, q: Tensor, keys: tuple[Tensor, Tensor, Tensor], same: Tensor, allowed: Tensor) -> Tensor:
        """q (B, Lq, d) against projected keys (see `keys`); same/allowed (Lq, Lk) bool."""
        k_self, k_other, v = keys
        a_self = self._split(self.q_self(q)) @ k_self.transpose(-1, -2)
        a_other = self._split(self.q_other(q)) @ k_other.transpose(-1, -2)
        m = same.to(q.dtype)
        a = (m * a_self + (1.0 - m) * a_other) / math.sqrt(self.dk)
        a = a.masked_fill(~allowed, -1e9)
        w = self.drop(torch.softmax(a, dim=-1))
        out = (w @ v).transpose(1, 2).reshape(q.shape[0], q.shape[1], -1)
        result: Tensor = self.o(out)
        return result

    def forward(self, q: Tensor, kv: Tensor, same: Tensor, allowed: Tensor) -> Tensor:
        """q (B, Lq, d), kv (B, Lk, d); same/allowed (Lq, Lk) bool: same agent / may attend."""
        return self.attend(q, self.keys(kv), same, allowed)


class EncoderLayer(nn.Module):
    def __init__(self, d: int, heads: int, ff: int, dropout: float) -> None:
        super().__init__()
        self.attn = AgentAwareAttention(d, heads, dropout)
        self.ff = nn.Sequential(nn.Linear(d, ff), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ff, d))
        self.n1, self.n2 = nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, same: Tensor, allowed: Tensor) -> Tensor:
        x = self.n1(x + self.drop(self.attn(x, x, same, allowed)))
        result: Tensor = self.n2(x + self.drop(self.ff(x)))
        return result


class DecoderLayer(nn.Module):
    def __init__(self, d: int, heads: int, ff: int, dropout: float) -> None:
        super().__init__()
        self.self_attn = AgentAwareAttention(d, heads, dropout)
        self.cross = AgentAwareAttention(d, heads, dropout)
        self.ff = nn.Sequential(nn.Linear(d, ff), nn.ReLU(), nn.Dropout(dropout), nn.Linear(ff, d))
        self.n1, self.n2, self.n3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: Tensor, mem: Tensor, masks: tuple[Tensor, Tensor, Tensor, Tensor]) -> Tensor:
        """The whole sequence x (B, L, d) at once (the posterior's future encoder)."""
        return self.step(x, self.self_attn.keys(x), self.cross.keys(mem), masks)

    def step(
        self,
        x: Tensor,
        self_keys: tuple[Tensor, Tensor, Tensor],
        mem_keys: tuple[Tensor, Tensor, Tensor],
        masks: tuple[Tensor, Tensor, Tensor, Tensor],
    ) -> Tensor:
        """Queries x (B, Lq, d) against projected keys: those of the sequence so far and of the context."""
        s_same, s_allowed, c_same, c_allowed = masks
        x = self.n1(x + self.drop(self.self_attn.attend(x, self_keys, s_same, s_allowed)))
        x = self.n2(x + self.drop(self.cross.attend(x, mem_keys, c_same, c_allowed)))
        result: Tensor = self.n3(x + self.drop(self.ff(x)))
        return result


def seq_index(scene: Tensor, steps: int) -> tuple[Tensor, Tensor, Tensor]:
    """Agent, timestep and scene of each element of a time-major sequence of N agents × `steps`."""
    n = scene.shape[0]
    agent = torch.arange(n).repeat(steps)
    t = torch.arange(steps).repeat_interleave(n)
    return agent, t, scene.repeat(steps)


def features(pos: Tensor, first_vel: Tensor | None = None) -> Tensor:
    """(N, T, 4): position and per-step displacement (the first one given or zero)."""
    first = pos[:, :1] if first_vel is None else pos[:, :1] - first_vel[:, None]
    vel = pos - torch.cat([first, pos[:, :-1]], dim=1)
    return torch.cat([pos, vel], dim=-1)


def flat(x: Tensor) -> Tensor:
    """(B, N, T, F) → (B, T·N, F), time-major."""
    return x.transpose(1, 2).reshape(x.shape[0], x.shape[1] * x.shape[2], x.shape[3])


def sampler_hidden(a: Args) -> tuple[int, ...]:
    """The DLow sampler MLP's hidden sizes (--sampler-hidden "512,256"; default one layer of --mlp)."""
    try:
        sizes = tuple(int(x) for x in a.sampler_hidden.split(",")) if a.sampler_hidden else (a.mlp,)
    except ValueError as err:
        raise ForecastError(
            f"--sampler-hidden {a.sampler_hidden!r}: comma-separated layer sizes, e.g. 512,256"
        ) from err
    if not sizes or min(sizes) < 1:
        raise ForecastError(f"--sampler-hidden {a.sampler_hidden!r}: every layer needs at least one unit")
    return sizes


class AgentFormer(nn.Module):
    """Past encoder, learned prior, future encoder (posterior), autoregressive decoder, DLow sampler."""

    def __init__(self, a: Args) -> None:
        super().__init__()
        self.a = a
        d = a.d_model
        self.past_in = TimeEncoder(4, d)
        self.enc = nn.ModuleList([EncoderLayer(d, a.heads, a.ff, a.dropout) for _ in range(a.enc_layers)])
        self.prior = mlp(d, 2 * a.dz, (a.mlp,))
        self.fut_in = TimeEncoder(4, d)
        self.fut = nn.ModuleList([DecoderLayer(d, a.heads, a.ff, a.dropout) for _ in range(a.dec_layers)])
        self.post = mlp(d, 2 * a.dz, (a.mlp,))
        self.dec_in = TimeEncoder(4 + a.dz, d)
        self.dec = nn.ModuleList([DecoderLayer(d, a.heads, a.ff, a.dropout) for _ in range(a.dec_layers)])
        self.out = mlp(d, 2, (a.mlp,))
        head = self.out[-1]
        assert isinstance(head, nn.Linear)
        nn.init.zeros_(head.weight)  # start as constant velocity (see decode)
        nn.init.zeros_(head.bias)
        self.sampler = mlp(d, 2 * a.k * a.dz, sampler_hidden(a))

    @staticmethod
    def pool(x: Tensor, n: int) -> Tensor:
        """Agent-wise mean over timesteps: (B, T·N, d) → (B, N, d)."""
        return x.reshape(x.shape[0], -1, n, x.shape[-1]).mean(dim=1)

    def encode(self, past: Tensor, scene: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Context C (1, 8N, d), prior mean and log-variance (N, dz)."""
        n = past.shape[0]
        agent, t, sc = seq_index(scene, PAST_STEPS)
        x = self.past_in(flat(features(past)[None]), t)
        same, allowed = agent[:, None] == agent[None, :], sc[:, None] == sc[None, :]
        for layer in self.enc:
            x = layer(x, same, allowed)
        mu, logvar = self.prior(self.pool(x, n)[0]).chunk(2, dim=-1)
        return x, mu, logvar

    def posterior(self, ctx: Tensor, past: Tensor, future: Tensor, scene: Tensor) -> tuple[Tensor, Tensor]:
        n = past.shape[0]
        _, t, _ = seq_index(scene, FUTURE_STEPS)
        y = self.fut_in(flat(features(future, past[:, -1] - past[:, -2])[None]), t + PAST_STEPS)
        qa, _, qs = seq_index(scene, FUTURE_STEPS)
        ka, _, ks = seq_index(scene, PAST_STEPS)
        # the posterior sees the whole future: no causal mask here
        masks = (
            qa[:, None] == qa[None, :],
            qs[:, None] == qs[None, :],
            qa[:, None] == ka[None, :],
            qs[:, None] == ks[None, :],
        )
        for layer in self.fut:
            y = layer(y, ctx, masks)
        mu, logvar = self.post(self.pool(y, n)[0]).chunk(2, dim=-1)
        return mu, logvar

    def decode(self, ctx: Tensor, past: Tensor, z: Tensor, scene: Tensor) -> Tensor:
        """(B, N, 12, 2), autoregressively: each step's output is fed back as the next input.

        Each step is the constant-velocity step (the last observed displacement) plus the decoder's
        offset, so a decoder that outputs zero is the constant-velocity model; it starts there.
        The decoder is causal (a step sees the steps before it, never after), so each step computes
        only its own N rows in every layer, against the keys kept from the steps before (a key cache),
        and the context's keys are projected once for all B samples: the same numbers as decoding the
        whole sequence again at every step, at a fraction of the cost.
        """
        b, n = z.shape[0], past.shape[0]
        v_obs = (past[:, -1] - past[:, -2])[None].expand(b, -1, -1)
        pos, vel = past[None, :, -1].expand(b, -1, -1), v_obs
        agent = torch.arange(n)
        layers: list[DecoderLayer] = [layer for layer in self.dec if isinstance(layer, DecoderLayer)]
        mem_keys = [layer.cross.keys(ctx) for layer in layers]
        cross = (agent[:, None] == agent.repeat(PAST_STEPS)[None], scene[:, None] == scene.repeat(PAST_STEPS)[None])
        cache: list[list[tuple[Tensor, Tensor, Tensor]]] = [[] for _ in layers]
        out = []
        for t in range(FUTURE_STEPS):
            steps = torch.full((n,), PAST_STEPS - 1 + t, dtype=torch.int64)
            x = self.dec_in(torch.cat([pos, vel, z], dim=-1), steps)  # this step's N rows (B, N, d)
            # this step's rows see every step so far (the earlier ones: causal), in their own scene
            masks = (
                agent[:, None] == agent.repeat(t + 1)[None],
                scene[:, None] == scene.repeat(t + 1)[None],
                *cross,
            )
            for layer, kept, mem in zip(layers, cache, mem_keys, strict=True):
                kept.append(layer.self_attn.keys(x))
                k_self, k_other, v = (torch.cat(part, dim=2) for part in zip(*kept, strict=True))
                x = layer.step(x, (k_self, k_other, v), mem, masks)
            step = v_obs + self.out(x)
            pos, vel = pos + step, step
            out.append(pos)
        return torch.stack(out, dim=2)

    def sample_codes(
        self, ctx: Tensor, eps: Tensor, n: int, mu_p: Tensor, logvar_p: Tensor
    ) -> tuple[Tensor, Tensor, Tensor]:
        """DLow (Eq. 10.8): z_k = A_k ε + b_k, A_k diagonal and non-singular, generated from pooled C.

        A_k and b_k are expressed relative to the prior (A_k = σ_p·exp(a_k), b_k = μ_p + σ_p·β_k), so an
        untrained sampler starts at the prior. Returns z (K, N, dz), log A_k and b_k.
        """
        p = self.sampler(self.pool(ctx, n)[0]).reshape(n, 2, self.a.k, self.a.dz)
        sigma = torch.exp(0.5 * logvar_p)[None]
        log_a = p[:, 0].transpose(0, 1) + 0.5 * logvar_p[None]
        b = mu_p[None] + sigma * p[:, 1].transpose(0, 1)
        return torch.exp(log_a) * eps[None] + b, log_a, b

    # which codes inference decodes, chosen on val (choose_latent): "sampler" (z_k = A_k ε + b_k), "mean" (the
    # sampler's means z_k = b_k, as AgentFormer's code infers: K deterministic codes per agent) or "prior"
    # (K independent prior draws)
    latent = "sampler"

    def forward(self, past: Tensor, eps: Tensor) -> Tensor:
        """Inference: K joint samples (K, N, 12, 2) of one scene from centred `past` (N, 8, 2), noise (K, N, dz).

        The sampler uses eps[0] (one ε per agent, Eq. 10.8); prior sampling uses all K; "mean" none (the
        graph keeps the input, multiplied by 0, so that every exported model has one interface).
        """
        scene = torch.zeros_like(past[:, 0, 0]).to(torch.int64)
        ctx, mu_p, logvar_p = self.encode(past, scene)
        if self.latent == "prior":
            z = mu_p[None] + torch.exp(0.5 * logvar_p)[None] * eps
        else:
            e = eps[0] * 0.0 if self.latent == "mean" else eps[0]
            z, _, _ = self.sample_codes(ctx, e, past.shape[0], mu_p, logvar_p)
        return self.decode(ctx, past, z, scene)


# 3. Data batches and the losses' pieces: physpose.training.agentformer_batches


# ----------------------------------------------------------------------------------------------
# 4. Export and evaluation


def export_onnx(model: AgentFormer, path: Path, agents: int = 4) -> None:
    """The whole inference (encoder, prior-free sampler, unrolled autoregressive decoder) as one graph."""
    model.eval()
    past = torch.randn(agents, PAST_STEPS, 2)
    eps = torch.randn(model.a.k, agents, model.a.dz)
    toolkit.export_onnx(
        model,
        (past, eps),
        path,
        ["past", "eps"],
        ["samples"],
        {"past": {0: "agents"}, "eps": {1: "agents"}, "samples": {1: "agents"}},
    )


LATENTS = ("sampler", "mean", "prior")


@torch.no_grad()
def evaluate(
    model: AgentFormer, samples: list[Sample], seed: int = 0, latent: str | None = None
) -> tuple[float, float]:
    """Best-of-K ADE/FDE of the K joint samples that `latent` (default: the model's own) decodes."""
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    rows = []
    saved = model.latent
    model.latent = saved if latent is None else latent
    for s in samples:
        past = torch.tensor(s.past, dtype=torch.float32)
        eps = torch.randn(model.a.k, s.num_agents, model.a.dz, generator=gen)
        rows.append(agent_errors(model(past, eps).numpy(), s.future))
    model.latent = saved
    e = summarize(rows)
    return e.ade, e.fde


def choose_latent(model: AgentFormer, val: list[Sample]) -> dict[str, Any]:
    """The sampler's codes, its means or independent prior draws, whichever has the lowest val ADE (model
    selection on val; ties go to the earlier of LATENTS)."""
    errors = {latent: evaluate(model, val, latent=latent) for latent in LATENTS}
    model.latent = min(LATENTS, key=lambda k: errors[k][0])
    print("val ADE/FDE: " + ", ".join(f"{k} {e[0]:.3f}/{e[1]:.3f}" for k, e in errors.items()) + f" → {model.latent}")
    names = {"sampler": "val_sampler", "mean": "val_sampler_mean", "prior": "val_prior_draws"}
    return {
        "latent": model.latent,
        **{names[k]: [round(e[0], 4), round(e[1], 4)] for k, e in errors.items()},
        "choice_samples": len(val),
    }


# ----------------------------------------------------------------------------------------------
# 5. Training


def reexport(a: Args) -> Path:
    """Export `<out>/<fold>.pt` again (same weights, current graph code), keeping the card's facts."""
    out = Path(a.out)
    card_path = out / f"{a.fold}.json"
    card = json.loads(card_path.read_text())
    model = AgentFormer(Args(**{**dataclasses.asdict(a), **card["arguments"]}))
    model.load_state_dict(torch.load(out / f"{a.fold}.pt", weights_only=True))
    val_all = load_fold(a.fold, "val", a.data)
    val = [val_all[i] for i in np.random.default_rng(0).permutation(len(val_all))[: a.val_samples]]
    choice = choose_latent(model, val)
    onnx_path = out / f"{a.fold}.onnx"
    export_onnx(model, onnx_path)
    from physpose.trajectories.card import write_card

    keep = {k: v for k, v in card.items() if k not in ("sha256",)}
    if choice["latent"] != card.get("latent", "sampler"):
        val_final = [val_all[i] for i in np.random.default_rng(0).permutation(len(val_all))[:300]]
        keep["val_ade"], keep["val_fde"] = (round(x, 4) for x in evaluate(model, val_final))
    write_card(onnx_path, {**keep, **choice})
    print(f"re-exported {onnx_path}", flush=True)
    return onnx_path


def cvae_path(checkpoint: Path) -> Path:
    """Where a run keeps its state at the CVAE's end: <fold>.cvae.ckpt beside <fold>.ckpt."""
    return checkpoint.with_suffix(".cvae.ckpt")


def cvae_end(path: Path, a: Args) -> dict[str, Any]:
    """Another run's state at its CVAE's end (`--sampler-from`), for a new sampler on that CVAE: every
    argument but the sampler's and a sitting's must be the same as that run's."""
    shaping = {k: v for k, v in dataclasses.asdict(Args()).items() if k not in SITTING_ARGS + SAMPLER_ARGS}
    st = Checkpointer(path).load({k: getattr(a, k) for k in shaping}, shaping)
    if (st["stage"], st["epoch"], st["batch"]) != ("sampler", 0, 0):
        raise CheckpointError(
            f"{path}: not written at a CVAE's end (stage {st['stage']}, epoch {st['epoch']}, batch {st['batch']}); "
            f"give the run's {cvae_path(Path('<fold>.ckpt')).name}"
        )
    return st


def training_epochs(series: dict[str, dict[str, list[float]]], every: int, per_epoch: int) -> dict[str, Any]:
    """How much training the card's model got, from its curves: the CVAE's steps (one loss point per `every`
    steps, the last of each stage partial) and epochs of `per_epoch` batches, the sampler's epochs (one val
    point each) and which of them was kept (the best val ADE). With --sampler-from, the CVAE's figures are
    those of the run the CVAE came from (its curves travel in the checkpoint)."""
    cvae_steps = len(series.get("cvae", {}).get("total", [])) * every
    sampler_val = series.get("sampler", {}).get("val_ade", [])
    return {
        "cvae": round(cvae_steps / max(per_epoch, 1), 1),
        "cvae_steps": cvae_steps,
        "cvae_batches_per_epoch": per_epoch,
        "sampler": len(sampler_val),
        "sampler_kept": int(np.argmin(sampler_val)) + 1 if sampler_val else 0,
        "note": f"from the curves: cvae_steps within {every} of the true count per sitting",
    }


def main(argv: list[str] | None = None, args: Args | None = None) -> dict[str, Any]:
    a = args or parse(argv)
    if a.sampler_diversity not in ("scene", "agent"):
        raise ForecastError(f"--sampler-diversity must be scene or agent, not {a.sampler_diversity!r}")
    if a.export_only:
        return {"onnx": str(reexport(a))}
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    rng = np.random.default_rng(a.seed)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    train = load_fold(a.fold, "train", a.data, stride=a.train_stride)
    val_all = load_fold(a.fold, "val", a.data)
    perm = np.random.default_rng(0).permutation(len(val_all))
    val = [val_all[i] for i in perm[: a.val_samples]]
    val_final = [val_all[i] for i in perm[: a.final_val_samples]]  # the card's val numbers
    print(f"{a.fold}: {len(train)} training samples, {len(val)} of {len(val_all)} val samples", flush=True)
    model = AgentFormer(a)
    params = sum(p.numel() for p in model.parameters())
    print(f"model: {params} parameters", flush=True)
    curves = Curves()
    ck = Checkpointer(
        Path(a.checkpoint or out / f"{a.fold}.ckpt"),
        60 * a.checkpoint_minutes,
        60 * a.sitting_minutes,
        a.stop_after_steps,
    )
    run = {k: v for k, v in dataclasses.asdict(a).items() if k not in SITTING_ARGS}
    defaults = {k: v for k, v in dataclasses.asdict(Args()).items() if k not in SITTING_ARGS}
    st: dict[str, Any] = {"stage": "cvae", "epoch": 0, "batch": 0, "spent": 0.0, "train_s": 0.0}
    resuming = a.resume or bool(a.sampler_from)
    # a new sampler on another run's CVAE (--sampler-seed, --sampler-hidden): its own initial weights, batch
    # order and optimiser, the CVAE's weights loaded (resumed later, it is that run's own checkpoint)
    fresh = bool(a.sampler_from) and not a.resume and (a.sampler_seed != 0 or a.sampler_hidden != "")
    if resuming:
        # a checkpoint from before an argument existed reads it at its default
        st = ck.load(run, defaults) if a.resume else cvae_end(Path(a.sampler_from), a)
        weights = {k: v for k, v in st["model"].items() if not (fresh and k.startswith("sampler."))}
        model.load_state_dict(weights, strict=not fresh)
        curves.series = st["curves"]
        torch.set_rng_state(st["torch_rng"])
        if fresh:
            torch.manual_seed(a.sampler_seed)
            for layer in model.sampler.modules():
                if isinstance(layer, nn.Linear):
                    layer.reset_parameters()
            rng = np.random.default_rng(a.sampler_seed)
            st["epoch_rng"] = rng_state(rng)
            st["best"] = copy.deepcopy(model.sampler.state_dict())
        print(
            f"resumed {ck.path if a.resume else a.sampler_from}: {st['stage']} epoch {st['epoch'] + 1}, "
            f"batch {st['batch']}",
            flush=True,
        )
    started = time.monotonic() - st["train_s"]

    def save(stage: str, epoch: int, batch: int, spent: float, epoch_rng: dict[str, Any], **more: Any) -> None:
        ck.save(
            {
                "run": run,
                "stage": stage,
                "epoch": epoch,
                "batch": batch,
                "spent": spent,
                "train_s": time.monotonic() - started,
                "model": model.state_dict(),
                "opt": opt.state_dict(),
                "curves": curves.series,
                "torch_rng": torch.get_rng_state(),
                "epoch_rng": epoch_rng,
                **more,
            }
        )

    def optimise(loss: Tensor) -> float:
        opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
        ck.step()
        return float(loss.detach())

    def pause(stage_name: str, epoch: int, batch: int, spent: float, epoch_rng: dict[str, Any], **more: Any) -> bool:
        """Writes the checkpoint when it is due; True when the sitting is over (state written)."""
        if ck.due() or ck.sitting_over():
            save(stage_name, epoch, batch, spent, epoch_rng, **more)
        return ck.sitting_over()

    def epoch_batches(
        resumed: bool, size: int, max_agents: int
    ) -> tuple[dict[str, Any], list[tuple[Tensor, ...]], int]:
        """The epoch's generator state, its batches and the first batch to run: resuming into the saved
        epoch, the saved order and the batch after the last one done."""
        if resumed:
            set_rng_state(rng, st["epoch_rng"])
        state = rng_state(rng)
        return state, batches(train, size, rng, augment=True, max_agents=max_agents), st["batch"] if resumed else 0

    def stopped() -> dict[str, Any]:
        print(f"stopped after {ck.steps} steps this sitting; go on with --resume ({ck.path})", flush=True)
        return {"stopped": True, "checkpoint": str(ck.path)}

    # 5a. CVAE: ELBO (MSE + KL clipped from below at kl_min) and the variety loss, on autoregressive
    # rollouts (the posterior's code and `variety_samples` prior codes decoded together). The learning
    # rate follows a cosine over the wall-clock budget (over all sittings), so a loaded machine still ends
    # at a low rate.
    cvae = [p for n_, p in model.named_parameters() if not n_.startswith("sampler")]
    opt = torch.optim.Adam(cvae, lr=a.lr)
    if st["stage"] == "cvae":
        stage = Budget(60 * a.cvae_minutes, st["spent"])
        if resuming:
            opt.load_state_dict(st["opt"])
        for epoch in range(st["epoch"], a.cvae_epochs):
            model.train()
            epoch_rng, bs, first = epoch_batches(resuming and epoch == st["epoch"], a.batch_scenes, a.max_agents)
            bar, total = Progress(f"cvae {epoch + 1:3d}", len(bs)), 0.0
            for i, (past, fut, scene) in enumerate(bs[first:], start=first):
                n = past.shape[0]
                stage.schedule(opt, a.lr)
                ctx, mu_p, lv_p = model.encode(past, scene)
                mu_q, lv_q = model.posterior(ctx, past, fut, scene)
                z = mu_q + torch.randn_like(mu_q) * torch.exp(0.5 * lv_q)
                zp = mu_p[None] + torch.randn(a.variety_samples, n, a.dz) * torch.exp(0.5 * lv_p)[None]
                pred = model.decode(ctx, past, torch.cat([z[None], zp]), scene)  # (1 + S, N, 12, 2)
                per = ((pred - fut[None]) ** 2).sum(dim=(2, 3))  # (1 + S, N)
                mse = per[0].sum() / n
                kl = gauss_kl(mu_q, lv_q, mu_p, lv_p).sum() / n
                variety = per[1:].min(dim=0).values.sum() / n
                loss = mse + kl.clamp_min(a.kl_min) + variety
                total += optimise(loss)
                curves.add("cvae", total=loss.item(), mse=mse.item(), kl=kl.item(), variety=variety.item())
                bar.update(i, total / (i + 1 - first))
                if stage.over():
                    break
                if pause("cvae", epoch, i + 1, stage.spent(), epoch_rng):
                    return stopped()
            if stage.over():
                print(f"cvae: time budget reached after {epoch + 1} epochs", flush=True)
                break
        curves.flush("cvae")
        ade, fde = evaluate(model, val, latent="prior")
        curves.point("cvae", "val_ade", ade)
        print(f"cvae: val ADE/FDE with {a.k} prior samples {ade:.3f}/{fde:.3f}", flush=True)

    # 5b. Trajectory sampler (Eq. 10.9) with the CVAE frozen, on autoregressive rollouts. The coverage
    # term takes the best sample per agent, as the metric does; the sampler of the best val epoch is kept.
    for p in cvae:
        p.requires_grad_(False)
    opt = torch.optim.Adam(model.sampler.parameters(), lr=a.lr)
    in_sampler = resuming and st["stage"] == "sampler"
    stage = Budget(60 * a.sampler_minutes, st["spent"] if in_sampler else 0.0)
    best = (math.inf, copy.deepcopy(model.sampler.state_dict()))
    first_epoch = 0
    if in_sampler:
        if not fresh:  # (a new sampler starts its own optimiser)
            opt.load_state_dict(st["opt"])
        best = (st["best_ade"], st["best"])
        first_epoch = st["epoch"]
    else:
        save("sampler", 0, 0, 0.0, rng_state(rng), best_ade=best[0], best=best[1])  # the CVAE's end ...
        shutil.copyfile(ck.path, cvae_path(ck.path))  # ... kept apart: a new sampler can start from it
    for epoch in range(first_epoch, a.sampler_epochs):
        model.eval()  # dropout off in the frozen CVAE
        resumed = in_sampler and epoch == st["epoch"]
        epoch_rng, bs, first = epoch_batches(resumed, a.sampler_batch_scenes, a.sampler_max_agents)
        bar, total = Progress(f"samp {epoch + 1:3d}", len(bs)), 0.0
        for i, (past, fut, scene) in enumerate(bs[first:], start=first):
            n, groups = past.shape[0], int(scene.max()) + 1
            stage.schedule(opt, a.lr)
            with torch.no_grad():
                ctx, mu_p, lv_p = model.encode(past, scene)
            eps = torch.zeros(n, a.dz) if a.sampler_mean else torch.randn(n, a.dz)  # AgentFormer's train_w_mean
            z, log_a, b = model.sample_codes(ctx, eps, n, mu_p, lv_p)
            pred = model.decode(ctx, past, z, scene)  # (K, N, 12, 2)
            cover = ((pred - fut[None]) ** 2).sum(dim=(2, 3)).min(dim=0).values.sum() / n
            kl = gauss_kl(b, 2 * log_a, mu_p[None], lv_p[None]).sum() / (n * a.k)
            flatp = pred.reshape(a.k, n, -1)
            d2 = ((flatp[:, None] - flatp[None]) ** 2).sum(-1)  # (K, K, N)
            if a.sampler_diversity == "scene":
                d2 = scene_sum(d2, scene, groups)  # (K, K, G)
            off = ~torch.eye(a.k, dtype=torch.bool)
            div = torch.exp(-d2 / a.sigma_d)[off].mean()
            loss = a.sampler_recon * cover + a.sampler_kl * kl.clamp_min(a.sampler_kl_min) + a.sampler_div * div
            total += optimise(loss)
            curves.add("sampler", total=loss.item(), cover=cover.item(), kl=kl.item(), diversity=div.item())
            bar.update(i, total / (i + 1 - first))
            if stage.over():
                break
            if pause("sampler", epoch, i + 1, stage.spent(), epoch_rng, best_ade=best[0], best=best[1]):
                return stopped()
        curves.flush("sampler")
        ade, fde = evaluate(model, val, latent="mean" if a.sampler_mean else "sampler")
        curves.point("sampler", "val_ade", ade)
        print(f"sampler epoch {epoch + 1}: val ADE/FDE {ade:.3f}/{fde:.3f}", flush=True)
        if ade < best[0]:
            best = (ade, copy.deepcopy(model.sampler.state_dict()))
        if stage.over():
            print(f"sampler: time budget reached after {epoch + 1} epochs", flush=True)
            break
    model.sampler.load_state_dict(best[1])
    train_s = time.monotonic() - started

    # 6. Export, check, card.
    choice = choose_latent(model, val)
    onnx_path = out / f"{a.fold}.onnx"
    torch.save(model.state_dict(), out / f"{a.fold}.pt")  # not committed (models/agentformer/.gitignore)
    export_onnx(model, onnx_path)
    ade, fde = evaluate(model, val_final)
    loss_curve_png(
        out / f"{a.fold}_loss.png",
        curves.series,
        curves.every,
        a.fold,
        stages=("cvae", "sampler"),
        twin="val_ade",
        twin_label="val ADE (m)",
        ylabel="loss (m², per agent)",
    )
    from physpose.trajectories.card import write_card

    card = write_card(
        onnx_path,
        {
            "fold": a.fold,
            "parameters": params,
            "train_seconds": round(train_s, 1),
            "train_samples": len(train),
            "val_samples": len(val_final),
            "val_ade": round(ade, 4),
            "val_fde": round(fde, 4),
            **choice,
            "arguments": dataclasses.asdict(a),
            "curves": {"every_steps": curves.every, **curves.series},
            "epochs": training_epochs(curves.series, curves.every, math.ceil(len(train) / a.batch_scenes)),
        },
    )
    print(f"val ADE/FDE {ade:.3f}/{fde:.3f}; wrote {onnx_path} and {card} in {train_s:.0f} s", flush=True)
    return {"onnx": str(onnx_path), "val_ade": ade, "val_fde": fde, "train_seconds": train_s}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="physpose train trajectories", description="Train AgentFormer on one fold")
    add_arguments(p)
    return p


def parse(argv: list[str] | None) -> Args:
    ns = parser().parse_args(argv)
    return Args(**vars(ns))


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1:])))
