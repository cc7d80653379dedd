"""What a person looks like, for keeping their id: a colour histogram of the middle of their box.

The torso and thighs (the box's rows 15-65 %, its middle 60 % of columns) in HSV: hue x saturation in 8 x 4
bins for the coloured pixels, 4 brightness bins for the grey and dark ones (saturation or value low), the
whole L2-normalised, so that two boxes compare by a dot product (cosine similarity, 1 for the same
colours). Cheap (well under a millisecond a person at 640x480) and blind to pose; it tells a red coat from a
dark one at a crossing, not two dark coats apart.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

__all__ = ["FEATURE_SIZE", "colour_features"]

F32 = npt.NDArray[np.float32]
_HUE, _SAT, _GREY = 8, 4, 4
FEATURE_SIZE = _HUE * _SAT + _GREY


def colour_features(image: npt.NDArray[np.uint8], boxes: npt.NDArray[np.floating]) -> F32:
    """(N, FEATURE_SIZE) unit vectors for the RGB image's person boxes (N, 4) u0, v0, u1, v1 in pixels;
    a box with no pixels inside the image gets zeros (similar to nothing)."""
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    out = np.zeros((len(boxes), FEATURE_SIZE), np.float32)
    h, w = image.shape[:2]
    for k, (u0, v0, u1, v1) in enumerate(boxes):
        bw, bh = u1 - u0, v1 - v0
        x0, x1 = int(max(u0 + 0.2 * bw, 0)), int(min(u1 - 0.2 * bw, w))
        y0, y1 = int(max(v0 + 0.15 * bh, 0)), int(min(v0 + 0.65 * bh, h))
        if x1 - x0 < 2 or y1 - y0 < 2:
            continue
        hsv = cv2.cvtColor(np.ascontiguousarray(image[y0:y1, x0:x1]), cv2.COLOR_RGB2HSV).reshape(-1, 3)
        hue, sat, val = hsv[:, 0].astype(np.int32), hsv[:, 1].astype(np.int32), hsv[:, 2].astype(np.int32)
        coloured = (sat >= 50) & (val >= 50)
        bins = np.where(
            coloured,
            (hue * _HUE // 180) * _SAT + np.minimum((sat - 50) * _SAT // 206, _SAT - 1),
            _HUE * _SAT + np.minimum(val * _GREY // 256, _GREY - 1),
        )
        hist = np.bincount(bins, minlength=FEATURE_SIZE).astype(np.float32)
        norm = float(np.linalg.norm(hist))
        if norm > 0:
            out[k] = hist / norm
    return out
