"""Images as the flow code reads them, and the pooled flow of consecutive frames as the optical_flow
node computes it: one definition for the node and for training data (physpose.sim), so a model trained
on generated flow sees what the node will publish.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from physpose.flow.errors import FlowError
from physpose.flow.grid import pool_flow
from physpose.flow.methods import FlowEstimator
from physpose.interfaces import ENCODINGS as IMAGE_ENCODINGS
from physpose.interfaces import to_cv
from physpose.interfaces.messages import Image

__all__ = ["DEFAULT_FLOW", "ENCODINGS", "FlowSettings", "GridFlow", "frame_for_flow"]

# the encodings the flow reads: pictures (colour or grey), not data such as flow fields
ENCODINGS = tuple(sorted(name for name, enc in IMAGE_ENCODINGS.items() if enc.order))


@dataclass(frozen=True)
class FlowSettings:
    """The flow a model is trained on and a node publishes: method, grid and pre-resize factor."""

    method: str = "dis_fast"
    grid_width: int = 32
    grid_height: int = 24
    scale: float = 1.0


DEFAULT_FLOW = FlowSettings()


def frame_for_flow(msg: Image, colour: bool) -> npt.NDArray[np.uint8]:
    """An 8-bit grey (or BGR when `colour`) frame from a sensor_msgs/Image, or FlowError/InterfaceError.

    mono16/16UC1 keep their high byte; 32FC1 is read as intensity in [0, 1] and must be finite
    (physpose.interfaces.to_cv).
    """
    if msg.encoding in IMAGE_ENCODINGS and msg.encoding not in ENCODINGS:
        reads = ", ".join(ENCODINGS)
        raise FlowError(f"encoding {msg.encoding!r} is not an image the flow node reads (it reads {reads})")
    return to_cv(msg, "bgr8" if colour else "mono8")


class GridFlow:
    """Dense flow between prepared frames, pooled onto the settings' grid (capped at the flow's size)."""

    def __init__(self, settings: FlowSettings = DEFAULT_FLOW) -> None:
        if settings.grid_width < 1 or settings.grid_height < 1:
            raise FlowError(f"grid must be at least 1x1 (got {settings.grid_width}x{settings.grid_height})")
        self.settings = settings
        self.estimator = FlowEstimator(settings.method, settings.scale)

    def prepare(self, msg: Image) -> npt.NDArray[np.uint8]:
        """A sensor_msgs/Image as the estimator's input frame."""
        return self.estimator.prepare(frame_for_flow(msg, self.estimator.method.colour))

    def compute(
        self, prev: npt.NDArray[np.uint8], curr: npt.NDArray[np.uint8]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """(grid (gh, gw, 2), dense flow) from `prev` to `curr`; FlowError for non-finite flow."""
        dense = self.estimator.compute(prev, curr)
        s = self.settings
        grid = pool_flow(dense, min(s.grid_width, dense.shape[1]), min(s.grid_height, dense.shape[0]))
        return grid, dense
