"""Constant-velocity forecasters: the floor any learned model must clear.

- `constant_velocity`: each agent keeps its last observed displacement (K = 1);
- `constant_velocity_heading_noise`: K samples of that velocity turned by a Gaussian heading angle, sample
  0 kept straight (so best-of-K is never worse than K = 1);
- `cvm_s`: the sampled constant velocity model of Schöller et al. (RA-L 2020, "OUR-S"; their code
  github.com/cschoeller/constant_velocity_pedestrian_motion): every one of the K samples turned by its own
  N(0, sigma) angle, none kept straight. Their sigma is 25 degrees; ours, `CVM_S_SIGMA_DEG`, is chosen on
  the val splits (`physpose eval cvm --split val`, models/agentformer/README.md).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from physpose.trajectories.eth_ucy import FUTURE_STEPS

__all__ = ["CVM_S_SIGMA_DEG", "constant_velocity", "constant_velocity_heading_noise", "cvm_s"]

Array = npt.NDArray[np.float64]

# chosen on the five val splits, mean best-of-20 ADE (`physpose eval cvm --split val`; the README's sweep)
CVM_S_SIGMA_DEG = 20.0


def constant_velocity(past: npt.ArrayLike, steps: int = FUTURE_STEPS) -> Array:
    """(1, N, steps, 2): each agent keeps its last observed displacement per step."""
    p = np.asarray(past, dtype=np.float64)
    v = p[:, -1] - p[:, -2]
    t = np.arange(1, steps + 1, dtype=np.float64)
    return (p[:, -1, None, :] + t[None, :, None] * v[:, None, :])[None]


def constant_velocity_heading_noise(
    past: npt.ArrayLike,
    k: int = 20,
    sigma_deg: float = 25.0,
    seed: int = 0,
    steps: int = FUTURE_STEPS,
    *,
    keep_straight: bool = True,
) -> Array:
    """(k, N, steps, 2): the last velocity rotated by a Gaussian heading angle per sample and agent.

    With `keep_straight`, sample 0 keeps the unrotated heading so that the best-of-K can never be worse
    than K = 1.
    """
    p = np.asarray(past, dtype=np.float64)
    rng = np.random.default_rng(seed)
    angle = np.deg2rad(sigma_deg) * rng.standard_normal((k, p.shape[0]))
    if keep_straight:
        angle[0] = 0.0
    v = p[:, -1] - p[:, -2]
    c, s = np.cos(angle), np.sin(angle)
    vr = np.stack([c * v[None, :, 0] - s * v[None, :, 1], s * v[None, :, 0] + c * v[None, :, 1]], axis=-1)
    t = np.arange(1, steps + 1, dtype=np.float64)
    out: Array = p[None, :, -1, None, :] + t[None, None, :, None] * vr[:, :, None, :]
    return out


def cvm_s(
    past: npt.ArrayLike, k: int = 20, sigma_deg: float = CVM_S_SIGMA_DEG, seed: int = 0, steps: int = FUTURE_STEPS
) -> Array:
    """(k, N, steps, 2): CVM-S, each sample's last velocity turned by its own N(0, sigma_deg) angle."""
    return constant_velocity_heading_noise(past, k, sigma_deg, seed, steps, keep_straight=False)
