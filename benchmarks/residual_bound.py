"""What the residual bound costs: the expert on every walking and turning clip under several bounds.

For each bound (force in body weights, torque in N m) and each clip (10 s, loops repeated): resets,
the share of steps whose residual the bound cut, and the applied force and torque at the 95th
percentile; then "restarts": 5 s episodes started from states in the middle of the tracked motion (what
training episodes and the estimators do), the expert following the tracked motion itself, and how many
of them fell. Prints a markdown table.

    python benchmarks/residual_bound.py [--seconds 10] [--data DIR]
"""

from __future__ import annotations

import argparse

import numpy as np

from physpose.humanoid.control import ResidualBound
from physpose.humanoid.dataset import MotionDataset
from physpose.humanoid.env import Environment, Physics
from physpose.humanoid.expert import Expert, TrackResult, track
from physpose.humanoid.motion import Motion
from physpose.humanoid.reference import Reference
from physpose.humanoid.retarget import loop
from physpose.humanoid.tasks import TrackingTask
from physpose.resources import data_dir

CLIPS = (
    "deepmimic/humanoid3d_walk",
    "deepmimic/humanoid3d_stealthy_walk",
    "deepmimic/long/humanoid3d_long_walk1",
    "deepmimic/long/humanoid3d_long_walk2",
    "deepmimic/long/humanoid3d_stealthy_walk0",
    "walker/0walk_forward",
    "walker/turn_left0",
    "walker/turn_left1",
    "walker/turn_right0",
)
BOUNDS = ((0.15, 50.0), (0.25, 100.0), (0.3, 100.0), (0.4, 100.0), (0.5, 100.0), (np.inf, np.inf))


def restarts(physics: Physics, tracked: TrackResult, count: int, seed: int) -> int:
    """Falls of `count` 5 s episodes from random mid-motion states of `tracked`, the expert following it."""
    rng = np.random.default_rng(seed)
    n = tracked.qpos.shape[0]
    ends = [*tracked.reset_frames, n]
    stretches = [(a, b) for a, b in zip([0, *tracked.reset_frames], ends, strict=True) if b - a > 170]
    falls = 0
    for _ in range(count if stretches else 0):
        a, b = stretches[int(rng.integers(len(stretches)))]
        ref = Reference(Motion("tracked", 30.0, tracked.qpos[a:b], tracked.qvel[a:b]), physics.humanoid)
        task = TrackingTask(ref, start=int(rng.integers(0, b - a - 151)), horizon=150)
        env = Environment(physics, task, rng)
        ts = env.reset()
        expert = Expert(physics, ref)
        while not ts.last:
            ts = env.step(expert.act(task.frame).action)
        falls += ts.failure is not None
    return falls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds tracked per clip")
    parser.add_argument("--data", default=None, help="data folder (default $PHYSPOSE_DATA or ../shared/data)")
    args = parser.parse_args()
    ds = MotionDataset(data_dir(args.data))
    print(f"{len(CLIPS)} walking and turning clips, {args.seconds:.0f} s each")
    print(
        "| bound (BW / N m) | resets (clips with any) | bound cut, % of steps (worst clip) "
        "| force p95 (BW), median / worst clip | torque p95 (N m), median / worst clip "
        f"| restarts that fell (of {4 * len(CLIPS)}) |"
    )
    print("|---|---|---|---|---|---|")
    for f_bw, t_nm in BOUNDS:
        resets, clips_reset, cut, fp95, tp95, fell = 0, 0, [], [], [], 0
        for key in CLIPS:
            physics = Physics(bound=ResidualBound(f_bw, t_nm))
            h = physics.humanoid
            mo = ds.motion(key, h)
            if mo.loop and mo.duration < args.seconds:
                mo = loop(mo, h, int(np.ceil(args.seconds / mo.duration)))
            r = track(physics, mo.window(0, min(mo.num_frames, round(args.seconds * mo.fps) + 1)))
            resets += r.falls
            clips_reset += r.falls > 0
            cut.append(100 * float(r.saturated.mean()))
            fp95.append(float(np.percentile(np.linalg.norm(r.residuals[:, :3], axis=1) / h.weight, 95)))
            tp95.append(float(np.percentile(np.linalg.norm(r.residuals[:, 3:], axis=1), 95)))
            fell += restarts(physics, r, 4, seed=len(cut))
        label = "none" if not np.isfinite(f_bw) else f"{f_bw:g} / {t_nm:g}"
        force, torque = f"{np.median(fp95):.3f} / {max(fp95):.3f}", f"{np.median(tp95):.1f} / {max(tp95):.1f}"
        print(
            f"| {label} | {resets} ({clips_reset}) | {np.mean(cut):.1f} ({max(cut):.1f}) | {force} | {torque} "
            f"| {fell} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
