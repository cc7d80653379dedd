"""The two ETH/UCY protocols behind the published numbers, and the CVM-S sweep that reads both.

- **AgentFormer's** (physpose.trajectories.eth_ucy, the table of `physpose eval trajectories`): a sample is a
  scene window of 8 observed and 12 future steps; only the agents present in all 20 frames are scored;
  best-of-20 per agent, averaged over agents. Its code (github.com/Khrylx/AgentFormer, data/preprocessor.py
  `get_valid_id`, eval.py) does the same; its eth file is ours frame for frame (frames /10).
- **Schöller et al.'s** (the published CVM and CVM-S rows, github.com/cschoeller/constant_velocity_pedestrian_motion,
  ped_dataset.py and dataset_utils.py `Sample.slice`): each pedestrian's positions in frame order (gaps
  ignored), cut into windows of up to 20 by a sliding window of step 1, **keeping windows of 10 to 19
  positions**: 8 observed and a partial future of 2-11 steps, scored over the steps it has (ADE over them,
  FDE at its last); best-of-20 per window, averaged over windows.
`sweep` runs CVM-S over both for a list of angle noises, so that its sigma is chosen on val under our
protocol and the published figure is read under its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from physpose.trajectories.baselines import constant_velocity_heading_noise
from physpose.trajectories.errors import TrajectoryDataNotFound, TrajectoryError
from physpose.trajectories.eth_ucy import FUTURE_STEPS, PAST_STEPS, fold_dir, load_fold, read_table
from physpose.trajectories.evaluation import evaluate
from physpose.trajectories.forecaster import CvmS

__all__ = ["PROTOCOLS", "Window", "pedestrian_windows", "schoeller_errors", "sweep", "sweep_table"]

Array = npt.NDArray[np.float64]

PROTOCOLS = ("agentformer", "schoeller")
MIN_LENGTH = 10  # Schöller et al.'s min_sequence_length: 8 observed + at least 2 future positions


@dataclass(frozen=True)
class Window:
    """One pedestrian's window under Schöller et al.'s protocol: past (8, 2), future (L, 2), 2 <= L <= 12."""

    past: Array
    future: Array


def pedestrian_windows(table: Array, min_length: int = MIN_LENGTH) -> list[Window]:
    """Every sliding window (step 1) of each pedestrian's positions with at least `min_length` of them."""
    if min_length <= PAST_STEPS:
        raise TrajectoryError(f"min_length {min_length}: must leave a future after {PAST_STEPS} observed positions")
    total = PAST_STEPS + FUTURE_STEPS
    out: list[Window] = []
    for pid in np.unique(table[:, 1]):
        rows = table[table[:, 1] == pid]
        track = rows[np.argsort(rows[:, 0], kind="stable"), 2:4]
        for start in range(len(track)):
            w = track[start : start + total]
            if len(w) >= min_length:
                out.append(Window(w[:PAST_STEPS].copy(), w[PAST_STEPS:].copy()))
    return out


def schoeller_errors(
    windows: Sequence[Window], sigma_deg: float, samples: int = 20, seed: int = 0
) -> tuple[float, float]:
    """Mean over windows of best-of-K ADE (over the future steps a window has) and FDE (at its last)."""
    if not windows:
        raise TrajectoryError("no windows to evaluate")
    ades, fdes = np.empty(len(windows)), np.empty(len(windows))
    for i, w in enumerate(windows):
        pred = constant_velocity_heading_noise(w.past[None], samples, sigma_deg, seed + i, keep_straight=False)
        pred = pred[:, 0, : len(w.future)]  # (K, L, 2)
        dist = np.linalg.norm(pred - w.future[None], axis=-1)
        ades[i], fdes[i] = dist.mean(axis=1).min(), dist[:, -1].min()
    return float(ades.mean()), float(fdes.mean())


def _split_tables(fold: str, split: str, data: str | Path | None) -> list[Array]:
    files = sorted((fold_dir(fold, data) / split).glob("*.txt"))
    if not files:
        raise TrajectoryDataNotFound(f"no scene files in {fold_dir(fold, data) / split}")
    return [read_table(f) for f in files]


def sweep(
    folds: Sequence[str],
    split: str,
    sigmas: Sequence[float],
    protocol: str = "agentformer",
    data: str | Path | None = None,
    seed_offset: int = 0,
) -> dict[str, dict[float, tuple[float, float]]]:
    """fold -> sigma -> (ADE, FDE) of CVM-S (K = 20) under `protocol`."""
    if protocol not in PROTOCOLS:
        raise TrajectoryError(f"unknown protocol {protocol!r} ({', '.join(PROTOCOLS)})")
    out: dict[str, dict[float, tuple[float, float]]] = {}
    for fold in folds:
        out[fold] = {}
        if protocol == "agentformer":
            samples = load_fold(fold, split, data)
            for s in sigmas:
                e = evaluate(CvmS(20, s), samples, seed_offset)
                out[fold][s] = (e.ade, e.fde)
        else:
            windows = [w for t in _split_tables(fold, split, data) for w in pedestrian_windows(t)]
            for s in sigmas:
                out[fold][s] = schoeller_errors(windows, s, seed=seed_offset * len(windows))
    return out


def sweep_table(result: dict[str, dict[float, tuple[float, float]]], split: str, protocol: str) -> str:
    """Markdown: a row per sigma, the folds and their mean; the best mean ADE marked."""
    folds = list(result)
    sigmas = list(next(iter(result.values())))
    means = {
        s: (float(np.mean([result[f][s][0] for f in folds])), float(np.mean([result[f][s][1] for f in folds])))
        for s in sigmas
    }
    best = min(sigmas, key=lambda s: means[s][0])
    lines = [
        f"| CVM-S, K=20 ({split}, {protocol} protocol; ADE/FDE in m) | " + " | ".join([*folds, "mean"]) + " |",
        "|---" * (len(folds) + 2) + "|",
    ]
    for s in sigmas:
        mark = " (best mean ADE)" if s == best else ""
        cells = [f"{result[f][s][0]:.3f}/{result[f][s][1]:.3f}" for f in folds]
        lines.append(f"| sigma {s:g} deg{mark} | " + " | ".join(cells) + f" | {means[s][0]:.3f}/{means[s][1]:.3f} |")
    return "\n".join(lines)
