"""Forecasters behind one interface: the AgentFormer ONNX model (onnxruntime) and constant velocity.

A forecaster takes past positions (N, 8, 2) in any metric frame and returns K joint samples
(K, N, 12, 2) in the same frame, with weights (K,). Centring on the mean of the past positions (the
protocol the model was trained with) happens here, so callers pass world coordinates.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np
import numpy.typing as npt

from physpose.resources import share_dir
from physpose.trajectories.baselines import CVM_S_SIGMA_DEG, constant_velocity, constant_velocity_heading_noise, cvm_s
from physpose.trajectories.card import TrajectoryCard, read_card
from physpose.trajectories.errors import TrajectoryError
from physpose.trajectories.eth_ucy import FUTURE_STEPS, PAST_STEPS

__all__ = [
    "AgentFormerForecaster",
    "ConstantVelocity",
    "CvmS",
    "Forecaster",
    "make_forecaster",
    "model_path",
    "spatial_groups",
]

Array = npt.NDArray[np.float64]


class Forecaster(Protocol):
    name: str
    num_samples: int

    def forecast(self, past: npt.ArrayLike, seed: int = 0) -> tuple[Array, Array]: ...


def _check(past: npt.ArrayLike) -> Array:
    p = np.asarray(past, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (PAST_STEPS, 2):
        raise TrajectoryError(f"past must be (agents, {PAST_STEPS}, 2), got {p.shape}")
    return p


class ConstantVelocity:
    """Deterministic (K = 1), or K samples of Gaussian heading noise when `samples` > 1."""

    def __init__(self, samples: int = 1, sigma_deg: float = 25.0) -> None:
        self.num_samples, self.sigma_deg = samples, sigma_deg
        self.name = "constant velocity" if samples == 1 else f"constant velocity + heading noise (K={samples})"

    def forecast(self, past: npt.ArrayLike, seed: int = 0) -> tuple[Array, Array]:
        p = _check(past)
        if self.num_samples == 1:
            out = constant_velocity(p)
        else:
            out = constant_velocity_heading_noise(p, self.num_samples, self.sigma_deg, seed)
        return out, np.full(self.num_samples, 1.0 / self.num_samples)


class CvmS:
    """CVM-S (Schöller et al. 2020): K samples of the last velocity, each turned by an N(0, sigma) angle."""

    def __init__(self, samples: int = 20, sigma_deg: float = CVM_S_SIGMA_DEG) -> None:
        self.num_samples, self.sigma_deg = samples, sigma_deg
        self.name = f"CVM-S (K={samples}, sigma {sigma_deg:g} deg)"

    def forecast(self, past: npt.ArrayLike, seed: int = 0) -> tuple[Array, Array]:
        out = cvm_s(_check(past), self.num_samples, self.sigma_deg, seed)
        return out, np.full(self.num_samples, 1.0 / self.num_samples)


def model_path(fold: str, models: str | Path | None = None) -> Path:
    """`models/agentformer/<fold>.onnx` of the package (or of `models`)."""
    root = Path(models) if models is not None else share_dir() / "models" / "agentformer"
    return root / f"{fold}.onnx"


def spatial_groups(last: Array, max_group: int) -> list[npt.NDArray[np.intp]]:
    """Agent indices split into groups of at most `max_group` nearby agents (by their last positions; 0: one group).

    Recursive median cuts across the wider axis: attention costs O(N²), so 50 agents as four groups of
    13 cost about a quarter of one group of 50, and the model was trained on at most 16 agents a scene.
    """
    out: list[npt.NDArray[np.intp]] = []
    todo = [np.arange(last.shape[0])]
    while todo:
        idx = todo.pop()
        if len(idx) <= max_group or max_group <= 0:
            out.append(idx)
            continue
        pts = last[idx]
        axis = int(np.argmax(pts.max(axis=0) - pts.min(axis=0)))
        order = idx[np.argsort(pts[:, axis], kind="stable")]
        half = len(order) // 2
        todo += [np.sort(order[half:]), np.sort(order[:half])]
    return sorted(out, key=lambda g: int(g.min()))


class AgentFormerForecaster:
    """The exported AgentFormer: encoder, DLow sampler and unrolled autoregressive decoder in one graph.

    Scenes with more than `max_group` agents are forecast as groups of nearby agents (0: never split).
    """

    def __init__(self, path: str | Path, threads: int = 1, max_group: int = 16) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        self.card: TrajectoryCard = read_card(self.path)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        self.session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        self.num_samples = self.card.samples
        self.dz = int(self.card.dz or 0)
        self.name = f"AgentFormer ({self.card.fold})"
        self.max_group = max_group

    def forecast(self, past: npt.ArrayLike, seed: int = 0) -> tuple[Array, Array]:
        p = _check(past)
        if p.shape[0] == 0:
            return np.zeros((self.num_samples, 0, FUTURE_STEPS, 2)), np.full(self.num_samples, 1 / self.num_samples)
        eps = np.random.default_rng(seed).standard_normal((self.num_samples, p.shape[0], self.dz)).astype(np.float32)
        out = np.empty((self.num_samples, p.shape[0], FUTURE_STEPS, 2))
        for g in spatial_groups(p[:, -1], self.max_group):
            centre = p[g].reshape(-1, 2).mean(axis=0)
            feed = {"past": (p[g] - centre).astype(np.float32), "eps": eps[:, g]}
            out[:, g] = np.asarray(self.session.run(["samples"], feed)[0], dtype=np.float64) + centre
        return out, np.full(self.num_samples, 1.0 / self.num_samples)


def make_forecaster(
    kind: str, fold: str = "eth", models: str | Path | None = None, threads: int = 1, max_group: int = 16
) -> Forecaster:
    """`agentformer` (the fold's ONNX model), `cv` (K = 1), `cv_noise` or `cvm_s` (K = 20)."""
    if kind == "agentformer":
        return AgentFormerForecaster(model_path(fold, models), threads, max_group)
    if kind == "cv":
        return ConstantVelocity(1)
    if kind == "cv_noise":
        return ConstantVelocity(20)
    if kind == "cvm_s":
        return CvmS(20)
    raise TrajectoryError(f"unknown forecaster {kind!r} (agentformer, cv, cv_noise, cvm_s)")
