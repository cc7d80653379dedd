"""`physpose eval keypoints`: people and their 2D keypoints on photos with COCO keypoint annotations.

Each photo goes once through a fresh keypoint estimator configured as the main launch does (the person
detector, BlazePose's landmarks on the tallest `max_people`), with the detector run on it (a photo is its
own first frame). Reported:

- person recall by the ground truth's box height (< 60, 60-120, > 120 px): a ground-truth person is found
  when a reported box overlaps its box by IoU >= 0.5 (Hungarian matching per photo); crowd annotations
  and people with no box area are left out;
- PCK@0.5 (head): over the visible keypoints of the found people, the share within half a head size of
  the ground truth; COCO has no head boxes, so the head size is the distance between the ears when both
  are annotated, else twice the distance between the eyes, else a sixth of the box height;
- OKS AP: COCO's keypoint AP (object keypoint similarity with COCO's per-keypoint sigmas, the mean over
  OKS thresholds 0.50:0.05:0.95 of the 101-point interpolated precision; people with no annotated
  keypoint ignored), and AP at OKS 0.5;
- the cost per photo (median, p90).

A handful of photos gives a wide spread: the numbers say whether the pipeline works on real photos, not a
benchmark result.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from physpose.evaluation.tracking import HEIGHT_BINS, iou_distances, person_box
from physpose.keypoints.skeleton import COCO_17
from physpose.resources import DETECTOR_CARD

__all__ = ["COCO_SIGMAS", "KeypointEvalOptions", "evaluate_keypoints", "markdown", "oks"]

F64 = NDArray[np.float64]

COCO_KEYPOINTS = COCO_17  # COCO's 17 keypoints in its order (physpose.keypoints.skeleton)
COCO_SIGMAS = (
    np.array([0.26, 0.25, 0.25, 0.35, 0.35, 0.79, 0.79, 0.72, 0.72, 0.62, 0.62, 1.07, 1.07, 0.87, 0.87, 0.89, 0.89])
    / 10.0
)
OKS_THRESHOLDS = np.arange(0.5, 0.951, 0.05)


@dataclass
class KeypointEvalOptions:
    annotations: str
    images: str
    model: str = "models/blazepose/pose_landmark_full.yaml"
    detector: str | None = DETECTOR_CARD
    config: dict[str, Any] = field(default_factory=dict)
    progress: Callable[[int, int], None] | None = field(default=None, repr=False)


def oks(pred: F64, gt: F64, area: float) -> float:
    """COCO's object keypoint similarity of predicted (17, 2) keypoints with annotated (17, 3) ones."""
    visible = gt[:, 2] > 0
    if not visible.any():
        return 0.0
    d2 = ((pred[:, :2] - gt[:, :2]) ** 2).sum(axis=1)
    e = d2 / (2 * (2 * COCO_SIGMAS) ** 2 * (area + np.spacing(1)))
    return float(np.exp(-e[visible]).mean())


def _head_size(kp: F64, box_h: float) -> float:
    idx = {n: i for i, n in enumerate(COCO_KEYPOINTS)}
    le, re, ley, rey = kp[idx["left_ear"]], kp[idx["right_ear"]], kp[idx["left_eye"]], kp[idx["right_eye"]]
    if le[2] > 0 and re[2] > 0:
        return float(np.linalg.norm(le[:2] - re[:2]))
    if ley[2] > 0 and rey[2] > 0:
        return 2.0 * float(np.linalg.norm(ley[:2] - rey[:2]))
    return box_h / 6.0


def _ap(scores: list[float], matched: list[bool], n_gt: int) -> float:
    """COCO's 101-point interpolated average precision."""
    if n_gt == 0:
        return float("nan")
    order = np.argsort(-np.asarray(scores), kind="stable")
    tp = np.cumsum(np.asarray(matched, float)[order])
    fp = np.cumsum(1.0 - np.asarray(matched, float)[order])
    recall = tp / n_gt
    precision = tp / np.maximum(tp + fp, np.spacing(1))
    for i in range(len(precision) - 2, -1, -1):
        precision[i] = max(precision[i], precision[i + 1])
    out = []
    for r in np.linspace(0, 1, 101):
        k = np.searchsorted(recall, r, side="left")
        out.append(precision[k] if k < len(precision) else 0.0)
    return float(np.mean(out))


def _estimator(o: KeypointEvalOptions) -> Any:
    from physpose.evaluation.tracking import TrackingOptions
    from physpose.evaluation.tracking import main_launch_estimator as tracking_estimator

    # the same model, detector and settings as the tracking evaluation (the main launch's), synchronous:
    # a photo is seen once
    return tracking_estimator(TrackingOptions("", "", o.model, o.detector, {"detect_async": False} | o.config))


def evaluate_keypoints(o: KeypointEvalOptions) -> dict[str, Any]:
    import cv2

    try:
        coco = json.loads(Path(o.annotations).read_text())
        images = {int(im["id"]): im for im in coco["images"]}
        anns = coco["annotations"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{o.annotations}: not a COCO keypoint annotation file: {err}") from err
    by_image: dict[int, list[dict[str, Any]]] = {}
    for a in anns:
        by_image.setdefault(int(a["image_id"]), []).append(a)
    hits = {name: [0, 0] for name, _, _ in HEIGHT_BINS}
    pck_hit = pck_n = 0
    dets: list[tuple[float, int, F64]] = []  # score, image id, (17, 2) keypoints
    n_gt_kp = 0
    spent: list[float] = []
    per_image_gt: dict[int, list[tuple[F64, float]]] = {}
    est = _estimator(o)  # the models loaded once, not per photo
    full = est.crowd is not None  # a box detector's tracks: full-body boxes already
    names = list(est.keypoint_names)
    order = [names.index(n) for n in COCO_KEYPOINTS]
    try:
        for k, (image_id, im) in enumerate(sorted(images.items())):
            path = Path(o.images) / im["file_name"]
            bgr = cv2.imread(str(path))
            if bgr is None:
                raise ValueError(f"{path}: cannot be read as an image")
            est.reset()  # a photo is its own first frame: nobody followed
            t0 = time.perf_counter()
            found = est(np.ascontiguousarray(bgr[:, :, ::-1]))
            spent.append(time.perf_counter() - t0)
            pred_kp = np.asarray(found.keypoints, np.float64).reshape(-1, len(names), 3)[:, order]
            boxes = np.array([b if full else person_box(b) for b in found.boxes], np.float64).reshape(-1, 4)
            people = [a for a in by_image.get(image_id, []) if not a.get("iscrowd") and a["bbox"][2] * a["bbox"][3] > 0]
            gt_box = np.array([a["bbox"] for a in people], np.float64).reshape(-1, 4)
            d = iou_distances(gt_box, np.column_stack([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]]), 0.5)
            match: dict[int, int] = {}
            if d.size:
                cost = np.where(np.isnan(d), 9.0, d)
                r, c = linear_sum_assignment(cost)
                match = {int(i): int(j) for i, j in zip(r, c, strict=True) if cost[i, j] < 9.0}
            for i, a in enumerate(people):
                h = float(a["bbox"][3])
                for name, lo, hi in HEIGHT_BINS:
                    if lo <= h < hi:
                        hits[name][1] += 1
                        hits[name][0] += int(i in match)
                gt_kp = np.asarray(a["keypoints"], np.float64).reshape(17, 3)
                if a.get("num_keypoints", 0) > 0:
                    n_gt_kp += 1
                    per_image_gt.setdefault(image_id, []).append((gt_kp, float(a["area"])))
                    if i in match:
                        p = pred_kp[match[i]]
                        vis = gt_kp[:, 2] > 0
                        head = _head_size(gt_kp, h)
                        dist = np.linalg.norm(p[:, :2] - gt_kp[:, :2], axis=1)
                        ok = vis & (p[:, 2] > 0)
                        pck_hit += int((dist[ok] <= 0.5 * head).sum())
                        pck_n += int(vis.sum())
            for j in range(len(pred_kp)):
                if (pred_kp[j, :, 2] > 0).any():
                    dets.append((float(found.scores[j]), image_id, pred_kp[j, :, :2]))
            if o.progress is not None:
                o.progress(k + 1, len(images))
    finally:
        est.close()
    aps = []
    for t in OKS_THRESHOLDS:
        scores, matched = [], []
        used: dict[int, set[int]] = {}
        for score, image_id, kp in sorted(dets, key=lambda x: -x[0]):
            gts = per_image_gt.get(image_id, [])
            best, best_j = t, -1
            for j, (g, area) in enumerate(gts):
                if j in used.setdefault(image_id, set()):
                    continue
                s = oks(kp, g, area)
                if s >= best:
                    best, best_j = s, j
            scores.append(score)
            matched.append(best_j >= 0)
            if best_j >= 0:
                used[image_id].add(best_j)
        aps.append(_ap(scores, matched, n_gt_kp))
    return {
        "images": len(images),
        "people": int(sum(v[1] for v in hits.values())),
        "recall_by_height": {
            k: {"people": v[1], "recall": v[0] / v[1] if v[1] else float("nan")} for k, v in hits.items()
        },
        "pck_head_0.5": pck_hit / pck_n if pck_n else float("nan"),
        "keypoints_annotated": pck_n,
        "ap": float(np.nanmean(aps)),
        "ap50": aps[0],
        "ms_per_image_median": 1e3 * float(np.median(spent)),
        "ms_per_image_p90": 1e3 * float(np.percentile(spent, 90)),
    }


def markdown(results: dict[str, dict[str, Any]]) -> str:
    lines = [
        "| detector | photos | people | recall < 60 / 60-120 / > 120 px | PCK@0.5 head | OKS AP | AP50 "
        "| ms/photo p50 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        bins = " / ".join(
            "-" if not v["people"] else f"{v['recall']:.2f} ({v['people']})" for v in r["recall_by_height"].values()
        )
        lines.append(
            f"| {name} | {r['images']} | {r['people']} | {bins} | {r['pck_head_0.5']:.3f} | {r['ap']:.3f} "
            f"| {r['ap50']:.3f} | {r['ms_per_image_median']:.0f} |"
        )
    return "\n".join(lines)
