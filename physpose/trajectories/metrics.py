"""Best-of-K displacement errors as AgentFormer computes them.

For each agent: the minimum over the K samples of ADE and, separately, the minimum of FDE (the two
minima may come from different samples); then the mean over all agents of all samples.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from physpose.trajectories.errors import TrajectoryError

__all__ = ["Errors", "agent_errors", "summarize"]

Array = npt.NDArray[np.float64]


def agent_errors(samples: npt.ArrayLike, future: npt.ArrayLike) -> tuple[Array, Array]:
    """Per-agent (min-ADE, min-FDE) of `samples` (K, N, T, 2) against `future` (N, T, 2)."""
    s = np.asarray(samples, dtype=np.float64)
    y = np.asarray(future, dtype=np.float64)
    if s.ndim != 4 or s.shape[1:] != y.shape:
        raise TrajectoryError(f"samples must be (K, N, T, 2) matching future {y.shape}, got {s.shape}")
    dist = np.linalg.norm(s - y[None], axis=-1)  # (K, N, T)
    return dist.mean(axis=2).min(axis=0), dist[:, :, -1].min(axis=0)


@dataclass(frozen=True)
class Errors:
    ade: float
    fde: float
    agents: int

    def cell(self) -> str:
        return f"{self.ade:.3f}/{self.fde:.3f}"


def summarize(per_sample: Iterable[tuple[Array, Array]]) -> Errors:
    """Means over agents of the per-agent errors of several samples."""
    ades, fdes = [], []
    for ade, fde in per_sample:
        ades.append(ade)
        fdes.append(fde)
    if not ades:
        raise TrajectoryError("no agents to evaluate")
    a, f = np.concatenate(ades), np.concatenate(fdes)
    return Errors(float(a.mean()), float(f.mean()), int(a.size))
