"""From an image to a model's input tensor: letterbox or person crop, channel order, normalization, layout.

Both a letterbox of the whole image and a crop around a person are one `CropTransform`,
input = scale * source + offset (pixel centres at integer coordinates), so decoders work in input
pixels and `to_source` maps their results back, whichever way the input was made.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import cv2
import numpy as np
import numpy.typing as npt

from physpose.keypoints.card import InputSpec
from physpose.keypoints.errors import KeypointsError

__all__ = ["CropTransform", "Warp", "crop_for_box", "letterbox", "make_input"]


class Warp(Protocol):
    """Anything that maps source pixels to input pixels by a 2x3 affine matrix (a CropTransform, or
    BlazePose's rotated regions)."""

    def matrix(self) -> npt.NDArray[np.float64]: ...


@dataclass(frozen=True)
class CropTransform:
    """input = scale * source + (offset_x, offset_y)."""

    scale: float
    offset_x: float
    offset_y: float

    def matrix(self) -> npt.NDArray[np.float64]:
        return np.array([[self.scale, 0.0, self.offset_x], [0.0, self.scale, self.offset_y]])

    def to_source(self, points: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """(..., 2) input pixel coordinates → source image pixel coordinates."""
        offset = np.array([self.offset_x, self.offset_y], np.float32)
        return ((points - offset) / np.float32(self.scale)).astype(np.float32)

    def box_to_source(self, boxes: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
        """(N, 4) boxes (u_min, v_min, u_max, v_max) in input pixels → source pixels."""
        return self.to_source(boxes.reshape(-1, 2, 2)).reshape(-1, 4)


def crop_for_box(
    box: Sequence[float] | npt.NDArray[np.floating], width: int, height: int, padding: float = 1.0
) -> CropTransform:
    """The transform that centres `box` (u_min, v_min, u_max, v_max), enlarged by `padding` and widened
    or heightened to the input's aspect, in a `width` x `height` input."""
    u0, v0, u1, v1 = (float(x) for x in box)
    bw, bh = max(u1 - u0, 1.0) * padding, max(v1 - v0, 1.0) * padding
    if bw * height > bh * width:
        bh = bw * height / width
    else:
        bw = bh * width / height
    scale = width / bw
    cu, cv = (u0 + u1) / 2, (v0 + v1) / 2
    return CropTransform(scale, (width - 1) / 2 - cu * scale, (height - 1) / 2 - cv * scale)


def letterbox(image_width: int, image_height: int, width: int, height: int) -> CropTransform:
    """The whole image scaled to fit the input, keeping its aspect and centred (pad_value around it)."""
    return crop_for_box((-0.5, -0.5, image_width - 0.5, image_height - 0.5), width, height)


def make_input(image: npt.NDArray[np.uint8], transforms: Sequence[Warp], spec: InputSpec) -> npt.NDArray[Any]:
    """The (N, ...) input tensor of one crop per transform of an (H, W, 3) RGB image."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise KeypointsError(f"images must be (H, W, 3) uint8 RGB, not {image.dtype} of shape {image.shape}")
    if not transforms:
        raise KeypointsError("no crops to make an input of")
    pad = (spec.pad_value,) * 3
    crops = np.empty((len(transforms), spec.height, spec.width, 3), np.uint8)
    for i, t in enumerate(transforms):
        cv2.warpAffine(
            image,
            t.matrix(),
            (spec.width, spec.height),
            dst=crops[i],
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=pad,
        )
    if spec.channels == "BGR":
        crops = crops[..., ::-1]
    layout: npt.NDArray[np.uint8] = crops.transpose(0, 3, 1, 2) if spec.layout == "NCHW" else crops
    if spec.dtype == "uint8":
        return np.ascontiguousarray(layout)
    # transposing the bytes first and normalizing into one preallocated array is ~6x faster than
    # converting to float, normalizing with temporaries and then transposing four times as many bytes
    shape = (1, 3, 1, 1) if spec.layout == "NCHW" else (1, 1, 1, 3)
    mean = np.array(spec.mean, np.float32).reshape(shape)
    inv_std = (np.float32(1.0) / np.array(spec.std, np.float32)).reshape(shape)
    tensor = np.empty(layout.shape, np.float32)
    np.subtract(np.ascontiguousarray(layout), mean, out=tensor, dtype=np.float32)
    np.multiply(tensor, inv_std, out=tensor)
    return tensor
