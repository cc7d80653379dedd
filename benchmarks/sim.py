"""Synthetic-data throughput: rendered frames per second at 320x240 (ego, third-person), and physics alone.

Renders the humanoid walking (the expert tracking a clip) in the randomized scene, one camera at a
time, then the expert and physics without rendering. Prints a table; no thresholds.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--motion", default="deepmimic/long/humanoid3d_long_walk2", help="clip name or file")
    parser.add_argument("--frames", type=int, default=150, help="frames per measurement")
    parser.add_argument("--size", default="320x240", help="render size WxH")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.split("x"))

    from physpose.humanoid.env import Physics
    from physpose.humanoid.expert import track
    from physpose.sim.generate import load_motion
    from physpose.sim.render import SceneRenderer
    from physpose.sim.world import EGO_CAMERA, SceneOptions, build_scene

    sim = Physics()
    h = sim.humanoid
    mo = load_motion(args.motion, h, 1.0 / h.control_dt).window(0, args.frames + 1)
    t0 = time.perf_counter()
    qpos = list(track(sim, mo).qpos)
    physics = args.frames / (time.perf_counter() - t0)

    scene = build_scene(np.random.default_rng(args.seed), mo.qpos[:, :2], SceneOptions(width=width, height=height))
    rows = []
    with SceneRenderer(scene) as r:
        for label, cam in (("ego", EGO_CAMERA), ("third (cam0)", "cam0")):
            t0 = time.perf_counter()
            for q in qpos[: args.frames]:
                r.set_state(q)
                r.render(cam)
            rows.append((label, args.frames / (time.perf_counter() - t0)))
    print(f"{args.motion}, {width}x{height}, MUJOCO_GL={os.environ['MUJOCO_GL']}, {args.frames} frames each")
    print(f"{'what':24s} {'frames/s':>9s}")
    for label, fps in rows:
        print(f"{'render ' + label:24s} {fps:9.1f}")
    print(f"{'physics + expert only':24s} {physics:9.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
