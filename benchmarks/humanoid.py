"""ms per 30 Hz control step (15 substeps at 450 Hz) for the PD variants and the expert, and tracking error.

Each PD variant tracks the same reference with the same expert (the targets it computes for that
variant); `hold pose` is the servos holding the default pose (simulation alone). One process, one core.

    .venv/bin/python benchmarks/humanoid.py [--clip deepmimic/humanoid3d_walk] [--seconds 10] [--data DIR]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from physpose.humanoid.control import Action, Controller, PDMode
from physpose.humanoid.dataset import MotionDataset
from physpose.humanoid.env import Physics
from physpose.humanoid.expert import track
from physpose.humanoid.metrics import mean_joint_error_deg
from physpose.humanoid.model import Humanoid
from physpose.humanoid.retarget import loop
from physpose.resources import data_dir


def _hold(mode: PDMode, meta: bool = False) -> tuple[float, float]:
    h = Humanoid()
    c = Controller(h, mode)
    q0 = h.model.qpos0.copy()
    h.reset(q0)
    ones = np.ones(h.substeps) if meta else None
    a = Action(targets=h.joint_qpos(q0), residual=np.zeros(6), kp_scale=ones, kd_scale=ones)
    t0 = time.perf_counter()
    for _ in range(150):
        c.step(a)
    ms = 1e3 * (time.perf_counter() - t0) / 150
    return ms, mean_joint_error_deg(h.joint_qpos(h.data.qpos), h.joint_qpos(q0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clip", default="deepmimic/humanoid3d_walk", help="clip key or name")
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds tracked (looping clips repeat)")
    parser.add_argument("--data", default=None, help="data folder (default $PHYSPOSE_DATA or ../shared/data)")
    args = parser.parse_args()
    ds = MotionDataset(data_dir(args.data))
    print(f"clip {args.clip}, {args.seconds:.0f} s; ms per 30 Hz control step (15 substeps)")
    print(f"| {'variant':30s} | {'ms/step':>8s} | {'sim ms':>7s} | {'joint err deg':>13s} | {'falls':>5s} |")
    print("|---|---|---|---|---|")
    for mode in PDMode:
        ms, err = _hold(mode)
        print(f"| {'hold pose, ' + mode.value:30s} | {ms:8.3f} | {ms:7.3f} | {err:13.2f} | {'-':>5s} |")
    ms, err = _hold(PDMode.POSITION, meta=True)
    print(f"| {'hold pose, position + meta-PD':30s} | {ms:8.3f} | {ms:7.3f} | {err:13.2f} | {'-':>5s} |")
    for mode in PDMode:
        physics = Physics(mode=mode)
        h = physics.humanoid
        mo = ds.motion(args.clip, h)
        if mo.loop:
            mo = loop(mo, h, int(np.ceil(args.seconds / mo.duration)))
        mo = mo.window(0, round(args.seconds * mo.fps) + 1)
        r = track(physics, mo)
        err = mean_joint_error_deg(h.joint_qpos(r.qpos), h.joint_qpos(r.ref_qpos))
        name = "expert, " + mode.value
        print(f"| {name:30s} | {r.ms_per_step:8.3f} | {r.ms_per_step_sim:7.3f} | {err:13.2f} | {r.falls:5d} |")


if __name__ == "__main__":
    main()
