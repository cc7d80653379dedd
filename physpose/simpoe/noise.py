"""Detector-like 2D keypoint noise, fitted to the real keypoint model's errors on the project's renders.

One home for what SimPoE training feeds its networks and what `physpose eval body` tests them with
(`--keypoints noisy`): the groups, the measured errors and the mixture they are solved into.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["BLAZEPOSE_ERRORS_PX", "SITE_GROUPS", "KeypointNoise", "noisy_keypoints"]

Array = NDArray[np.float64]

# BlazePose's measured error on the demo render (tests/keypoints/test_blazepose.py, all 601 frames, a
# person about 100 px tall): median / 90th percentile px per joint group
BLAZEPOSE_ERRORS_PX: dict[str, tuple[float, float]] = {
    "shoulders": (2.1, 8.7),
    "hips": (1.8, 4.5),
    "ankles": (3.4, 9.7),
}
# which measured group stands for each `kp_*` site (the upper body for head and arms, the ankles for
# everything below the knee)
SITE_GROUPS: dict[str, str] = {
    "pelvis": "hips",
    "torso": "shoulders",
    "head": "shoulders",
    "head_top": "shoulders",
    "right_upper_arm": "shoulders",
    "right_lower_arm": "shoulders",
    "right_hand": "shoulders",
    "left_upper_arm": "shoulders",
    "left_lower_arm": "shoulders",
    "left_hand": "shoulders",
    "right_thigh": "hips",
    "left_thigh": "hips",
    "right_shin": "ankles",
    "left_shin": "ankles",
    "right_foot": "ankles",
    "left_foot": "ankles",
    "right_toe": "ankles",
    "left_toe": "ankles",
    # COCO-17 (BlazePose's layout): the face and arms as the shoulders, the hips as the hips, below as the ankles
    "nose": "shoulders",
    "left_eye": "shoulders",
    "right_eye": "shoulders",
    "left_ear": "shoulders",
    "right_ear": "shoulders",
    "left_shoulder": "shoulders",
    "right_shoulder": "shoulders",
    "left_elbow": "shoulders",
    "right_elbow": "shoulders",
    "left_wrist": "shoulders",
    "right_wrist": "shoulders",
    "left_hip": "hips",
    "right_hip": "hips",
    "left_knee": "ankles",
    "right_knee": "ankles",
    "left_ankle": "ankles",
    "right_ankle": "ankles",
}


@dataclass(frozen=True)
class KeypointNoise:
    """Detector-like 2D noise on ground-truth keypoints.

    Per keypoint, the pixel error is s_t * z_t: z_t a 2D unit Gaussian AR(1) process in time
    (`correlation` from one frame to the next: a detector's error persists), s_t a two-state Markov
    chain between an inlier scale and an outlier scale (stationary `outlier_fraction`, mean stretch
    `outlier_frames`), both scaled by the person's height in the image over `reference_height_px`. Per
    frame the error is then a mixture of two 2D Gaussians, whose two scales are solved per joint group so
    that its median and 90th percentile radius are BlazePose's measured ones (`BLAZEPOSE_ERRORS_PX`).
    Keypoints drop out (confidence 0) in stretches (stationary `drop_fraction`, mean `drop_frames`);
    the others get a confidence uniform in `confidence`, independent of their error (no hint which
    keypoints are off). Keypoints outside the image have confidence 0. `correlation` and
    `outlier_fraction` were chosen on the val sequences, from {0, 0.5, 0.8, 0.95} x {0.15, 0.3}, as the
    pair whose KinPose MPJPE, PA-MPJPE and acceleration error came closest to KinPose's on BlazePose's own
    keypoints of the same renders."""

    reference_height_px: float = 100.0
    outlier_fraction: float = 0.3  # chosen on val (models/simpoe/README.md), with correlation
    outlier_frames: float = 4.0
    correlation: float = 0.5
    drop_fraction: float = 0.02
    drop_frames: float = 5.0
    confidence: tuple[float, float] = (0.5, 1.0)

    def scales(self) -> dict[str, tuple[float, float]]:
        """Per group, the (inlier, outlier) Gaussian sigma (px at the reference height)."""
        return {g: _mixture_scales(m, p90, self.outlier_fraction) for g, (m, p90) in BLAZEPOSE_ERRORS_PX.items()}


def _mixture_cdf(r: float, p: float, s_in: float, s_out: float) -> float:
    """P(|e| <= r) of a 2D error: Gaussian sigma s_in with probability 1 - p, else sigma s_out."""
    return (1 - p) * (1 - math.exp(-(r**2) / (2 * s_in**2))) + p * (1 - math.exp(-(r**2) / (2 * s_out**2)))


def _bisect(f: Callable[[float], float], lo: float, hi: float) -> float:
    """The root of an increasing f on [lo, hi] (f(lo) < 0 < f(hi))."""
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if f(mid) < 0 else (lo, mid)
    return 0.5 * (lo + hi)


def _mixture_scales(median: float, p90: float, p: float) -> tuple[float, float]:
    """(s_in, s_out) whose mixture has this median and 90th percentile radius."""

    def outlier_for(s_in: float) -> float:  # s_out that puts the 90th percentile at p90 (F decreases in s_out)
        return _bisect(lambda s: 0.9 - _mixture_cdf(p90, p, s_in, s), 1e-3, 1e3)

    # the median falls as s_in grows: solve F(median) = 0.5
    s_in = _bisect(lambda s: 0.5 - _mixture_cdf(median, p, s, outlier_for(s)), 1e-3, p90)
    s_out = outlier_for(s_in)
    if abs(_mixture_cdf(median, p, s_in, s_out) - 0.5) > 1e-3 or abs(_mixture_cdf(p90, p, s_in, s_out) - 0.9) > 1e-3:
        raise ValueError(f"no inlier/outlier mixture with outlier fraction {p} has median {median} and p90 {p90} px")
    return s_in, s_out


def _markov(rng: np.random.Generator, shape: tuple[int, int], fraction: float, frames: float) -> NDArray[np.bool_]:
    """(T, K) two-state chains in time, on with stationary probability `fraction`, stretches of mean `frames`."""
    t, k = shape
    out = np.zeros(shape, bool)
    if fraction <= 0:
        return out
    leave = 1.0 / max(frames, 1.0)  # on -> off
    enter = leave * fraction / max(1.0 - fraction, 1e-9)  # off -> on, for the stationary fraction
    state = rng.random(k) < fraction
    for i in range(t):
        out[i] = state
        u = rng.random(k)
        state = np.where(state, u >= leave, u < enter)
    return out


def noisy_keypoints(truth: Array, names: Sequence[str], noise: KeypointNoise, rng: np.random.Generator) -> Array:
    """Ground-truth keypoints (T, K, 3: u, v, visible) with `noise`'s detector-like errors and drop-outs."""
    kp = np.asarray(truth, dtype=np.float64).copy()
    t, k = kp.shape[:2]
    scales = noise.scales()
    groups = [SITE_GROUPS.get(n, "shoulders") for n in names]
    s_in = np.array([scales[g][0] for g in groups])
    s_out = np.array([scales[g][1] for g in groups])
    visible = kp[..., 2] > 0
    v = np.where(visible, kp[..., 1], np.nan)
    with np.errstate(all="ignore"):
        height = np.nanmax(v, axis=1) - np.nanmin(v, axis=1)
    height = np.where(np.isfinite(height) & (height > 1), height, noise.reference_height_px)
    rho = noise.correlation
    z = np.empty((t, k, 2))
    z[0] = rng.normal(size=(k, 2))
    for i in range(1, t):
        z[i] = rho * z[i - 1] + math.sqrt(1 - rho**2) * rng.normal(size=(k, 2))
    outlier = _markov(rng, (t, k), noise.outlier_fraction, noise.outlier_frames)
    sigma = np.where(outlier, s_out, s_in) * (height / noise.reference_height_px)[:, None]
    kp[..., :2] += sigma[..., None] * z
    dropped = _markov(rng, (t, k), noise.drop_fraction, noise.drop_frames)
    conf = rng.uniform(*noise.confidence, size=(t, k))
    kp[..., 2] = np.where(visible & ~dropped, conf, 0.0)
    return kp
