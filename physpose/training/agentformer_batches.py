"""AgentFormer training's data batches (scenes as one sequence each, agents subsampled and rotated) and the
pieces of its losses that are not the network (Gaussian KL, per-scene sums)."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from physpose.trajectories.eth_ucy import Sample, random_rotation

__all__ = ["batches", "gauss_kl", "scene_sum", "subset"]


def gauss_kl(mu_q: Tensor, logvar_q: Tensor, mu_p: Tensor, logvar_p: Tensor) -> Tensor:
    """KL(N(mu_q, var_q) || N(mu_p, var_p)) summed over the last axis."""
    return 0.5 * (logvar_p - logvar_q + (logvar_q.exp() + (mu_q - mu_p) ** 2) / logvar_p.exp() - 1.0).sum(-1)


# ----------------------------------------------------------------------------------------------
# 3. Data batches


def subset(s: Sample, max_agents: int, rng: np.random.Generator) -> Sample:
    """At most `max_agents` random agents of `s`, re-centred on the mean of their past positions."""
    if s.num_agents <= max_agents:
        return s
    keep = np.sort(rng.choice(s.num_agents, max_agents, replace=False))
    c = s.past[keep].reshape(-1, 2).mean(axis=0)
    return Sample(s.scene, s.frame, s.ids[keep], s.past[keep] - c, s.future[keep] - c, s.centre + c)


def batches(
    samples: list[Sample], size: int, rng: np.random.Generator, augment: bool, max_agents: int = 1 << 30
) -> list[tuple[Tensor, ...]]:
    """Scenes grouped into one sequence each: past, future (float32), scene index per agent."""
    order = rng.permutation(len(samples))
    out: list[tuple[Tensor, ...]] = []
    for start in range(0, len(order), size):
        group = [subset(samples[i], max_agents, rng) for i in order[start : start + size]]
        group = [random_rotation(s, rng) for s in group] if augment else group
        past = torch.tensor(np.concatenate([s.past for s in group]), dtype=torch.float32)
        fut = torch.tensor(np.concatenate([s.future for s in group]), dtype=torch.float32)
        scene = torch.tensor(np.concatenate([np.full(s.num_agents, j) for j, s in enumerate(group)]))
        out.append((past, fut, scene))
    return out


def scene_sum(x: Tensor, scene: Tensor, groups: int) -> Tensor:
    """Sum of per-agent values (..., N) per scene → (..., groups)."""
    out = x.new_zeros((*x.shape[:-1], groups))
    return out.index_add(-1, scene, x)
