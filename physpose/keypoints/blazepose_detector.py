"""BlazePose's person detector decoded as MediaPipe does (physpose.keypoints.blazepose runs it).

The detector sees the whole image letterboxed to 224x224 and outputs, per SSD anchor, a box (the face) and
4 keypoints relative to the anchor in units of 1/224, and a score logit. `ssd_anchors` generates the 2254
anchors as MediaPipe's SsdAnchorsCalculator does for the pose detector; `decode_detections` turns the raw
outputs into detections, overlapping ones merged by `weighted_nms`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from physpose.keypoints.decoders import check_finite, iou
from physpose.keypoints.errors import KeypointsError

__all__ = [
    "DETECTOR_INPUT",
    "NUM_ANCHORS",
    "BlazePoseDetections",
    "decode_detections",
    "sigmoid",
    "ssd_anchors",
    "weighted_nms",
]

F32 = npt.NDArray[np.float32]

DETECTOR_INPUT = 224
NUM_ANCHORS = 2254


def sigmoid(x: npt.NDArray[np.floating]) -> F32:
    """The logistic function in float32 (logits clipped to +-100)."""
    out: F32 = (1.0 / (1.0 + np.exp(-np.clip(np.asarray(x, np.float64), -100.0, 100.0)))).astype(np.float32)
    return out


def ssd_anchors(
    input_size: int = DETECTOR_INPUT,
    strides: tuple[int, ...] = (8, 16, 32, 32, 32),
    offset: float = 0.5,
    aspect_ratios: tuple[float, ...] = (1.0,),
    interpolated_aspect_ratio: float = 1.0,
) -> F32:
    """(A, 2) anchor centres (x, y) in 0..1 of the input, in the order of MediaPipe's SsdAnchorsCalculator
    with fixed anchor size (every anchor 1 x 1, so only the centres matter).

    Consecutive layers of the same stride share one feature map; each layer adds one anchor per aspect
    ratio and one interpolated anchor per cell, all at the cell's centre."""
    centres: list[F32] = []
    layer = 0
    while layer < len(strides):
        per_cell = 0
        last = layer
        while last < len(strides) and strides[last] == strides[layer]:
            per_cell += len(aspect_ratios) + (1 if interpolated_aspect_ratio > 0 else 0)
            last += 1
        size = math.ceil(input_size / strides[layer])
        y, x = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
        cells = np.stack([(x.ravel() + offset) / size, (y.ravel() + offset) / size], axis=1)
        centres.append(np.repeat(cells, per_cell, axis=0).astype(np.float32))
        layer = last
    return np.concatenate(centres)


@dataclass(frozen=True)
class BlazePoseDetections:
    """Detections in the detector's input pixels (continuous, 0 at the edge): boxes (M, 4) x0, y0, x1, y1;
    keypoints (M, 4, 2); scores (M,)."""

    boxes: F32
    keypoints: F32
    scores: F32

    def __len__(self) -> int:
        return int(self.scores.shape[0])


def weighted_nms(boxes: F32, scores: F32, iou_threshold: float, max_count: int) -> list[npt.NDArray[np.intp]]:
    """MediaPipe's weighted non-maximum suppression: best first, each kept detection with the indices of
    all the remaining ones overlapping it by more than `iou_threshold` (itself included), to be averaged."""
    order = np.argsort(-scores, kind="stable")
    groups: list[npt.NDArray[np.intp]] = []
    while order.size and len(groups) < max_count:
        overlaps = iou(boxes[order[0]], boxes[order])
        members = overlaps > iou_threshold
        members[0] = True
        groups.append(order[members])
        order = order[~members]
    return groups


def decode_detections(
    raw_boxes: F32,
    raw_scores: F32,
    anchors: F32,
    score_threshold: float,
    iou_threshold: float = 0.3,
    max_count: int = 8,
    names: tuple[str, str] = ("Identity", "Identity_1"),
) -> BlazePoseDetections:
    """The detector's (1, A, 12) regressors and (1, A, 1) score logits → detections above
    `score_threshold`, merged by weighted NMS (MediaPipe's TensorsToDetections with x/y/w/h scale 224,
    reversed output order: x, y, w, h, then 4 keypoints as x, y)."""
    a = anchors.shape[0]
    if raw_boxes.shape != (1, a, 12):
        raise KeypointsError(f"model output {names[0]} has shape {list(raw_boxes.shape)}; expected [1, {a}, 12]")
    if raw_scores.shape not in ((1, a, 1), (1, a)):
        raise KeypointsError(f"model output {names[1]} has shape {list(raw_scores.shape)}; expected [1, {a}, 1]")
    check_finite(names[0], raw_boxes)
    check_finite(names[1], raw_scores)
    scores = sigmoid(raw_scores.reshape(a))
    keep = scores >= score_threshold
    raw, anc, scores = raw_boxes[0, keep], anchors[keep], scores[keep]
    s = float(DETECTOR_INPUT)
    centre = raw[:, 0:2] / s + anc
    half = raw[:, 2:4] / s / 2
    boxes = (np.concatenate([centre - half, centre + half], axis=1) * s).astype(np.float32)
    points = ((raw[:, 4:12].reshape(-1, 4, 2) / s + anc[:, None, :]) * s).astype(np.float32)
    out_boxes, out_points, out_scores = [], [], []
    for group in weighted_nms(boxes, scores, iou_threshold, max_count):
        w = scores[group] / scores[group].sum()
        out_boxes.append((boxes[group] * w[:, None]).sum(axis=0))
        out_points.append((points[group] * w[:, None, None]).sum(axis=0))
        out_scores.append(scores[group[0]])
    if not out_scores:
        return BlazePoseDetections(
            np.zeros((0, 4), np.float32), np.zeros((0, 4, 2), np.float32), np.zeros(0, np.float32)
        )
    return BlazePoseDetections(
        np.stack(out_boxes).astype(np.float32),
        np.stack(out_points).astype(np.float32),
        np.array(out_scores, np.float32),
    )
