"""Output decoders of the common model families, all in input-pixel coordinates.

- heatmap (SimpleBaseline, HRNet, ViTPose; MMPose's MSRA codec): (N, K, h, w) maps; the peak, moved a
  quarter cell towards the higher neighbour, times the stride input/heatmap.
- simcc (RTMPose): simcc_x (N, K, W*r) and simcc_y (N, K, H*r) 1-D classifications; the argmax over r,
  the split ratio; confidence is the lower of the two maxima (MMPose's get_simcc_maximum).
- yolo_pose (Ultralytics YOLOv8/11-pose): (1, 5+3K, A) (or (1, A, 5+3K)) rows of cx, cy, w, h, person
  score, then x, y, visibility per keypoint, all post-sigmoid; or an end-to-end export's (1, A, 6+3K)
  rows of x1, y1, x2, y2, score, class, keypoints, already suppressed.
- yolo (Ultralytics YOLOv8/11 detection): (1, 4+C, A) (or (1, A, 4+C), told apart as the smaller axis
  being the channels) of cx, cy, w, h and C class scores.
- boxes (end-to-end detectors such as mmdeploy's RTMDet): dets (1, A, 5) of x1, y1, x2, y2, score and
  optional labels (1, A).
- centernet (CenterNet heads, e.g. MoveNet MultiPose's): a person-centre heatmap (1, h, w, 1) after its
  sigmoid, box height and width (1, h, w, 2) and the centre's sub-cell offset y, x (1, h, w, 2), in cells.

Non-finite outputs raise KeypointsError: a model that produced NaN says nothing about where people are.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from physpose.keypoints.errors import KeypointsError

__all__ = [
    "Detections",
    "check_finite",
    "decode_boxes",
    "decode_centernet",
    "decode_heatmap",
    "decode_nanodet",
    "decode_simcc",
    "decode_yolo",
    "decode_yolo_pose",
    "iou",
    "nms",
]

F32 = npt.NDArray[np.float32]


@dataclass(frozen=True)
class Detections:
    """People found in one image: boxes (M, 4) as u_min, v_min, u_max, v_max; scores (M,);
    keypoints (M, K, 3) for pose detectors, None for plain detectors."""

    boxes: F32
    scores: F32
    keypoints: F32 | None = None

    def __len__(self) -> int:
        return int(self.scores.shape[0])


def check_finite(name: str, array: npt.NDArray[np.floating]) -> None:
    if not np.isfinite(array).all():
        bad = int(np.count_nonzero(~np.isfinite(array)))
        raise KeypointsError(f"model output {name} has {bad} non-finite values of {array.size}")


def _shape_error(name: str, array: npt.NDArray[np.floating], expected: str) -> KeypointsError:
    return KeypointsError(f"model output {name} has shape {list(array.shape)}; the decoder expects {expected}")


def iou(box: F32, boxes: F32) -> F32:
    """Intersection over union of one box with each of (M, 4) boxes."""
    u0 = np.maximum(box[0], boxes[:, 0])
    v0 = np.maximum(box[1], boxes[:, 1])
    u1 = np.minimum(box[2], boxes[:, 2])
    v1 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(u1 - u0, 0, None) * np.clip(v1 - v0, 0, None)
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    out: F32 = (inter / np.maximum(area + areas - inter, 1e-9)).astype(np.float32)
    return out


def nms(boxes: F32, scores: F32, iou_threshold: float, max_count: int) -> npt.NDArray[np.intp]:
    """Indices of the boxes kept by greedy non-maximum suppression, best first."""
    order = np.argsort(-scores, kind="stable")
    keep: list[int] = []
    while order.size and len(keep) < max_count:
        best = int(order[0])
        keep.append(best)
        rest = order[1:]
        order = rest[iou(boxes[best], boxes[rest]) <= iou_threshold]
    return np.array(keep, dtype=np.intp)


def decode_heatmap(heatmaps: F32, input_width: int, input_height: int, name: str = "heatmaps") -> F32:
    """(N, K, h, w) heatmaps → (N, K, 3) keypoints (u, v in input pixels, confidence)."""
    if heatmaps.ndim != 4:
        raise _shape_error(name, heatmaps, "(N, K, height, width)")
    check_finite(name, heatmaps)
    n, k, h, w = heatmaps.shape
    flat = heatmaps.reshape(n, k, h * w)
    index = flat.argmax(axis=2)
    values = np.take_along_axis(flat, index[..., None], axis=2)[..., 0]
    y, x = np.divmod(index, w)
    ni, ki = np.meshgrid(np.arange(n), np.arange(k), indexing="ij")

    def towards_higher(along_x: bool) -> F32:
        pos, size = (x, w) if along_x else (y, h)
        lo, hi = np.clip(pos - 1, 0, size - 1), np.clip(pos + 1, 0, size - 1)
        if along_x:
            diff = heatmaps[ni, ki, y, hi] - heatmaps[ni, ki, y, lo]
        else:
            diff = heatmaps[ni, ki, hi, x] - heatmaps[ni, ki, lo, x]
        shift: F32 = (0.25 * np.sign(diff) * ((pos > 0) & (pos < size - 1))).astype(np.float32)
        return shift

    out = np.empty((n, k, 3), np.float32)
    out[..., 0] = (x + towards_higher(True)) * (input_width / w)
    out[..., 1] = (y + towards_higher(False)) * (input_height / h)
    out[..., 2] = np.clip(values, 0.0, 1.0)
    return out


def decode_simcc(simcc_x: F32, simcc_y: F32, split_ratio: float, names: Sequence[str] = ("simcc_x", "simcc_y")) -> F32:
    """simcc_x (N, K, Wx) and simcc_y (N, K, Wy) → (N, K, 3) keypoints in input pixels."""
    if simcc_x.ndim != 3:
        raise _shape_error(names[0], simcc_x, "(N, K, bins)")
    if simcc_y.ndim != 3 or simcc_y.shape[:2] != simcc_x.shape[:2]:
        raise _shape_error(names[1], simcc_y, f"({simcc_x.shape[0]}, {simcc_x.shape[1]}, bins)")
    check_finite(names[0], simcc_x)
    check_finite(names[1], simcc_y)
    out = np.empty((*simcc_x.shape[:2], 3), np.float32)
    out[..., 0] = simcc_x.argmax(axis=2) / split_ratio
    out[..., 1] = simcc_y.argmax(axis=2) / split_ratio
    out[..., 2] = np.clip(np.minimum(simcc_x.max(axis=2), simcc_y.max(axis=2)), 0.0, 1.0)
    return out


def _rows(output: F32, width: int, name: str, expected: str) -> F32:
    """The (A, width) rows of a (1, width, A) or (1, A, width) output."""
    if output.ndim != 3 or output.shape[0] != 1 or width not in output.shape[1:]:
        raise _shape_error(name, output, expected)
    rows = output[0].T if output.shape[1] == width and output.shape[2] != width else output[0]
    check_finite(name, rows)
    return np.ascontiguousarray(rows, dtype=np.float32)


def _xyxy(centre_size: F32) -> F32:
    cx, cy, w, h = centre_size.T
    return np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1).astype(np.float32)


def decode_yolo_pose(
    output: F32,
    num_keypoints: int,
    score_threshold: float,
    iou_threshold: float,
    max_people: int,
    name: str = "output0",
) -> Detections:
    """An Ultralytics pose output → people above `score_threshold`, suppressed at `iou_threshold`."""
    raw, end_to_end = 5 + 3 * num_keypoints, 6 + 3 * num_keypoints
    if output.ndim == 3 and output.shape[2] == end_to_end and output.shape[1] != raw:
        rows = _rows(output, end_to_end, name, "")
        rows = rows[rows[:, 4] >= score_threshold]
        rows = rows[np.argsort(-rows[:, 4], kind="stable")[:max_people]]
        boxes, scores, points = rows[:, :4], rows[:, 4], rows[:, 6:]
    else:
        rows = _rows(output, raw, name, f"(1, {raw}, anchors) or (1, anchors, {raw}) or (1, N, {end_to_end})")
        rows = rows[rows[:, 4] >= score_threshold]
        boxes = _xyxy(rows[:, :4])
        keep = nms(boxes, rows[:, 4], iou_threshold, max_people)
        boxes, scores, points = boxes[keep], rows[keep, 4], rows[keep, 5:]
    keypoints = points.reshape(-1, num_keypoints, 3).copy()
    keypoints[..., 2] = np.clip(keypoints[..., 2], 0.0, 1.0)
    return Detections(np.ascontiguousarray(boxes), np.ascontiguousarray(scores), keypoints)


def decode_yolo(
    output: F32, person_class: int, score_threshold: float, iou_threshold: float, max_people: int, name: str = "output0"
) -> Detections:
    """An Ultralytics detection output → person boxes above `score_threshold`, suppressed."""
    if output.ndim != 3 or output.shape[0] != 1:
        raise _shape_error(name, output, "(1, 4 + classes, anchors)")
    channels = min(output.shape[1:])
    if channels < 5 or person_class >= channels - 4:
        raise _shape_error(name, output, f"(1, 4 + classes, anchors) with class {person_class}")
    rows = _rows(output, channels, name, "")
    scores = rows[:, 4 + person_class]
    rows, scores = rows[scores >= score_threshold], scores[scores >= score_threshold]
    boxes = _xyxy(rows[:, :4])
    keep = nms(boxes, scores, iou_threshold, max_people)
    return Detections(boxes[keep], np.ascontiguousarray(scores[keep]))


def decode_nanodet(
    scores: Sequence[F32],
    regs: Sequence[F32],
    input_width: int,
    input_height: int,
    person_class: int,
    score_threshold: float,
    iou_threshold: float,
    max_people: int,
    names: Sequence[str] = (),
) -> Detections:
    """NanoDet's GFL head (one class-score and one box output per stride) → person boxes in input pixels.

    scores[i] (1, cells, classes): sigmoid class scores of level i; regs[i] (1, cells, 4 * bins): for each
    side (left, top, right, bottom) a distribution over 0..bins-1 strides, read as its expectation after a
    softmax; the cell (x, y) of a level of stride s has its centre at ((x + 0.5) s, (y + 0.5) s). The stride
    of each level follows from its number of cells."""
    if len(scores) != len(regs) or not scores:
        raise KeypointsError(f"nanodet needs one score and one box output per level, got {len(scores)} and {len(regs)}")
    label = list(names) or [f"output{i}" for i in range(2 * len(scores))]
    boxes_all, scores_all = [], []
    for level, (cls, reg) in enumerate(zip(scores, regs, strict=True)):
        cname, rname = label[level], label[len(scores) + level]
        if cls.ndim != 3 or cls.shape[0] != 1 or person_class >= cls.shape[2]:
            raise _shape_error(cname, cls, f"(1, cells, classes) with class {person_class}")
        if reg.ndim != 3 or reg.shape[:2] != cls.shape[:2] or reg.shape[2] % 4 or reg.shape[2] < 8:
            raise _shape_error(rname, reg, f"(1, {cls.shape[1]}, 4 * bins)")
        cells = cls.shape[1]
        stride = math.sqrt(input_width * input_height / cells)
        cols = round(input_width / stride)
        if cols * round(input_height / stride) != cells:
            raise _shape_error(cname, cls, f"a grid of the {input_width}x{input_height} input")
        check_finite(cname, cls)
        check_finite(rname, reg)
        person = cls[0, :, person_class]
        idx = np.flatnonzero(person >= score_threshold)
        if not idx.size:
            continue
        bins = reg.shape[2] // 4
        r = reg[0, idx].reshape(-1, 4, bins).astype(np.float64)
        e = np.exp(r - r.max(axis=2, keepdims=True))
        dist = (e / e.sum(axis=2, keepdims=True) * np.arange(bins)).sum(axis=2) * stride
        cx, cy = (idx % cols + 0.5) * stride, (idx // cols + 0.5) * stride
        boxes_all.append(np.column_stack([cx - dist[:, 0], cy - dist[:, 1], cx + dist[:, 2], cy + dist[:, 3]]))
        scores_all.append(person[idx])
    if not boxes_all:
        return Detections(np.zeros((0, 4), np.float32), np.zeros(0, np.float32))
    boxes = np.concatenate(boxes_all).astype(np.float32)
    found = np.concatenate(scores_all).astype(np.float32)
    keep = nms(boxes, found, iou_threshold, max_people)
    return Detections(np.ascontiguousarray(boxes[keep]), np.ascontiguousarray(found[keep]))


def decode_centernet(
    center: F32,
    scale: F32,
    offset: F32,
    input_width: int,
    input_height: int,
    score_threshold: float,
    max_people: int,
    names: Sequence[str] = ("center", "box_scale", "box_offset"),
) -> Detections:
    """CenterNet's box heads → person boxes in input pixels, the highest scores first.

    A person is a cell of the centre heatmap at or above the threshold that no neighbour of its 3x3
    window exceeds (CenterNet's peak extraction, in place of NMS). Its centre is (x + offset_x, y +
    offset_y) cells and its box height and width `scale` cells, one cell being input / heatmap pixels."""
    cname, sname, oname = names
    if center.ndim != 4 or center.shape[0] != 1 or center.shape[3] != 1:
        raise _shape_error(cname, center, "(1, h, w, 1)")
    grid = center.shape[1:3]
    for nm, arr in ((sname, scale), (oname, offset)):
        if arr.shape != (1, *grid, 2):
            raise _shape_error(nm, arr, f"(1, {grid[0]}, {grid[1]}, 2)")
    stride = input_width / grid[1]
    if abs(input_height / grid[0] - stride) > 1e-6:
        raise _shape_error(cname, center, f"a grid of the {input_width}x{input_height} input")
    for nm, arr in ((cname, center), (sname, scale), (oname, offset)):
        check_finite(nm, arr)
    heat = center[0, :, :, 0]
    padded = np.pad(heat, 1, constant_values=-np.inf)
    h, w = grid
    neighbours = np.max(
        [padded[dy : dy + h, dx : dx + w] for dy in range(3) for dx in range(3) if (dy, dx) != (1, 1)], axis=0
    )
    ys, xs = np.nonzero((heat >= score_threshold) & (heat >= neighbours))
    found = heat[ys, xs]
    order = np.argsort(-found, kind="stable")[:max_people]
    ys, xs, found = ys[order], xs[order], found[order]
    cy = (ys + offset[0, ys, xs, 0]) * stride
    cx = (xs + offset[0, ys, xs, 1]) * stride
    bh = np.maximum(scale[0, ys, xs, 0], 0.0) * stride
    bw = np.maximum(scale[0, ys, xs, 1], 0.0) * stride
    boxes = np.column_stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2]).astype(np.float32)
    return Detections(np.ascontiguousarray(boxes.reshape(-1, 4)), np.ascontiguousarray(found.astype(np.float32)))


def decode_boxes(
    dets: F32,
    labels: npt.NDArray[np.integer] | None,
    person_class: int,
    score_threshold: float,
    max_people: int,
    name: str = "dets",
) -> Detections:
    """(1, A, 5) boxes with scores (and (1, A) labels) of an end-to-end detector → person boxes."""
    if dets.ndim != 3 or dets.shape[0] != 1 or dets.shape[2] != 5:
        raise _shape_error(name, dets, "(1, N, 5): x1, y1, x2, y2, score")
    check_finite(name, dets)
    rows = dets[0].astype(np.float32)
    keep = rows[:, 4] >= score_threshold
    if labels is not None:
        if labels.shape != dets.shape[:2]:
            raise _shape_error("labels", labels.astype(np.float32), f"{list(dets.shape[:2])}")
        keep &= labels[0] == person_class
    rows = rows[keep]
    rows = rows[np.argsort(-rows[:, 4], kind="stable")[:max_people]]
    return Detections(np.ascontiguousarray(rows[:, :4]), np.ascontiguousarray(rows[:, 4]))
