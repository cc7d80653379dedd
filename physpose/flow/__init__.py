"""Dense optical flow (OpenCV DIS, Farneback, cv2.optflow) pooled onto a grid.

`FlowEstimator(method, scale)` computes dense flow between prepared frames; `pool_flow` averages it onto
the grid `physpose_msgs/OpticalFlow` carries; `GridFlow(FlowSettings)` is the optical_flow node's whole
computation, shared with the training data of physpose.sim; `flow_to_rgb` draws a field;
`physpose.flow.synthetic` makes frames under known motion to measure a method's end-point error.
"""

from physpose.flow.colour import flow_to_rgb
from physpose.flow.errors import FlowError
from physpose.flow.frames import DEFAULT_FLOW, ENCODINGS, FlowSettings, GridFlow, frame_for_flow
from physpose.flow.grid import cell_edges, pool_flow
from physpose.flow.methods import METHODS, FlowEstimator, FlowMethod

__all__ = [
    "DEFAULT_FLOW",
    "ENCODINGS",
    "METHODS",
    "FlowError",
    "FlowEstimator",
    "FlowMethod",
    "FlowSettings",
    "GridFlow",
    "cell_edges",
    "flow_to_rgb",
    "frame_for_flow",
    "pool_flow",
]
