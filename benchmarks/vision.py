"""Per-frame costs of the vision nodes' work on one core: optical flow per method, keypoints per model kind.

Flow: milliseconds to compute dense flow between two 640x480 frames of a synthetic texture under a
known motion, for each method (the node adds ~0.3 ms for conversion and grid pooling), with the mean
end-point error against the true flow. Keypoints: preprocessing (crop/letterbox, normalization),
onnxruntime inference and decoding per 640x480 frame, for the tiny ONNX models of the test suite
(tests/keypoints/tiny_models.py, built into a temporary folder): they measure the pipeline's own
overhead; a real model's inference time is its own. BlazePose (models/blazepose): the detector's and
the landmark model's milliseconds on a frame of the demo render (320x240) and on scikit-image's
astronaut photo (512x512, where installed), and a followed frame's total (landmarks only).

    python benchmarks/vision.py [--repeat 20] [--threads 1] [--methods dis_fast,farneback] [--budget-s 3]
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from physpose.flow import METHODS, FlowEstimator
from physpose.flow.synthetic import affine_motion, endpoint_error, texture, true_flow, visible_mask, warp
from physpose.keypoints import EstimatorConfig, KeypointEstimator, OnnxModel

H, W = 480, 640


def timed(call: Callable[[], Any], repeat: int, budget_s: float) -> tuple[list[float], list[Any]]:
    """Wall times (s) and results of up to `repeat` calls after one warm-up, stopping once `budget_s` is spent."""
    call()
    times: list[float] = []
    results: list[Any] = []
    start = time.perf_counter()
    while len(times) < repeat and (not times or time.perf_counter() - start < budget_s):
        t = time.perf_counter()
        results.append(call())
        times.append(time.perf_counter() - t)
    return times, results


def flow_table(methods: list[str], repeat: int, budget_s: float) -> list[str]:
    first = texture(H, W, seed=7)
    matrix = affine_motion((3.0, -2.0), rotation_deg=1.0, zoom=1.01, centre=(W / 2, H / 2))
    second = warp(first, matrix)
    truth, mask = true_flow(matrix, H, W), visible_mask(matrix, H, W)
    rows = ["| flow method | ms per 640x480 frame (median) | min | runs | mean EPE (px) |", "|---|---|---|---|---|"]
    for name in methods:
        est = FlowEstimator(name)
        a, b = est.prepare(first), est.prepare(second)
        times, flows = timed(functools.partial(est.compute, a, b), repeat, budget_s)
        epe = endpoint_error(flows[-1], truth, mask)
        rows.append(
            f"| {name} | {1000 * statistics.median(times):.2f} | {1000 * min(times):.2f} | {len(times)} | {epe:.3f} |"
        )
    return rows


def keypoint_table(repeat: int, budget_s: float, threads: int) -> list[str]:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "keypoints"))
    import tiny_models as tm  # the test suite's model builders (needs the dev extra's onnx)

    rows = [
        "| keypoint model (tiny test graph) | people | preprocess ms | inference ms | decode ms | total ms |",
        "|---|---|---|---|---|---|",
    ]
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        paths = tm.build_all(folder)
        people = [tm.person_at(60, 100), tm.person_at(400, 150)]
        boxes = np.zeros((1, 6, 50), np.float32)
        for i, p in enumerate(people):
            (a, b), (c, d) = tm.letterbox_to_input(np.array([p.min(0) - 12, p.max(0) + 12]), (W, H), (320, 320))
            boxes[0, :5, i] = ((a + c) / 2, (b + d) / 2, c - a, d - b, 0.9)
        detector = tm.save(
            tm.constant_model({"output0": boxes}, 320, 320),
            folder,
            "det2",
            tm.detector_card({"type": "yolo"}, 320, 320),
        )
        cases = [
            ("heatmap 192x256, crop tracker", paths["heatmap"], None, people[:1]),
            ("simcc 192x256, crop tracker", paths["simcc"], None, people[:1]),
            ("heatmap 192x256 + yolo detector 320x320", paths["heatmap"], detector, people),
            ("simcc 192x256 + yolo detector 320x320", paths["simcc"], detector, people),
            ("yolo_pose 640x640 (constant rows)", paths["yolo_pose"], None, people[:1]),
        ]
        for label, pose_path, det_path, shown in cases:
            estimator = KeypointEstimator(
                OnnxModel(pose_path, threads),
                OnnxModel(det_path, threads) if det_path else None,
                EstimatorConfig(detect_every=1),
            )
            image = tm.draw_people(H, W, shown)
            _, results = timed(functools.partial(estimator, image), repeat, budget_s)
            stages = [r.times for r in results]
            pre, inf, dec = (
                1000 * statistics.median(getattr(t, f) for t in stages)
                for f in ("preprocess_s", "inference_s", "decode_s")
            )
            count = len(results[-1].scores)
            rows.append(f"| {label} | {count} | {pre:.2f} | {inf:.2f} | {dec:.2f} | {pre + inf + dec:.2f} |")
    return rows


def blazepose_table(repeat: int, budget_s: float, threads: int) -> list[str]:
    from physpose.bag import BagReader
    from physpose.interfaces import decompress, deserialize
    from physpose.keypoints.blazepose import BlazePose, BlazePoseConfig
    from physpose.resources import share_dir

    images: list[tuple[str, Any]] = []
    with BagReader(share_dir() / "recordings" / "demo_walk.mcap") as reader:
        for i, m in enumerate(reader.messages(["/cam0/image_raw/compressed"])):
            if i == 150:
                images.append(
                    (
                        "demo_walk cam0 frame 150, 320x240",
                        decompress(deserialize(m.data, "sensor_msgs/msg/CompressedImage"), "rgb8")[0],
                    )
                )
                break
    try:
        from skimage.data import astronaut

        images.append(("astronaut photo, 512x512", astronaut()))  # type: ignore[no-untyped-call]
    except ImportError:
        pass
    landmarks = OnnxModel(share_dir() / "models" / "blazepose" / "pose_landmark_full.yaml", threads)
    assert landmarks.card.decoder.detector is not None
    detector = OnnxModel(landmarks.card.decoder.detector, threads)
    rows = [
        "| BlazePose | detector ms | landmarks ms | preprocess ms | decode ms | followed frame ms |",
        "|---|---|---|---|---|---|",
    ]
    for label, image in images:
        bp = BlazePose(landmarks, detector, BlazePoseConfig())
        det, _ = timed(functools.partial(bp.detect, image), repeat, budget_s)
        bp(image)  # acquire the person; from here on each call follows them by the landmarks alone
        total, results = timed(functools.partial(bp, image), repeat, budget_s)
        t = [r.times for r in results if not r.detected]
        lm, pre, dec = (
            1000 * statistics.median(getattr(x, f) for x in t) for f in ("landmarks_s", "preprocess_s", "decode_s")
        )
        rows.append(
            f"| {label} | {1000 * statistics.median(det):.2f} | {lm:.2f} | {pre:.2f} | {dec:.2f} "
            f"| {1000 * statistics.median(total):.2f} |"
        )
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=20, help="timed runs per row (after one warm-up)")
    parser.add_argument("--budget-s", type=float, default=3.0, help="stop a row's runs after this many seconds")
    parser.add_argument("--threads", type=int, default=1, help="OpenCV and onnxruntime threads (1: one core)")
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated flow methods")
    parser.add_argument("--no-keypoints", action="store_true", help="only the flow table")
    args = parser.parse_args()
    unknown = [m for m in args.methods.split(",") if m not in METHODS]
    if unknown:
        parser.error(f"unknown flow methods {', '.join(unknown)} (methods: {', '.join(METHODS)})")
    cv2.setNumThreads(args.threads)
    print(f"OpenCV {cv2.__version__}, {args.threads} thread(s)\n")
    print("\n".join(flow_table(args.methods.split(","), args.repeat, args.budget_s)))
    if not args.no_keypoints:
        print()
        print("\n".join(keypoint_table(args.repeat, args.budget_s, args.threads)))
        print()
        print("\n".join(blazepose_table(args.repeat, args.budget_s, args.threads)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
