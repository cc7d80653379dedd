"""Arguments of the AgentFormer training script, without torch (the CLI lists them before importing it)."""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass


@dataclass
class Args:
    fold: str = "eth"
    data: str | None = None  # data directory (else $PHYSPOSE_DATA, else ../shared/data)
    out: str = "models/agentformer"
    seed: int = 1
    d_model: int = 64
    heads: int = 4
    ff: int = 128
    enc_layers: int = 1
    dec_layers: int = 1
    dz: int = 16
    mlp: int = 128
    dropout: float = 0.1
    k: int = 20
    batch_scenes: int = 4
    lr: float = 1e-3
    cvae_epochs: int = 200  # the wall-clock budgets below end training first on two cores
    cvae_minutes: float = 18.0
    sampler_epochs: int = 50
    sampler_minutes: float = 7.0
    sampler_batch_scenes: int = 2  # the sampler decodes K rollouts autoregressively: smaller batches
    sampler_max_agents: int = 8
    variety_samples: int = 2
    kl_min: float = 2.0
    sigma_d: float = 10.0  # the sampler's diversity scale (AgentFormer's DLow d_scale)
    # the sampler's loss: sampler_recon · coverage + sampler_kl · max(KL, sampler_kl_min) + sampler_div ·
    # diversity (AgentFormer's DLow configs: recon 5, kld 0.1 clipped below at 10, diverse 5-20)
    sampler_recon: float = 1.0
    sampler_kl: float = 1.0
    sampler_kl_min: float = 0.0
    sampler_div: float = 1.0
    # the diversity term's pairwise distance: "scene" (the thesis' Eq. 10.9: the whole scene's sample against
    # another's) or "agent" (AgentFormer's code: each agent's samples apart, as best-of-K is scored)
    sampler_diversity: str = "scene"
    # AgentFormer's `train_w_mean`: the sampler trained on its means z_k = b_k (no ε), as it is then run
    # (K deterministic codes per agent; the card's latent "mean" when val chooses it)
    sampler_mean: bool = False
    # the sampler MLP's hidden sizes, comma-separated ("512,256": AgentFormer's qnet_mlp; "": one layer of `mlp`)
    sampler_hidden: str = ""
    # with --sampler-from: a new sampler's initial weights and batch order from this seed (0: the run's own
    # sampler and order, as an unbroken run continues; another hidden size always starts a new one)
    sampler_seed: int = 0
    # train only a sampler, on the CVAE of this checkpoint (written at the CVAE's end: <fold>.cvae.ckpt):
    # the sampler's arguments may differ from that run's, nothing else
    sampler_from: str = ""
    train_stride: int = 2
    max_agents: int = 16  # training samples keep a random subset of at most this many agents (cost is quadratic)
    val_samples: int = 100
    final_val_samples: int = 300  # the val samples behind the card's val numbers
    threads: int = 2
    export_only: bool = False  # re-export <out>/<fold>.pt with the current graph code, keep the card
    # training in several sittings (physpose.training.checkpoint): the state goes to `checkpoint` (default
    # <out>/<fold>.ckpt) every `checkpoint_minutes` and at each stage's end; `resume` goes on from it
    checkpoint: str = ""
    checkpoint_minutes: float = 5.0
    resume: bool = False
    sitting_minutes: float = 0.0  # stop this sitting after this long, state saved (0: no limit)
    stop_after_steps: int = 0  # ... or after this many optimiser steps (0: no limit)


# the arguments of the sampler stage alone (a run `--sampler-from` a CVAE may change them)
SAMPLER_ARGS = (
    "sampler_epochs",
    "sampler_minutes",
    "sampler_batch_scenes",
    "sampler_max_agents",
    "sigma_d",
    "sampler_recon",
    "sampler_kl",
    "sampler_kl_min",
    "sampler_div",
    "sampler_diversity",
    "sampler_mean",
    "sampler_hidden",
    "sampler_seed",
    "sampler_from",
)

# what a sitting may change without making it another run
SITTING_ARGS = (
    "out",
    "threads",
    "export_only",
    "checkpoint",
    "checkpoint_minutes",
    "resume",
    "sitting_minutes",
    "stop_after_steps",
    "data",
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """One --option per Args field, typed by its default."""
    for f in dataclasses.fields(Args):
        default = f.default
        if isinstance(default, bool):
            p.add_argument(f"--{f.name.replace('_', '-')}", action="store_true", help="(flag)")
            continue
        kind = type(default) if default is not None else str
        p.add_argument(f"--{f.name.replace('_', '-')}", type=kind, default=default, help=f"(default {default})")


def from_namespace(ns: argparse.Namespace) -> Args:
    return Args(**{f.name: getattr(ns, f.name) for f in dataclasses.fields(Args)})
