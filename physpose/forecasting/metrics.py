"""Diversity and accuracy metrics of stochastic forecasts (thesis chapters 8 and 9).

Every metric takes one forecast set `samples` of shape (K, T, D): K predicted futures of T frames, each
frame a D-vector (the flattened 3D joint coordinates of a pose, or D = 2 for a trajectory position), and,
where it measures accuracy, the ground-truth future `gt` of shape (T, D).

The distance between two frames is the L2 (Euclidean) norm of their difference over the *whole* D-vector
of the frame, i.e. over all joints and coordinates together, not a mean of per-joint distances:
``d_t(a, b) = ||a^t - b^t||_2`` with ``a^t in R^D``. The distance between two whole futures (for APD) is
the L2 norm of the flattened (T * D)-vector difference.

Definitions (quoted from the thesis):

* APD (§9.5, Metrics (1)): "average L2 distance between all pairs of motion samples ... computed as
  1/(K(K-1)) sum_i sum_{j != i} ||x_i - x_j||".
* ADE (§9.5 (2); §8.5 Metrics (1)): "average L2 distance over all time steps between the ground truth motion
  x^ and the closest sample".
* FDE (§9.5 (3); §8.5 (2)): "L2 distance between the final ground truth pose x^T and the closest sample's
  final pose ... min_{x in X} ||x^^T - x^T||".
* MMADE / MMFDE (§9.5 (4)-(5), defined in §8.5 Metrics): each example i is given the future set
  X^(i) = {x^(j) | ||psi^(j) - psi^(i)|| <= epsilon, j = 1..M} of all examples whose context (past) lies within
  epsilon of its own; "we compute metrics for each x in X^(i) and average the results".
* ASD (§8.5 (3)): "average L2 distance over all time steps between a forecasted sample x~_i and its closest
  neighbor x~_j in Y_f".
* FSD (§8.5 (4)): "L2 distance between the final position of a sample x~_i^T and its closest neighbor's
  final position x~_j^T".

Resolved ambiguities (see each function): ADE is the mean over frames of the per-frame L2 distance (the
words of §9.5; its printed formula ``(1/T) min ||x^ - x||`` taken literally would be the norm of the whole
flattened difference divided by T, which is not an average over time steps); §8.5 calls ADE/FDE an "MSE",
but §9.5 and Tables 9.1/9.2 use the L2 distance, which is what is implemented; the best-of-K minima of ADE
and FDE are taken independently (they may pick different samples); ASD and FSD each choose the closest
neighbour under their own distance (mean-over-frames for ASD, final-frame for FSD).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import numpy.typing as npt

from physpose.errors import ForecastError

__all__ = [
    "ForecastError",
    "ade",
    "apd",
    "asd",
    "fde",
    "fsd",
    "mm_ade",
    "mm_fde",
    "mmade",
    "mmfde",
    "multimodal_groups",
]

Array = npt.NDArray[np.float64]


def _samples(samples: npt.ArrayLike, name: str = "samples", min_k: int = 1) -> Array:
    s = np.asarray(samples, dtype=np.float64)
    if s.ndim != 3 or s.shape[0] < min_k or s.shape[1] < 1 or s.shape[2] < 1:
        raise ForecastError(f"{name} must have shape (K, T, D) with K >= {min_k}, T >= 1, D >= 1, got {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ForecastError(f"{name} of shape {s.shape} contains NaN or infinite values")
    return s


def _pair(samples: npt.ArrayLike, gt: npt.ArrayLike) -> tuple[Array, Array]:
    s = _samples(samples)
    y = np.asarray(gt, dtype=np.float64)
    if y.shape != s.shape[1:]:
        raise ForecastError(f"gt must have shape (T, D) = {s.shape[1:]} to match samples {s.shape}, got {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ForecastError(f"gt of shape {y.shape} contains NaN or infinite values")
    return s, y


def _gt_set(samples: npt.ArrayLike, gts: npt.ArrayLike) -> tuple[Array, Array]:
    s = _samples(samples)
    g = np.asarray(gts, dtype=np.float64)
    if g.ndim != 3 or g.shape[0] < 1 or g.shape[1:] != s.shape[1:]:
        raise ForecastError(
            f"gts must have shape (M, T, D) with M >= 1 and (T, D) = {s.shape[1:]} to match samples {s.shape}, "
            f"got {g.shape}"
        )
    return s, g


def apd(samples: npt.ArrayLike) -> float:
    """Average Pairwise Distance (§9.5, Metrics (1)) of one forecast set (K, T, D).

    ``APD = 1/(K(K-1)) * sum_{i=1..K} sum_{j != i} ||x_i - x_j||`` where ``||.||`` is the L2 norm of the
    whole flattened future (all T frames and D coordinates). K = 1 (a deterministic forecast) gives 0, as
    Table 9.1 reports for ERD and acLSTM.
    """
    s = _samples(samples)
    k = s.shape[0]
    if k == 1:
        return 0.0
    flat = s.reshape(k, -1)
    dist = np.linalg.norm(flat[:, None, :] - flat[None, :, :], axis=-1)  # (K, K), zero diagonal
    return float(dist.sum() / (k * (k - 1)))


def _frame_dist(s: Array, y: Array) -> Array:
    """Per-sample, per-frame L2 distance (K, T) over the full D-vector of each frame."""
    dist: Array = np.linalg.norm(s - y[None], axis=-1)
    return dist


def ade(samples: npt.ArrayLike, gt: npt.ArrayLike) -> float:
    """Best-of-K Average Displacement Error (§9.5 (2), §8.5 (1)).

    ``ADE = min_k 1/T sum_t ||x^^t - x_k^t||_2``: the mean over the T frames of the per-frame L2 distance
    over the full pose vector, for the sample closest to the ground truth under that mean.
    """
    s, y = _pair(samples, gt)
    return float(_frame_dist(s, y).mean(axis=1).min())


def fde(samples: npt.ArrayLike, gt: npt.ArrayLike) -> float:
    """Best-of-K Final Displacement Error (§9.5 (3), §8.5 (2)).

    ``FDE = min_k ||x^^T - x_k^T||_2``: the L2 distance of the final frames, for the sample whose final frame
    is closest (independently of the sample ADE picks).
    """
    s, y = _pair(samples, gt)
    return float(_frame_dist(s, y)[:, -1].min())


def mm_ade(samples: npt.ArrayLike, gts: npt.ArrayLike) -> float:
    """Multi-modal ADE of one example (§8.5 Metrics, §9.5 (4)): the mean over its multi-modal ground-truth
    set ``gts`` (M, T, D) of the best-of-K ADE of ``samples`` (K, T, D) against each member."""
    s, g = _gt_set(samples, gts)
    per_gt = np.linalg.norm(s[None, :] - g[:, None], axis=-1).mean(axis=2).min(axis=1)  # (M,)
    return float(per_gt.mean())


def mm_fde(samples: npt.ArrayLike, gts: npt.ArrayLike) -> float:
    """Multi-modal FDE of one example (§8.5 Metrics, §9.5 (5)): the mean over ``gts`` (M, T, D) of the
    best-of-K FDE of ``samples`` (K, T, D) against each member."""
    s, g = _gt_set(samples, gts)
    per_gt = np.linalg.norm(s[None, :, -1] - g[:, None, -1], axis=-1).min(axis=1)  # (M,)
    return float(per_gt.mean())


def multimodal_groups(
    pasts: npt.ArrayLike, threshold: float, *, window: Literal["full", "last"] = "full"
) -> list[npt.NDArray[np.intp]]:
    """The multi-modal ground-truth groups of §8.5 (Metrics): for each example i the indices
    ``{j : ||psi^(j) - psi^(i)|| <= threshold}`` (always including i itself), in ascending order.

    ``pasts`` is (N, H, D) (the past window of each example) or (N, D) (one vector per example). The
    context distance is the L2 norm of the flattened past window (``window="full"``: psi is the past
    trajectory, as §8.4/§8.5 define the context), or of the last past frame only (``window="last"``).
    """
    p = np.asarray(pasts, dtype=np.float64)
    if p.ndim not in (2, 3) or p.shape[0] < 1 or p.size == 0:
        raise ForecastError(f"pasts must have shape (N, H, D) or (N, D) with N >= 1, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ForecastError(f"pasts of shape {p.shape} contains NaN or infinite values")
    if not (np.isfinite(threshold) and threshold >= 0):
        raise ForecastError(f"threshold must be a finite number >= 0, got {threshold!r}")
    if window not in ("full", "last"):
        raise ForecastError(f"window must be 'full' or 'last', got {window!r}")
    if p.ndim == 3 and window == "last":
        p = p[:, -1]
    flat = p.reshape(p.shape[0], -1)
    sq = np.einsum("ij,ij->i", flat, flat)
    d2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * flat @ flat.T, 0.0)
    within = d2 <= threshold * threshold
    np.fill_diagonal(within, True)
    return [np.flatnonzero(row).astype(np.intp) for row in within]


def _multimodal(
    predictions: npt.ArrayLike, futures: npt.ArrayLike, groups: Sequence[npt.ArrayLike], final: bool
) -> float:
    pred = np.asarray(predictions, dtype=np.float64)
    fut = np.asarray(futures, dtype=np.float64)
    if pred.ndim != 4 or pred.shape[0] < 1:
        raise ForecastError(f"predictions must have shape (N, K, T, D) with N >= 1, got {pred.shape}")
    if fut.shape != (pred.shape[0], *pred.shape[2:]):
        raise ForecastError(
            f"futures must have shape (N, T, D) = {(pred.shape[0], *pred.shape[2:])} to match predictions "
            f"{pred.shape}, got {fut.shape}"
        )
    if len(groups) != pred.shape[0]:
        raise ForecastError(f"groups must hold one index array per example ({pred.shape[0]}), got {len(groups)}")
    metric = mm_fde if final else mm_ade
    values = []
    for i, group in enumerate(groups):
        idx = np.asarray(group, dtype=np.intp)
        if idx.ndim != 1 or idx.size == 0 or idx.min() < 0 or idx.max() >= fut.shape[0]:
            raise ForecastError(f"groups[{i}] must be a non-empty 1-D array of indices < {fut.shape[0]}, got {group!r}")
        values.append(metric(pred[i], fut[idx]))
    return float(np.mean(values))


def mmade(predictions: npt.ArrayLike, futures: npt.ArrayLike, groups: Sequence[npt.ArrayLike]) -> float:
    """Multi-Modal ADE over a test set (§9.5 (4), grouping of §8.5).

    ``predictions`` (N, K, T, D) are the K samples of each of the N test examples, ``futures`` (N, T, D) their
    ground truths, and ``groups[i]`` the indices of the futures forming example i's multi-modal ground truth
    (see :func:`multimodal_groups`). Returns ``1/N sum_i 1/|X^(i)| sum_{x in X^(i)} ADE(samples_i, x)``.
    """
    return _multimodal(predictions, futures, groups, final=False)


def mmfde(predictions: npt.ArrayLike, futures: npt.ArrayLike, groups: Sequence[npt.ArrayLike]) -> float:
    """Multi-Modal FDE over a test set (§9.5 (5)): as :func:`mmade` with FDE in place of ADE."""
    return _multimodal(predictions, futures, groups, final=True)


def _self_distance(s: Array) -> Array:
    """(K, K, T) per-frame L2 distances between the samples, +inf on the diagonal (no self-neighbour)."""
    dist: Array = np.linalg.norm(s[:, None] - s[None, :], axis=-1)
    idx = np.arange(s.shape[0])
    dist[idx, idx, :] = np.inf
    return dist


def asd(samples: npt.ArrayLike) -> float:
    """Average Self Distance (§8.5 Metrics (3)) of one forecast set (K >= 2, T, D).

    ``ASD = 1/K sum_i min_{j != i} 1/T sum_t ||x~_i^t - x~_j^t||_2``: for each sample the mean-over-frames
    L2 distance to its closest other sample (closest under that same distance), averaged over samples.
    """
    s = _samples(samples, min_k=2)
    return float(_self_distance(s).mean(axis=2).min(axis=1).mean())


def fsd(samples: npt.ArrayLike) -> float:
    """Final Self Distance (§8.5 Metrics (4)) of one forecast set (K >= 2, T, D).

    ``FSD = 1/K sum_i min_{j != i} ||x~_i^T - x~_j^T||_2``: the final-frame distance to the sample whose final
    frame is closest, averaged over samples.
    """
    s = _samples(samples, min_k=2)
    return float(_self_distance(s)[:, :, -1].min(axis=1).mean())
