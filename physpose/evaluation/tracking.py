"""`physpose eval tracking`: the keypoint node's people (boxes and track ids) on real video against MOT ground
truth.

The video goes frame by frame through the keypoint estimator exactly as the main launch configures it
(physpose.keypoints.estimator with the node's settings; `--config` overrides), in order and without
dropping frames. Each person it reports is a box: the detector's person box when the person was detected
in that frame (with a box detector: the box tracker's full-body box), else the extent of the landmarks
widened to a full-body box (`person_box`). Boxes are
matched to the ground truth's (MOT `gt/gt.txt`: frame, id, x, y, w, h, conf, ...) at IoU >= 0.5 by
motmetrics, which gives IDF1, MOTA, ID switches, recall and precision; recall is also split by the ground
truth's box height (< 60, 60-120, > 120 px), the bins the issue's targets name.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.resources import DETECTOR_CARD, DETECTOR_SCORE, FAR_LANDMARKS_CARD, NEAR_PEOPLE

__all__ = [
    "HEIGHT_BINS",
    "TrackingOptions",
    "evaluate_tracking",
    "half_size_mosaic",
    "iou_distances",
    "main_launch_estimator",
    "markdown",
    "mosaic_ground_truth",
    "person_box",
    "read_mot",
]

F64 = NDArray[np.float64]

HEIGHT_BINS: tuple[tuple[str, float, float], ...] = (
    ("< 60 px", 0.0, 60.0),
    ("60-120 px", 60.0, 120.0),
    ("> 120 px", 120.0, float("inf")),
)

# landmark extent -> full-body box: the landmarks stop at the eyes and ears above and at the heels and toes
# below, inside a person's outline at the sides (chosen on TUD-Campus, the tuning sequence; README)
BOX_PAD = (0.12, 0.16, 0.12, 0.03)  # left, top, right, bottom, as shares of the extent's height


def read_mot(path: str | Path) -> dict[int, F64]:
    """MOT ground truth (or results) by frame: (n, 5) rows of id, x, y, w, h (pixels, top-left corner).
    Rows whose confidence (column 7) is 0 are ignored regions and are left out."""
    try:
        rows = np.loadtxt(path, delimiter=",", ndmin=2)
    except (OSError, ValueError) as err:
        raise ValueError(f"{path}: not a MOT file (frame,id,x,y,w,h,conf,...): {err}") from err
    if rows.size and rows.shape[1] < 6:
        raise ValueError(f"{path}: MOT rows need at least 6 columns, found {rows.shape[1]}")
    if rows.size and rows.shape[1] >= 7:
        rows = rows[rows[:, 6] != 0]
    out: dict[int, F64] = {}
    for frame in np.unique(rows[:, 0]).astype(int) if rows.size else []:
        out[int(frame)] = rows[rows[:, 0] == frame][:, 1:6]
    return out


def half_size_mosaic(rgb: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """The frame as a 2x2 mosaic of itself (the top-right and bottom-left copies mirrored, so that no two
    neighbours repeat each other) shrunk back to the frame's size: everyone half as tall, four times as
    many; real people of 120-240 px become people of 60-120 px."""
    import cv2

    mirrored = rgb[:, ::-1]
    big = np.concatenate([np.concatenate([rgb, mirrored], 1), np.concatenate([mirrored, rgb], 1)], 0)
    return np.asarray(cv2.resize(big, (rgb.shape[1], rgb.shape[0]), interpolation=cv2.INTER_AREA), np.uint8)


def mosaic_ground_truth(gt: dict[int, F64], width: int, height: int) -> dict[int, F64]:
    """MOT rows (id, x, y, w, h) moved into half_size_mosaic's four copies of a width x height frame; the
    copies' ids are told apart by adding 1,000,000 x the copy's index."""
    out: dict[int, F64] = {}
    for frame, rows in gt.items():
        copies = []
        for k, (oy, ox) in enumerate([(0, 0), (0, width), (height, 0), (height, width)]):
            r = rows.copy()
            if (oy == 0) != (ox == 0):  # a mirrored copy
                r[:, 1] = width - r[:, 1] - r[:, 3]
            r[:, 0] += 1_000_000 * k
            r[:, 1] += ox
            r[:, 2] += oy
            r[:, 1:5] /= 2.0
            copies.append(r)
        out[frame] = np.concatenate(copies)
    return out


def iou_distances(gt_xywh: F64, hyp_xywh: F64, min_iou: float) -> F64:
    """1 - IoU of every ground-truth box with every hypothesis (x, y, w, h), NaN where IoU < min_iou (no
    match): motmetrics' distance matrix (its own iou_matrix needs numpy < 2)."""
    a, b = np.asarray(gt_xywh, np.float64).reshape(-1, 4), np.asarray(hyp_xywh, np.float64).reshape(-1, 4)
    if not len(a) or not len(b):
        return np.full((len(a), len(b)), np.nan)
    lo = np.maximum(a[:, None, :2], b[None, :, :2])
    hi = np.minimum(a[:, None, :2] + a[:, None, 2:], b[None, :, :2] + b[None, :, 2:])
    inter = np.prod(np.clip(hi - lo, 0, None), axis=2)
    union = a[:, None, 2] * a[:, None, 3] + b[None, :, 2] * b[None, :, 3] - inter
    iou = inter / np.maximum(union, 1e-9)
    return np.where(iou >= min_iou, 1.0 - iou, np.nan)


def person_box(extent: NDArray[np.floating], pad: Sequence[float] = BOX_PAD) -> F64:
    """A full-body box (x0, y0, x1, y1) from a landmark extent (x0, y0, x1, y1)."""
    x0, y0, x1, y1 = (float(v) for v in extent)
    h = max(y1 - y0, 1.0)
    return np.array([x0 - pad[0] * h, y0 - pad[1] * h, x1 + pad[2] * h, y1 + pad[3] * h])


@dataclass
class TrackingOptions:
    video: str
    gt: str
    model: str = "models/blazepose/pose_landmark_full.yaml"
    detector: str | None = DETECTOR_CARD  # as the main launch; None: the landmark card's own
    config: dict[str, Any] = field(default_factory=dict)  # EstimatorConfig overrides
    far_model: str = FAR_LANDMARKS_CARD  # the landmarks of the people after the NEAR_PEOPLE tallest ('': none)
    iou: float = 0.5
    max_frames: int | None = None
    mosaic: bool = False  # each frame as half_size_mosaic of itself, the ground truth moved with it
    progress: Callable[[int, int], None] | None = field(default=None, repr=False)


def main_launch_estimator(o: TrackingOptions) -> Any:
    """The keypoint estimator as launch/physpose.launch.yaml configures it (the detector in the frame)."""
    from physpose.keypoints import EstimatorConfig, KeypointEstimator, OnnxModel
    from physpose.resources import package_path

    pose = OnnxModel(package_path(o.model))
    det_path = package_path(o.detector) if o.detector else pose.card.decoder.detector
    detector = OnnxModel(det_path) if det_path else None
    # launch/physpose.launch.yaml's keypoints node (its detector every 3rd frame), the detector in the frame:
    # the node runs it on a worker thread and merges it when it is done, which offline (frames as fast as
    # they go) would depend on timing; at 25-30 fps its 50 ms bring the people a frame or two later
    settings: dict[str, Any] = {
        "detect_every": 3,
        "score_threshold": DETECTOR_SCORE,
        "max_people": 8,
        "detect_async": False,
        "near_people": NEAR_PEOPLE,
    }
    far = None
    if o.detector is None:  # BlazePose's own detector, as launched before the crowd detector
        settings = {"detect_every": 10, "max_people": 8, "detect_async": False}
    elif o.far_model:  # the lighter landmarks for the people after the nearest
        far = OnnxModel(package_path(o.far_model))
    settings |= dict(o.config)
    return KeypointEstimator(pose, detector, EstimatorConfig(**settings), far)


def evaluate_tracking(o: TrackingOptions) -> dict[str, Any]:
    """IDF1, MOTA, ID switches, recall and precision (motmetrics), recall by height, ms per frame."""
    import motmetrics as mm

    from physpose.camera.video_file import VideoFile

    gt = read_mot(o.gt)
    if not gt:
        raise ValueError(f"{o.gt}: no ground-truth boxes")
    video = VideoFile(o.video)
    total = video.frame_count or max(gt)
    est = main_launch_estimator(o)
    acc = mm.MOTAccumulator(auto_id=False)
    spent: list[float] = []
    try:
        for frame, rgb in enumerate(video.frames(o.max_frames), start=1):  # MOT frames count from 1
            if o.mosaic:
                if frame == 1:
                    gt = mosaic_ground_truth(gt, rgb.shape[1], rgb.shape[0])
                rgb = half_size_mosaic(rgb)
            t0 = time.perf_counter()
            found = est(rgb)
            spent.append(time.perf_counter() - t0)
            full = getattr(est, "crowd", None) is not None  # a box detector's tracks: full-body boxes already
            hyp = np.array([b if full else person_box(b) for b in found.boxes], np.float64).reshape(-1, 4)
            hyp_xywh = np.column_stack([hyp[:, :2], hyp[:, 2:] - hyp[:, :2]]) if len(hyp) else np.zeros((0, 4))
            g = gt.get(frame, np.zeros((0, 5)))
            dist = iou_distances(g[:, 1:5], hyp_xywh, o.iou)
            acc.update(g[:, 0].astype(int).tolist(), [int(i) for i in found.track_ids], dist, frameid=frame)
            if o.progress is not None:
                o.progress(frame, total)
    finally:
        video.close()
        est.close()
    frame = video.read
    if frame == 0:
        raise ValueError(f"{o.video}: no frames could be read")
    mh = mm.metrics.create()
    names = ["idf1", "mota", "num_switches", "recall", "precision", "num_frames", "num_objects", "mostly_tracked"]
    summary = mh.compute(acc, metrics=names, name="run")
    out: dict[str, Any] = {k: float(summary[k].iloc[0]) for k in names}
    out["recall_by_height"] = _recall_by_height(acc, gt)
    out["ms_per_frame_median"] = 1e3 * float(np.median(spent))
    out["ms_per_frame_p90"] = 1e3 * float(np.percentile(spent, 90))
    out["frames"] = frame
    return out


def _recall_by_height(acc: Any, gt: dict[int, F64]) -> dict[str, dict[str, float]]:
    events = acc.mot_events
    matched = events[events["Type"].isin(["MATCH", "SWITCH"])]
    hit = {(int(f), int(o)) for (f, _), o in zip(matched.index, matched["OId"], strict=True)}
    last = int(events.index.get_level_values(0).max())  # the last frame evaluated
    out: dict[str, dict[str, float]] = {}
    for name, lo, hi in HEIGHT_BINS:
        n = found = 0
        for frame, rows in gt.items():
            if frame > last:
                continue
            for row in rows:
                if lo <= row[4] < hi:
                    n += 1
                    found += (frame, int(row[0])) in hit
        out[name] = {"boxes": float(n), "recall": found / n if n else float("nan")}
    return out


def markdown(results: dict[str, dict[str, Any]]) -> str:
    """One row per sequence (recall to 4 places: 0.8997 is not the 0.9 that 3 places would print)."""
    lines = [
        "| sequence | frames | IDF1 | MOTA | ID switches | recall | precision | recall < 60 / 60-120 / > 120 px "
        "| ms/frame p50 / p90 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        bins = " / ".join("-" if not v["boxes"] else f"{v['recall']:.4f}" for v in r["recall_by_height"].values())
        lines.append(
            f"| {name} | {r['frames']} | {r['idf1']:.3f} | {r['mota']:.3f} | {int(r['num_switches'])} "
            f"| {r['recall']:.4f} | {r['precision']:.3f} | {bins} "
            f"| {r['ms_per_frame_median']:.1f} / {r['ms_per_frame_p90']:.1f} |"
        )
    return "\n".join(lines)
