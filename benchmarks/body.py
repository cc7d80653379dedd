"""ms per frame of third-person body estimation for 1, 3 and 5 people: keypoints, fit, simulation, latency.

Generates a short third-person sequence (the humanoid walking a turn, one fixed camera of each of --sizes,
320x240 by default), then for
N people per frame:
- keypoints: BlazePose (models/blazepose/pose_landmark_full.yaml, one onnxruntime thread per model) on the
  rendered frame (the person about 100 px tall), detector every 10th frame (in that frame, or on a worker
  thread merged on the next: --detect), and the landmark model run
  once per person (N regions: the followed person's, N times): detector ms on the frames it runs,
  landmark ms per frame for all N;
- fit, refinement, policy and simulation, and the tracker's cost per person (policy + expert + simulation
  over N; issue 22's budget: 5 ms per person per 30 Hz frame on one core):
  physpose.simpoe.estimator.BodyEstimator (physics on, the
  SimPoE policy of --policy: the refinement unit's n iterations and the control generation unit in
  onnxruntime, one thread; `--policy none`: the expert alone) with N people, the first
  person's BlazePose keypoints copied and shifted sideways in the image (N different places in the room):
  the estimator's own stage times, per frame for all N people;
- frame-to-pose latency: from the decoded image to every person's pose (BlazePose, then the estimator's
  step), per frame.
Medians and p99 over the frames after the first 5, with ratios against 1 person. The process is pinned
to 2 cores (the development machine has 2).

    .venv/bin/python benchmarks/body.py [--motion walker/turn_right0] [--seconds 4] [--people 1 3 5]
                                        [--sizes 320x240 640x480 1280x720] [--policy default|none|FOLDER]
                                        [--tracker DIR]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from physpose.bag import BagReader
from physpose.calibration import CameraCalibration, calibration_from_camera_info
from physpose.interfaces import decompress, deserialize
from physpose.keypoints import OnnxModel
from physpose.keypoints.blazepose import BlazePose, BlazePoseConfig
from physpose.resources import share_dir
from physpose.sim.generate import GenerateOptions, generate
from physpose.simpoe.estimator import BodyEstimator, BodySettings
from physpose.simpoe.kinfit import ground_from_extrinsics

SKIP = 5
SHIFT_PX = 50.0  # sideways offset between copies of the person in the fitted image


def _sequence(
    motion: str, seconds: float, out: Path, size: tuple[int, int] = (320, 240)
) -> tuple[list[np.ndarray], CameraCalibration, Any, list[int]]:
    options = GenerateOptions(
        motion, cameras=("third",), seconds=seconds, seed=2000, overwrite=True, width=size[0], height=size[1]
    )
    generate(options, out, progress=None)
    arrays = np.load(out.with_suffix(".npz"), allow_pickle=False)
    images, stamps, cal = [], [], None
    with BagReader(out) as r:
        for m in r.messages(["/cam0/image_raw/compressed", "/cam0/camera_info"]):
            msg = deserialize(m.data, m.type_name)
            if m.topic.endswith("camera_info"):
                if cal is None:
                    cal = calibration_from_camera_info(msg)
                continue
            images.append(np.ascontiguousarray(decompress(msg, "rgb8")[0]))
            stamps.append(m.log_time_ns)
    assert cal is not None
    return images, cal, ground_from_extrinsics(arrays["cam0_extrinsics"][0]), stamps


def _stats(values: list[float]) -> tuple[float, float]:
    v = np.asarray(values[SKIP:] if len(values) > SKIP else values)
    return float(np.median(v)), float(np.percentile(v, 99))


def _run(
    n: int,
    images: list[np.ndarray],
    cal: CameraCalibration,
    ground: Any,
    stamps: list[int],
    models: tuple[OnnxModel, OnnxModel],
    policy: str | None,
    detect_async: bool,
    tracker_dir: str | None = None,
) -> dict[str, tuple[float, float]]:
    landmarks, detector = models
    bp = BlazePose(landmarks, detector, BlazePoseConfig(max_people=n, detect_every=10, detect_async=detect_async))
    index = list(landmarks.card.decoder.landmarks)
    names = list(landmarks.card.keypoints)
    est = BodyEstimator(cal, ground, BodySettings(max_people=n, policy=policy, tracker=tracker_dir))
    det, lmk, fit, ref, pol, sim, tracker, step, latency = [], [], [], [], [], [], [], [], []
    found = 0
    for image, stamp in zip(images, stamps, strict=True):
        t0 = time.perf_counter()
        res = bp(image)
        if res.people:  # N people: the landmark model on N regions (the others' copies of this one's)
            for _ in range(n - 1):
                bp.landmarks_in(image, bp.tracks[0].roi, res.times)
        t1 = time.perf_counter()
        if res.detected:
            det.append(1e3 * res.times.detector_s)
        lmk.append(1e3 * res.times.landmarks_s)
        if not res.people:
            continue
        found += 1
        kp = np.asarray(res.people[0].landmarks, np.float64)[index][:, [0, 1, 3]]
        people = {}
        for i in range(n):
            k = kp.copy()
            k[:, 0] += (i - (n - 1) / 2) * SHIFT_PX
            people[i] = (k, names)
        f0, r0, q0, p0 = est.times.fit, est.times.refine, est.times.policy, est.times.physics
        t2 = time.perf_counter()
        out = est.step(int(stamp), people)
        t3 = time.perf_counter()
        assert len(out) == n
        fit.append(1e3 * (est.times.fit - f0))
        ref.append(1e3 * (est.times.refine - r0))
        pol.append(1e3 * (est.times.policy - q0))
        sim.append(1e3 * (est.times.physics - p0 - (est.times.policy - q0)))
        tracker.append(1e3 * (est.times.physics - p0) / n)  # policy + expert + simulation, per person
        step.append(1e3 * (t3 - t2))
        latency.append(1e3 * ((t1 - t0) + (t3 - t2)))
    bp.close()
    return {
        "detector (detect frames)": _stats(det),
        "landmarks": _stats(lmk),
        "fit": _stats(fit),
        "refinement (n iterations)": _stats(ref),
        "policy (features, network)": _stats(pol),
        "expert and simulation": _stats(sim),
        "tracker per person (policy + expert + simulation)": _stats(tracker),
        "estimator step": _stats(step),
        "frame to pose": _stats(latency),
        "frames with the person found": (found / max(len(images), 1), found / max(len(images), 1)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--motion", default="walker/turn_right0")
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--people", type=int, nargs="+", default=[1, 3, 5])
    ap.add_argument(
        "--sizes",
        nargs="+",
        default=["320x240"],
        help="camera sizes WxH rendered (e.g. 640x480 1280x720: the same camera, more pixels); a table each",
    )
    ap.add_argument(
        "--threads",
        type=int,
        nargs="+",
        default=[1],
        help="onnxruntime threads of the BlazePose models (several: a table each, in this run)",
    )
    ap.add_argument(
        "--detect",
        nargs="+",
        choices=("sync", "async"),
        default=["sync", "async"],
        help="the newcomers' detection every 10th frame: in the frame (sync) or on a worker thread, "
        "merged on the next frame (async, the keypoint node's default); several: a table each",
    )
    ap.add_argument(
        "--policy", default="default", help="SimPoE model folder (default: models/simpoe; none: the expert alone)"
    )
    ap.add_argument(
        "--tracker",
        default=None,
        metavar="DIR",
        help="a learned tracker (physpose train tracker) acts instead of the expert and SimPoE's control; its "
        "'policy' stage is then the tracker's expert plan and network (default: none)",
    )
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) > 2:
        os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:2])
    try:
        sizes = [tuple(int(v) for v in text.lower().split("x")) for text in args.sizes]
    except ValueError:
        ap.error(f"--sizes takes WIDTHxHEIGHT values, e.g. 640x480 (got {args.sizes})")
    for size in sizes:
        if len(size) != 2 or min(size) <= 0:
            ap.error(f"--sizes: {size} is not a width and a height")
        _measure_size(args, (size[0], size[1]))


def _measure_size(args: argparse.Namespace, size: tuple[int, int]) -> None:
    """The tables of one camera size."""
    with tempfile.TemporaryDirectory() as tmp:
        images, cal, ground, stamps = _sequence(args.motion, args.seconds, Path(tmp) / "seq.mcap", size)
    print(f"{args.motion}, {len(images)} frames at {cal.width}x{cal.height}; cores: {len(os.sched_getaffinity(0))}\n")
    policy = None if args.policy == "none" else args.policy
    for threads in args.threads:
        landmarks = OnnxModel(share_dir() / "models" / "blazepose" / "pose_landmark_full.yaml", threads)
        assert landmarks.card.decoder.detector is not None
        models = (landmarks, OnnxModel(landmarks.card.decoder.detector, threads))
        for mode in args.detect:
            print(
                f"\npolicy: {args.policy}; tracker: {args.tracker}; BlazePose onnxruntime threads: {threads}; "
                f"newcomers' detector: {mode}\n"
            )
            _table(
                args.people,
                {
                    n: _run(n, images, cal, ground, stamps, models, policy, mode == "async", args.tracker)
                    for n in args.people
                },
            )


def _table(people: list[int], results: dict[int, dict[str, tuple[float, float]]]) -> None:
    args = argparse.Namespace(people=people)
    base = results[args.people[0]]
    stages = list(base)
    print(
        "| stage (ms per frame, all people) | "
        + " | ".join(f"{n} p50 / p99" for n in args.people)
        + " | "
        + " | ".join(f"{n}/{args.people[0]} p50" for n in args.people[1:])
        + " |"
    )
    print("|---" * (1 + 2 * len(args.people) - 1) + "|")
    for s in stages:
        cells = [f"{results[n][s][0]:.2f} / {results[n][s][1]:.2f}" for n in args.people]
        ratios = [f"{results[n][s][0] / base[s][0]:.2f}" if base[s][0] > 0 else "-" for n in args.people[1:]]
        print(f"| {s} | " + " | ".join(cells + ratios) + " |")


if __name__ == "__main__":
    main()
