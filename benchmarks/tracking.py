"""MOT metrics of the person tracker on ETH/UCY scenes seen through the virtual camera.

Each scene's walkers are put before the virtual camera (physpose.trajectories.virtual_camera: a
1280×720 camera 6 m up, pitched 30° down; 1.5 px feet noise, 5 % misses, 20 % weak detections),
written as a Keypoints2D bag, read back and tracked exactly as the `tracker` node does (feet pixel →
floor, per-detection floor covariance, GroundTracker); the confirmed tracks are scored against the
true identities with CLEAR-MOT and IDF1 (physpose.trajectories.mot, motmetrics; match radius 0.5 m).
"before" is the tracker's first settings (TrackerConfig.legacy()), "after" the defaults.

The settings were chosen on the `--tune` scenes (recordings none of which is in the test set):
crowds_zara03_val, students003_val and uni_examples_val. The default scenes are the report.

    python benchmarks/tracking.py [--seconds 60] [--seeds 0 1 2] [--tune] [--json OUT]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from physpose.nodes.tracker import feet_pixels

from physpose.bag import BagReader
from physpose.calibration.ground import pixel_to_ground
from physpose.interfaces import deserialize, ns_from_time
from physpose.resources import data_dir
from physpose.trajectories.mot import HypFrame, MotMetrics, clear_mot, visible_truth
from physpose.trajectories.tracking import GroundTracker, TrackerConfig, ground_covariances
from physpose.trajectories.virtual_camera import VirtualCamera, detections_bag, walkers

TEST = [
    "zara1/test/crowds_zara01.txt",
    "zara2/test/crowds_zara02.txt",
    "univ/test/students001.txt",
    "eth/test/biwi_eth.txt",
]
TUNE = ["eth/val/crowds_zara03_val.txt", "eth/val/students003_val.txt", "eth/val/uni_examples_val.txt"]


def track_bag(bag: Path, camera: VirtualCamera, config: TrackerConfig) -> list[HypFrame]:
    """The confirmed tracks of each frame, as the tracker node computes them from the bag's detections."""
    tracker = GroundTracker(config)
    out: list[HypFrame] = []
    with BagReader(bag) as reader:
        for m in reader.messages():
            msg = deserialize(m.data, m.type_name)
            stamp = ns_from_time(msg.header.stamp)
            px = feet_pixels(msg, 0.3)
            pos = pixel_to_ground(camera.ground, camera.calibration, px)[:, :2]
            cov = ground_covariances(camera.ground, camera.calibration, px, config.pixel_noise_px)
            tracks = tracker.update(stamp, pos, np.asarray(msg.scores, dtype=np.float64), cov)
            out.append((stamp, [t.id for t in tracks], np.array([t.position for t in tracks]).reshape(-1, 2)))
    return out


def run_scene(scene: Path, seconds: float, seed: int, configs: dict[str, TrackerConfig]) -> dict[str, MotMetrics]:
    camera = VirtualCamera()
    truth = walkers(scene, seconds, camera)
    visible = visible_truth(truth, camera)
    with tempfile.TemporaryDirectory() as tmp:
        bag = detections_bag(Path(tmp) / "det.mcap", truth, camera, seed=seed)
        return {name: clear_mot(visible, track_bag(bag, camera, c)) for name, c in configs.items()}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data", default=None, help="data directory (default $PHYSPOSE_DATA, else ../shared/data)")
    p.add_argument("--seconds", type=float, default=60.0, help="first seconds of each scene")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="detection noise seeds")
    p.add_argument("--tune", action="store_true", help="the tuning scenes instead of the test scenes")
    p.add_argument("--scenes", nargs="+", default=None, help="scene files relative to <data>/eth_ucy")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="override an 'after' setting")
    p.add_argument("--json", default=None, help="also write the numbers here")
    a = p.parse_args()
    after = TrackerConfig()
    for kv in a.set:
        key, _, value = kv.partition("=")
        if key not in {f.name for f in dataclasses.fields(TrackerConfig)}:
            print(f"tracking.py: error: --set {kv}: no setting {key!r}", file=sys.stderr)
            return 2
        kind = type(getattr(after, key))
        try:
            typed: Any = value.lower() in ("1", "true", "yes") if kind is bool else kind(value)
            after = dataclasses.replace(after, **{key: typed})
        except ValueError as err:
            print(f"tracking.py: error: --set {kv}: {err}", file=sys.stderr)
            return 2
    configs = {"before": TrackerConfig.legacy(), "after": after}
    root = data_dir(a.data) / "eth_ucy"
    scenes = a.scenes or (TUNE if a.tune else TEST)
    results: dict[str, dict[str, list[MotMetrics]]] = {}
    for s in scenes:
        for seed in a.seeds:
            for name, m in run_scene(root / s, a.seconds, seed, configs).items():
                results.setdefault(Path(s).stem, {}).setdefault(name, []).append(m)
    print(f"{a.seconds:g} s of each scene, detection seeds {a.seeds}: mean (min–max over seeds)\n")
    print("| scene | walkers | tracker | MOTA | MOTP (m) | IDF1 | ID switches | fragmentations | misses | false pos. |")
    print("|---|---|---|---|---|---|---|---|---|---|")

    def cell(ms: list[MotMetrics], key: str, fmt: str) -> str:
        v = np.array([getattr(m, key) for m in ms], dtype=float)
        return f"{v.mean():{fmt}} ({v.min():{fmt}}–{v.max():{fmt}})" if len(v) > 1 else f"{v[0]:{fmt}}"

    for scene, per in results.items():
        for name, ms in per.items():
            print(
                f"| {scene} | {ms[0].walkers} | {name} | {cell(ms, 'mota', '.3f')} | {cell(ms, 'motp_m', '.3f')} | "
                f"{cell(ms, 'idf1', '.3f')} | {cell(ms, 'id_switches', '.1f')} | {cell(ms, 'fragmentations', '.1f')}"
                f" | {cell(ms, 'misses', '.0f')} | {cell(ms, 'false_positives', '.0f')} |"
            )
    for name in configs:
        sw = sum(m.id_switches for per in results.values() for m in per[name])
        print(f"\n{name}: {sw} ID switches in all ({', '.join(f'{k}={v}' for k, v in vars(configs[name]).items())})")
    if a.json:
        out = {s: {n: [dataclasses.asdict(m) for m in ms] for n, ms in per.items()} for s, per in results.items()}
        Path(a.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
