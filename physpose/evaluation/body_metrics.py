"""The metrics of `physpose eval body` (physpose.evaluation.body): an estimator's run of one sequence against
the simulated ground truth, and the ground truth's own physics figures.

MPJPE and PA-MPJPE (mm) of the 15 bodies, root-centred; root error (mm, ground frame); acceleration error
over stretches of consecutive frames; foot sliding and ground penetration of the foot boxes' corners (mm);
the residual root force (N) and torque (N m); resets; the physics report (physpose.humanoid.metrics).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.evaluation.tables import nominal_humanoid

__all__ = ["EstimatorRun", "ground_truth_metrics", "run_metrics"]

Array = NDArray[np.float64]


@dataclass
class EstimatorRun:
    """One row's estimate of one sequence, frame by frame (what the metrics are computed from)."""

    index: NDArray[np.int64]  # frames of the sequence estimated
    qpos: Array
    bodies: Array
    residual: Array  # (n, 6) force N, torque N m
    resets: int
    failing: NDArray[np.bool_]
    reprojection_px: Array
    ms: Array  # per frame
    teleports: NDArray[np.bool_] | None = None  # (n,) the frame's humanoid was reset onto the fit
    jumps_m: Array | None = None  # how far each of those resets moved the bodies (m)
    causes: list[str] | None = None  # why each of those resets (physpose.simpoe.estimator.BodyEstimate.cause)


# the causes of a reset that the tables keep apart (physpose.simpoe.estimator), the last any other: the
# simulation's own check
TELEPORT_CAUSES = ("head", "pose", "root", "value", "sim")


def _corners(qpos: Array) -> Array:
    from physpose.humanoid.kinematics import foot_corner_positions

    return foot_corner_positions(nominal_humanoid(), qpos)


def _stretches(index: NDArray[np.int64]) -> list[NDArray[np.int64]]:
    """Positions into `index` split where consecutive frames are not consecutive."""
    if index.size == 0:
        return []
    cuts = np.flatnonzero(np.diff(index) != 1) + 1
    return np.split(np.arange(index.size), cuts)


def _over_stretches(fn: Callable[..., float], parts: list[NDArray[np.int64]], minimum: int, *arrays: Array) -> float:
    """fn over each stretch of consecutive frames at least `minimum` long, weighted by its length."""
    vals, weights = [], []
    for p in parts:
        if len(p) >= minimum:
            vals.append(fn(*[a[p] for a in arrays]))
            weights.append(len(p))
    return float(np.average(vals, weights=weights)) if vals else float("nan")


def _nanmean(x: Array) -> float:
    finite = np.isfinite(x)
    return float(x[finite].mean()) if finite.any() else math.nan


def run_metrics(run: EstimatorRun, arrays: dict[str, Any], physics: bool) -> dict[str, float]:
    """One row's metrics against the simulated ground truth at the same stamps, leaving out its failing frames."""
    from physpose.humanoid import metrics as M

    failing = np.asarray(arrays["failing"], bool)
    keep = ~failing[run.index]
    index = run.index[keep]
    bodies, gt = run.bodies[keep], np.asarray(arrays["body_positions"])[index]
    parts = _stretches(index)
    every = _corners(run.qpos)  # every estimated frame's foot corners (one kinematics pass)
    corners = every[keep]
    out = {
        "frames": float(len(index)),
        "MPJPE": M.mpjpe(bodies, gt),
        "PA_MPJPE": M.pa_mpjpe(bodies, gt),
        "root": float(1000 * np.linalg.norm(bodies[:, 0] - gt[:, 0], axis=1).mean()),
        "accel": _over_stretches(M.acceleration_error, parts, 3, bodies, gt),
        "foot_sliding": _over_stretches(M.foot_sliding, parts, 2, corners.reshape(len(index), -1, 3)),
        "ground_penetration": M.ground_penetration(corners),
        "resets": float(run.resets),
        "failing": float(run.failing[keep].sum()),
        "reprojection_px": _nanmean(run.reprojection_px[keep]),  # NaN for a row that fits no keypoints
        "ms_median": float(np.median(run.ms)),
        "ms_p99": float(np.percentile(run.ms, 99)),
    }
    if physics:
        force = np.linalg.norm(run.residual[keep, :3], axis=1)
        torque = np.linalg.norm(run.residual[keep, 3:], axis=1)
        out.update(
            force_mean=float(force.mean()),
            force_p95=float(np.percentile(force, 95)),
            torque_mean=float(torque.mean()),
            torque_p95=float(np.percentile(torque, 95)),
        )
        # the honest physics figures over every frame the estimator gave (reset frames included), one
        # definition for every command (physpose.humanoid.metrics.physics_report)
        tele = run.teleports if run.teleports is not None else np.zeros(len(run.index), bool)
        fps = _fps(arrays)
        rep = M.physics_report(run.residual, tele, fps=fps, weight=nominal_humanoid().weight, jumps_m=run.jumps_m)
        minutes = len(run.index) / fps / 60.0
        counts = Counter(c if c in TELEPORT_CAUSES else "sim" for c in run.causes or [])
        for c in TELEPORT_CAUSES:
            out[f"teleports_{c}_per_min"] = counts[c] / minutes if minutes > 0 else 0.0
        out.update(
            {
                k: rep[k]
                for k in (
                    "teleports_per_min",
                    "jump_mean_m",
                    "force_mean_bw",
                    "force_p95_bw",
                    "impulse_bw_s_per_s",
                    "valid_share",
                )
            }
        )
    # foot sliding and penetration over every estimated frame (the ground truth's failing ones and the
    # estimate's resets included), what a user of the output sees
    out["foot_sliding_all"] = _over_stretches(
        M.foot_sliding, _stretches(run.index), 2, every.reshape(len(run.index), -1, 3)
    )
    out["ground_penetration_all"] = M.ground_penetration(every)
    return out


def _fps(arrays: dict[str, Any]) -> float:
    stamps = np.asarray(arrays["stamps_ns"], dtype=np.float64)
    return float(1e9 / np.median(np.diff(stamps))) if len(stamps) > 1 else 30.0


def ground_truth_metrics(arrays: dict[str, Any]) -> dict[str, float]:
    """The simulated ground truth's own foot sliding, penetration and residual (what physics can reach)."""
    from physpose.humanoid import metrics as M

    failing = np.asarray(arrays["failing"], bool)
    index = np.flatnonzero(~failing)
    corners = _corners(np.asarray(arrays["qpos"])[index])
    res = np.asarray(arrays["residuals"])[index[index > 0] - 1]  # the step into each frame
    force, torque = np.linalg.norm(res[:, :3], axis=1), np.linalg.norm(res[:, 3:], axis=1)
    return {
        "frames": float(len(index)),
        "foot_sliding": _over_stretches(M.foot_sliding, _stretches(index), 2, corners.reshape(len(index), -1, 3)),
        "ground_penetration": M.ground_penetration(corners),
        "force_mean": float(force.mean()),
        "force_p95": float(np.percentile(force, 95)),
        "torque_mean": float(torque.mean()),
        "torque_p95": float(np.percentile(torque, 95)),
        "resets": float(np.asarray(arrays["resets"]).sum()),
    }
