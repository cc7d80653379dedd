"""ms per frame of the kinematic fit (physpose.simpoe.kinfit) on a generated third-person sequence.

Generates a short bag (the humanoid walking a turn, one fixed camera), then fits its ground-truth 2D
keypoints frame by frame, exact and with pixel noise, and prints median / p99 ms per frame, LM
iterations, MPJPE and the reprojection error; plus the cost of one Jacobian, analytic (mj_jac) against
finite differences (one forward kinematics per degree of freedom). One process, one thread.

    .venv/bin/python benchmarks/kinfit.py [--motion walker/turn_right0] [--seconds 4] [--noise 2]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from physpose.calibration import CameraCalibration
from physpose.humanoid.kinematics import body_positions
from physpose.humanoid.metrics import mpjpe, pa_mpjpe
from physpose.humanoid.model import Humanoid
from physpose.sim.generate import GenerateOptions, generate
from physpose.simpoe.kinfit import KinematicFit, KinFitSettings, ground_from_extrinsics


def _row(label: str, fit: KinematicFit, keypoints: np.ndarray, truth: np.ndarray, h: Humanoid) -> None:
    ms, results = [], []
    for kp in keypoints:
        t0 = time.perf_counter()
        results.append(fit.fit(kp))
        ms.append(1e3 * (time.perf_counter() - t0))
    joints = body_positions(h, np.array([r.qpos for r in results]))
    later = np.array(ms[1:])
    its = np.array([r.iterations for r in results[1:]])
    print(
        f"| {label:22s} | {np.median(later):7.2f} | {np.percentile(later, 99):7.2f} | {ms[0]:8.1f} | "
        f"{np.mean(its):5.1f} | {mpjpe(joints, truth):6.1f} | {pa_mpjpe(joints, truth):6.1f} | "
        f"{np.mean([r.reprojection_error_px for r in results]):6.2f} |"
    )


def _jacobian_cost(fit: KinematicFit, keypoints: np.ndarray) -> tuple[float, float]:
    """ms of one residual Jacobian: analytic, and by forward differences (nv + 1 evaluations)."""
    q = fit.previous if fit.previous is not None else fit.model.qpos0.copy()
    frame = fit._frame(keypoints, None)  # the benchmark times the internals on purpose
    n = 50
    t0 = time.perf_counter()
    for _ in range(n):
        fit._terms(q, frame, jacobian=True)
    analytic = 1e3 * (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for _ in range(n):
        fit._terms(q, frame, jacobian=False)
        for i in range(fit.model.nv):
            dq = np.zeros(fit.model.nv)
            dq[i] = 1e-6
            trial = q.copy()
            mujoco.mj_integratePos(fit.model, trial, dq, 1.0)
            fit._terms(trial, frame, jacobian=False)
    return analytic, 1e3 * (time.perf_counter() - t0) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--motion", default="walker/turn_right0", help="clip name or file")
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--noise", type=float, default=2.0, help="pixel noise (std) of the noisy row")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "kinfit.mcap"
        generate(
            GenerateOptions(args.motion, cameras=("third",), seconds=args.seconds, seed=args.seed), out, progress=None
        )
        a = np.load(out.with_suffix(".npz"), allow_pickle=False)
        names = [str(n) for n in a["keypoint_names"]]
        cal = CameraCalibration(320, 240, a["cam0_K"], np.zeros(5), camera_name="cam0")
        ground = ground_from_extrinsics(a["cam0_extrinsics"][0])
        exact = a["cam0_keypoints"].astype(np.float64)
        truth = a["body_positions"]
    noisy = exact.copy()
    noisy[..., :2] += np.random.default_rng(0).normal(0.0, args.noise, noisy[..., :2].shape)
    h = Humanoid()
    frames = exact.shape[0]
    print(f"{args.motion}, {frames} frames, {len(names)} keypoints, 320x240; ms per frame after the first")
    print(
        f"| {'keypoints':22s} | {'median':>7s} | {'p99':>7s} | {'first ms':>8s} | {'iters':>5s} | "
        f"{'MPJPE':>6s} | {'PA':>6s} | {'px':>6s} |"
    )
    print("|---|---|---|---|---|---|---|---|")
    _row("exact", KinematicFit(h, names, cal, ground), exact, truth, h)
    _row(f"{args.noise:g} px noise", KinematicFit(h, names, cal, ground), noisy, truth, h)
    few = KinFitSettings(max_iterations=5)
    _row(f"{args.noise:g} px, 5 iterations", KinematicFit(h, names, cal, ground, few), noisy, truth, h)
    fit = KinematicFit(h, names, cal, ground)
    fit.fit(exact[0])
    analytic, fd = _jacobian_cost(fit, exact[1])
    print(
        f"one Jacobian ({h.nv} dof, {len(names)} keypoints): analytic {analytic:.3f} ms, finite differences {fd:.3f} ms"
    )


if __name__ == "__main__":
    main()
