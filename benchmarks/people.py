"""ms per frame of the keypoint node's estimator on real footage, by image size and by how many people get
landmarks: the crowd detector (the main launch's, every 3rd frame, on its worker thread as in the node, or in the
frame with --sync) and BlazePose's landmarks on the `max_people` tallest.

The video is a real street (TUD-Stadtmitte, 640x480, up to 8 people, ../shared/data/real/tud), played
at its own 25 fps (a frame is not given before its time, so the worker-thread detector runs as it would
live), at 640x480 and scaled to 1280x720. For each size and max_people in --people: the median and p99
of the estimator's wall time per frame, the people reported and given landmarks per frame, the frame
rate the estimator could sustain (1000 / median), and the ratio against max_people 1 of the same size.
The process is pinned to 2 cores (the development machine has 2).

    .venv/bin/python benchmarks/people.py [--data DIR] [--people 1 3 5 10] [--frames 150] [--sync]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from physpose.keypoints import EstimatorConfig, KeypointEstimator, OnnxModel
from physpose.resources import DETECTOR_CARD, DETECTOR_SCORE, FAR_LANDMARKS_CARD, NEAR_PEOPLE, data_dir, share_dir

SIZES = ((640, 480), (1280, 720))


def _frames(video: Path, size: tuple[int, int], count: int) -> list[np.ndarray]:
    cap = cv2.VideoCapture(str(video))
    out: list[np.ndarray] = []
    while len(out) < count:
        ok, bgr = cap.read()
        if not ok:
            break
        if (bgr.shape[1], bgr.shape[0]) != size:
            bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_LINEAR)
        out.append(np.ascontiguousarray(bgr[:, :, ::-1]))
    cap.release()
    if not out:
        raise SystemExit(f"{video}: no frames")
    return out


def run(frames: list[np.ndarray], people: int, sync: bool, fps: float, card: Path, score: float) -> dict[str, float]:
    models = share_dir() / "models"
    landmarks = OnnxModel(models / "blazepose" / "pose_landmark_full.yaml", 1)
    detector = OnnxModel(card, 1)
    far = OnnxModel(share_dir() / FAR_LANDMARKS_CARD, 1)  # the people after the NEAR_PEOPLE tallest, as launched
    config = EstimatorConfig(
        detect_every=3, score_threshold=score, max_people=people, detect_async=not sync, near_people=NEAR_PEOPLE
    )
    est = KeypointEstimator(landmarks, detector, config, far)
    spent, reported, landmarked = [], [], []
    start = time.perf_counter()
    try:
        for k, image in enumerate(frames):
            due = start + k / fps
            while (now := time.perf_counter()) < due:  # the camera's pace: frame k is not there before k / fps
                time.sleep(min(due - now, 0.005))
            t0 = time.perf_counter()
            found = est(image)
            spent.append(time.perf_counter() - t0)
            reported.append(len(found.boxes))
            landmarked.append(int((found.keypoints[..., 2] > 0).any(axis=1).sum()) if len(found.boxes) else 0)
    finally:
        est.close()
    ms = 1e3 * np.asarray(spent[5:])
    return {
        "p50": float(np.median(ms)),
        "p99": float(np.percentile(ms, 99)),
        "people": float(np.mean(reported)),
        "landmarks": float(np.mean(landmarked)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", default=None, help="data directory (default $PHYSPOSE_DATA, else ../shared/data)")
    ap.add_argument("--people", type=int, nargs="+", default=[1, 3, 5, 10], help="max_people values")
    ap.add_argument("--frames", type=int, default=150, help="frames of the video per run")
    ap.add_argument("--sync", action="store_true", help="the detector in the frame (not on its worker thread)")
    ap.add_argument(
        "--detector",
        type=Path,
        default=share_dir() / DETECTOR_CARD,
        help="person detector card (default: the main launch's)",
    )
    ap.add_argument("--score", type=float, default=DETECTOR_SCORE, help="its score threshold (default: the launch's)")
    args = ap.parse_args()
    if not args.detector.is_file():
        ap.error(f"--detector {args.detector}: no such card")
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, set(list(os.sched_getaffinity(0))[:2]))
    video = data_dir(args.data) / "real" / "tud" / "TUD-Stadtmitte" / "TUD-Stadtmitte.mp4"
    rows = []
    with tqdm(total=len(SIZES) * len(args.people), desc="runs") as bar:
        for size in SIZES:
            frames = _frames(video, size, args.frames)
            base = None
            for n in args.people:
                r = run(frames, n, args.sync, 25.0, args.detector, args.score)
                base = base or r["p50"]
                rows.append((size, n, r, r["p50"] / base))
                bar.update()
    mode = "in the frame" if args.sync else "on its worker thread"
    print(
        f"\nKeypoints on TUD-Stadtmitte (real, up to 8 people), detector {args.detector.parent.name} (score "
        f"{args.score}) every 3rd frame {mode}, one "
        "onnxruntime thread per model, 2 cores; ms per frame after the first 5:\n"
    )
    print(
        "| size | max_people | ms p50 | ms p99 | frames/s at p50 | people reported | with landmarks | p50 / 1 person |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for (w, h), n, r, ratio in rows:
        print(
            f"| {w}x{h} | {n} | {r['p50']:.1f} | {r['p99']:.1f} | {1000 / r['p50']:.1f} | {r['people']:.1f} "
            f"| {r['landmarks']:.1f} | {ratio:.2f} |"
        )


if __name__ == "__main__":
    main()
