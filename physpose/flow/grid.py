"""Dense flow averaged onto a coarse regular grid: what `physpose_msgs/OpticalFlow` carries.

Cell (i, j) averages rows [floor(i*H/gh), floor((i+1)*H/gh)) and the matching columns, as the message
definition says. When the grid divides the image, cv2.resize's INTER_AREA computes exactly those means
(0.2 ms at 640x480); otherwise it would blend the pixels on cell edges, so `np.add.reduceat` sums over the
exact edges instead (about 1 ms).
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from physpose.flow.errors import FlowError

__all__ = ["cell_edges", "pool_flow"]


def cell_edges(size: int, cells: int) -> npt.NDArray[np.intp]:
    """The first pixel of each of `cells` cells along an axis of `size` pixels."""
    return (np.arange(cells, dtype=np.intp) * size) // cells


def pool_flow(flow: npt.NDArray[np.float32], grid_width: int, grid_height: int) -> npt.NDArray[np.float32]:
    """The (grid_height, grid_width, 2) cell means of an (H, W, 2) flow; non-finite vectors raise FlowError."""
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise FlowError(f"a flow field is (H, W, 2), not {flow.shape}")
    h, w = flow.shape[:2]
    if not (1 <= grid_width <= w and 1 <= grid_height <= h):
        raise FlowError(f"a {grid_width}x{grid_height} grid does not fit a {w}x{h} flow field")
    means: npt.NDArray[np.float32]
    if h % grid_height == 0 and w % grid_width == 0:
        means = np.asarray(
            cv2.resize(np.asarray(flow, np.float32), (grid_width, grid_height), interpolation=cv2.INTER_AREA),
            dtype=np.float32,
        ).reshape(grid_height, grid_width, 2)
    else:
        rows, cols = cell_edges(h, grid_height), cell_edges(w, grid_width)
        sums = np.add.reduceat(np.add.reduceat(flow, rows, axis=0, dtype=np.float64), cols, axis=1)
        heights = np.diff(np.append(rows, h)).astype(np.int64)
        widths = np.diff(np.append(cols, w)).astype(np.int64)
        counts = heights[:, None] * widths[None, :]
        means = (sums / counts[..., None]).astype(np.float32)
    if not np.isfinite(means).all():  # NaN and inf propagate into the means: one cheap check for the field
        bad = int(np.count_nonzero(~np.isfinite(flow).all(axis=2)))
        raise FlowError(f"flow field has {bad} non-finite vectors of {h * w}")
    return means
