"""The numpy half of the learning toolkit (physpose.training.toolkit re-exports it): what the rollout workers
need without importing torch.

- `gae`: generalized advantage estimation over one episode, returning (advantages, returns).
- `NumpyMlp`: a ReLU MLP from the layer arrays of a torch nn.Sequential (toolkit.linear_layers), so the
  worker processes run the current policy without torch;
- `spread`: episodes spread over a process pool in interleaved chunks.

The running normaliser is physpose.policies.normalizer (the run time reads its frozen form) and the
fail-safe's calibration physpose.policies.failsafe.calibrate: both numpy, both outside training.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["NumpyMlp", "gae", "spread"]

S = TypeVar("S")

Array = NDArray[np.float64]


def gae(rewards: ArrayLike, values: ArrayLike, last_value: float, gamma: float, lam: float) -> tuple[Array, Array]:
    """(advantages, returns) of one episode by GAE(gamma, lambda) (Schulman et al. 2016).

    `values[t]` is V(s_t) of the state each reward was earned from; `last_value` is the value of the state
    the episode stopped in, s_T, after its last step: 0 when the episode ended in a terminal state (a fall,
    a failure), V(s_T) when it was cut at its horizon (truncation: the motion would have gone on, so the
    return goes on past the cut). This is the correct bootstrap; the older SimPoE trainer used V(s_{T-1}),
    the value of the last state *visited*, which counts that state's value one step too late.
    returns = advantages + values (the value function's regression targets; lam = 1: Monte Carlo returns
    bootstrapped at the cut)."""
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if r.shape != v.shape:
        raise ValueError(f"gae: {r.size} rewards but {v.size} values")
    delta = r + gamma * np.append(v[1:], float(last_value)) - v
    adv = np.zeros_like(delta)
    acc = 0.0
    for t in range(len(delta) - 1, -1, -1):
        acc = delta[t] + gamma * lam * acc
        adv[t] = acc
    return adv, adv + v


class NumpyMlp:
    """ReLU MLP from torch state-dict arrays (weight (out, in), bias), linear output, in float64."""

    def __init__(self, layers: list[tuple[Array, Array]]) -> None:
        self.layers = [(np.asarray(w, np.float64).T.copy(), np.asarray(b, np.float64)) for w, b in layers]

    def __call__(self, x: Array) -> Array:
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                x = np.maximum(x, 0.0)
        return x


def spread(
    pool: Any,
    run: Callable[[tuple[list[S], dict[str, Any]]], list[dict[str, Any]]],
    specs: Sequence[S],
    nets: dict[str, Any],
    chunks: int,
) -> list[dict[str, Any]]:
    """`run((chunk, nets))` over `chunks` interleaved chunks of the episode specs in a multiprocessing pool
    (long and short episodes mixed in each chunk); the results in the order the chunks finish."""
    parts = [list(specs[i::chunks]) for i in range(chunks)]
    out: list[dict[str, Any]] = []
    for part in pool.imap_unordered(run, [(c, nets) for c in parts if c]):
        out.extend(part)
    return out
