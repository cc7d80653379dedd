"""The optical flow node: dense flow between consecutive images, pooled onto a grid for the ego-pose networks.

A frame that cannot be used (empty, an encoding it does not read, non-finite pixels, a non-finite flow) is
skipped, counted by reason and logged (the first time and every 100th), and reported on /node_status;
the node never raises out of its callback for bad input.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from physpose.flow import DEFAULT_FLOW, METHODS, FlowError, FlowSettings, GridFlow, flow_to_rgb
from physpose.interfaces import (
    InterfaceError,
    header,
    image_from_array,
    ns_from_time,
    time_from_ns,
)
from physpose.interfaces.messages import Image, OpticalFlow
from physpose.node import Node, NodeOptions, SkipCounter, param
from physpose.node.parameters import OFF
from physpose.qos import SENSOR_DATA

__all__ = ["OpticalFlowNode", "OpticalFlowParams"]


@dataclass
class OpticalFlowParams:
    method: str = param(DEFAULT_FLOW.method, "flow method", choices=METHODS)
    grid_width: int = param(DEFAULT_FLOW.grid_width, "columns of the published flow grid", low=1)
    grid_height: int = param(DEFAULT_FLOW.grid_height, "rows of the published flow grid", low=1)
    scale: float = param(
        DEFAULT_FLOW.scale,
        "resize factor applied to frames before the flow (0.5: half resolution, ~4x cheaper)",
        above=0.0,
        high=1.0,
    )
    publish_image: bool = param(False, "also publish a colour-coded flow image (rgb8) on optical_flow/image")
    image_max_flow: float = param(
        0.0, "flow (pixels) drawn at full brightness in the image", above=0.0, special={0.0: "scaled to each frame"}
    )
    max_gap_s: float = param(
        0.5, "start over instead of comparing frames further apart than this", above=0.0, special={0.0: OFF}
    )
    opencv_threads: int = param(0, "cv2.setNumThreads for the whole process", low=1, special={0: "OpenCV's default"})
    report_s: float = param(10.0, "seconds between log lines with rate and ms per frame", above=0.0, special={0.0: OFF})


class OpticalFlowNode(Node):
    """Dense optical flow of `image`, pooled onto a grid and published as physpose_msgs/OpticalFlow on
    `optical_flow` (and, with publish_image, drawn as rgb8 on `optical_flow/image`)."""

    Params = OpticalFlowParams
    params: OpticalFlowParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("optical_flow", options)
        p = self.params
        if p.opencv_threads > 0:
            cv2.setNumThreads(p.opencv_threads)
        # FlowError names the methods on a typo
        self.flow = GridFlow(FlowSettings(p.method, p.grid_width, p.grid_height, p.scale))
        self._flow_cls = OpticalFlow
        self._pub = self.create_publisher(self._flow_cls, "optical_flow", SENSOR_DATA)
        self._image_pub = self.create_publisher(Image, "optical_flow/image", SENSOR_DATA) if p.publish_image else None
        self.create_subscription(Image, "image", self._on_image, SENSOR_DATA)
        self._prev: tuple[npt.NDArray[np.uint8], int, tuple[int, int]] | None = None
        self.frames = 0
        self.published = 0
        self.restarts = 0
        self.skipped = SkipCounter(self)
        self.compute_s = 0.0  # time in flow + pooling, summed over published frames
        self.frame_s: deque[float] = deque(maxlen=10_000)  # the same per frame, the last ones
        self._window = (0, 0.0)
        if p.report_s > 0:
            self.create_timer(p.report_s, self._report)

    def _restart(self, why: str) -> None:
        self.restarts += 1
        self.get_logger().info("starting the flow over: %s", why)

    def _on_image(self, msg: Image) -> None:
        self.frames += 1
        start = time.perf_counter()
        try:
            current = self.flow.prepare(msg)
        except (InterfaceError, FlowError) as err:
            self.skipped.count("bad_image", err)
            return
        stamp = ns_from_time(msg.header.stamp)
        size = (int(msg.width), int(msg.height))
        prev, self._prev = self._prev, (current, stamp, size)
        if prev is None:
            return
        prev_frame, prev_stamp, prev_size = prev
        if prev_size != size:
            self._restart(f"image size changed from {prev_size[0]}x{prev_size[1]} to {size[0]}x{size[1]}")
            return
        if stamp <= prev_stamp:
            self._restart(f"stamp went from {prev_stamp} to {stamp} ns (a replay looped?)")
            return
        gap_s = (stamp - prev_stamp) / 1e9
        if self.params.max_gap_s > 0 and gap_s > self.params.max_gap_s:
            self._restart(f"{gap_s:.3f} s since the previous frame")
            return
        p = self.params
        try:
            grid, dense = self.flow.compute(prev_frame, current)
        except FlowError as err:
            self.skipped.count("bad_flow", err)
            return
        elapsed = time.perf_counter() - start
        self.compute_s += elapsed
        self.frame_s.append(elapsed)
        self._window = (self._window[0] + 1, self._window[1] + elapsed)
        self._pub.publish(
            self._flow_cls(
                header=header(stamp, msg.header.frame_id),
                previous_stamp=time_from_ns(prev_stamp),
                image_width=size[0],
                image_height=size[1],
                grid_width=grid.shape[1],
                grid_height=grid.shape[0],
                method=p.method,
                flow=grid.reshape(-1),
            )
        )
        self.published += 1
        if self._image_pub is not None:
            picture = flow_to_rgb(dense, p.image_max_flow)
            self._image_pub.publish(image_from_array(picture, "rgb8", stamp, msg.header.frame_id))

    def _report(self) -> None:
        count, seconds = self._window
        self._window = (0, 0.0)
        if count:
            self.get_logger().info(
                "%s: %.1f flows/s, %.2f ms per frame (%d frames, %d skipped)",
                self.params.method,
                count / self.params.report_s,
                1000 * seconds / count,
                self.frames,
                sum(self.skipped.values()),
            )
