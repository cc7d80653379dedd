"""The optical flow node in-process: published grids under known motion, and bad input counted, never raised."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import pytest
from physpose.nodes.optical_flow import OpticalFlowNode

from physpose.flow import pool_flow
from physpose.flow.synthetic import affine_motion, texture, true_flow, warp
from physpose.interfaces import array_from_image, image_from_array, msg_class, ns_from_time
from physpose.node import Context, NodeOptions, ParameterError
from physpose.testing import NodeRig

H, W = 240, 320
MS = 1_000_000


FLOW, FLOW_IMAGE = "/optical_flow", "/optical_flow/image"
OUTPUTS = {FLOW: "physpose_msgs/msg/OpticalFlow", FLOW_IMAGE: "sensor_msgs/msg/Image"}


def flow_rig(context: Context, **params: Any) -> NodeRig:
    """A flow node (no periodic report unless asked), a publisher feeding it and lists of what it publishes."""
    overrides = {"report_s": 0.0, **params}
    return NodeRig.of(OpticalFlowNode, context, {"/image": "sensor_msgs/msg/Image"}, OUTPUTS, **overrides)


def test_translation_arrives_as_a_grid_in_full_resolution_pixels(context: Context) -> None:
    rig = flow_rig(context, grid_width=16, grid_height=12, publish_image=True)
    first = texture(H, W, seed=3)
    matrix = affine_motion((4.0, -2.5))
    second = warp(first, matrix)
    rgb = [np.stack([f, f, f], axis=-1) for f in (first, second)]
    rig.send(image_from_array(rgb[0], "rgb8", 1_000 * MS, "cam"))
    assert rig.received[FLOW] == []  # one frame is no flow yet
    rig.send(image_from_array(rgb[1], "rgb8", 1_033 * MS, "cam"))
    (flow,) = rig.received[FLOW]
    assert (flow.grid_width, flow.grid_height, flow.image_width, flow.image_height) == (16, 12, W, H)
    assert flow.method == "dis_fast" and flow.header.frame_id == "cam"
    assert ns_from_time(flow.header.stamp) == 1_033 * MS and ns_from_time(flow.previous_stamp) == 1_000 * MS
    grid = np.asarray(flow.flow).reshape(12, 16, 2)
    truth = pool_flow(true_flow(matrix, H, W), 16, 12)
    assert np.abs(grid[1:-1, 1:-1] - truth[1:-1, 1:-1]).max() < 0.3
    (image,) = rig.received[FLOW_IMAGE]
    assert image.encoding == "rgb8" and array_from_image(image).shape == (H, W, 3)
    assert rig.node.skipped == {}


def test_half_scale_and_mono_input(context: Context) -> None:
    rig = flow_rig(context, grid_width=8, grid_height=6, scale=0.5, method="dis_medium")
    first = texture(H, W, seed=4)
    matrix = affine_motion(rotation_deg=1.5, centre=(W / 2, H / 2))
    rig.send(image_from_array(first, "mono8", 10 * MS))
    rig.send(image_from_array(warp(first, matrix), "mono8", 43 * MS))
    grid = np.asarray(rig.received[FLOW][0].flow).reshape(6, 8, 2)
    truth = pool_flow(true_flow(matrix, H, W), 8, 6)
    assert np.abs(grid[1:-1, 1:-1] - truth[1:-1, 1:-1]).max() < 0.3
    assert (rig.received[FLOW][0].image_width, rig.received[FLOW][0].image_height) == (W, H)


def test_stamps_going_back_a_size_change_or_a_gap_start_over(context: Context) -> None:
    rig = flow_rig(context, max_gap_s=0.2)
    frame = texture(H, W)
    rig.send(image_from_array(frame, "mono8", 1_000 * MS))
    rig.send(image_from_array(frame, "mono8", 900 * MS))  # looped replay
    rig.send(image_from_array(frame[:, :200], "mono8", 950 * MS))  # other size
    rig.send(image_from_array(frame[:, :200], "mono8", 1_500 * MS))  # 0.55 s gap
    assert rig.received[FLOW] == [] and rig.node.restarts == 3
    rig.send(image_from_array(frame[:, :200], "mono8", 1_533 * MS))
    assert len(rig.received[FLOW]) == 1 and np.abs(np.asarray(rig.received[FLOW][0].flow)).max() < 0.05


def bad_images() -> dict[str, tuple[Any, str]]:
    Image = msg_class("sensor_msgs/msg/Image")
    good = image_from_array(texture(H, W), "mono8", 0)
    nan_frame = np.full((H, W), 0.5, np.float32)
    nan_frame[10:20, 10:20] = np.nan
    return {
        "empty": (
            Image(
                header=good.header,
                height=0,
                width=0,
                encoding="mono8",
                is_bigendian=0,
                step=0,
                data=np.zeros(0, np.uint8),
            ),
            "empty image",
        ),
        "truncated": (
            Image(
                header=good.header,
                height=H,
                width=W,
                encoding="mono8",
                is_bigendian=0,
                step=W,
                data=np.zeros(100, np.uint8),
            ),
            "too short",
        ),
        "unknown encoding": (
            Image(
                header=good.header,
                height=H,
                width=W,
                encoding="yuv422",
                is_bigendian=0,
                step=2 * W,
                data=np.zeros(2 * W * H, np.uint8),
            ),
            "unsupported image encoding",
        ),
        "two-channel float": (image_from_array(np.zeros((H, W, 2), np.float32), "32FC2", 0), "not an image"),
        "NaN frame": (image_from_array(nan_frame, "32FC1", 0), "100 non-finite pixels"),
    }


@pytest.mark.parametrize("case", list(bad_images()))
def test_bad_frames_are_counted_logged_and_reported(
    context: Context, case: str, caplog: pytest.LogCaptureFixture
) -> None:
    rig = flow_rig(context)
    msg, message = bad_images()[case]
    frame = texture(H, W)
    with caplog.at_level(logging.WARNING):
        rig.send(image_from_array(frame, "mono8", 1 * MS))
        for _ in range(3):
            rig.send(msg)
        rig.send(image_from_array(frame, "mono8", 40 * MS))
    assert rig.node.skipped == {"bad_image": 3} and rig.node.callback_errors == 0
    assert len(rig.received[FLOW]) == 1  # the good frames on either side still make a flow
    assert caplog.text.count("skipped frame (bad_image") == 1 and message in caplog.text
    assert rig.statuses[-1].level == 1 and message in rig.statuses[-1].message


def test_finite_float_frames_are_read_as_intensity(context: Context) -> None:
    rig = flow_rig(context)
    first = texture(H, W, seed=5)
    second = warp(first, affine_motion((2.0, 0.0)))
    rig.send(image_from_array(first.astype(np.float32) / 255, "32FC1", 1 * MS))
    rig.send(image_from_array(second.astype(np.float32) / 255, "32FC1", 34 * MS))
    assert np.asarray(rig.received[FLOW][0].flow).reshape(-1, 2)[:, 0].mean() == pytest.approx(2.0, abs=0.2)


class NanFlow:
    """Stands in for an OpenCV method that returns NaN (none does on 8-bit frames) to test the node's guard."""

    def __init__(self, real: Any) -> None:
        self.method = real.method
        self.prepare = real.prepare

    def compute(self, prev: np.ndarray, curr: np.ndarray) -> np.ndarray:
        flow = np.zeros((*curr.shape[:2], 2), np.float32)
        flow[5, 5] = np.nan
        return flow


def test_a_non_finite_flow_is_skipped_not_published(context: Context) -> None:
    rig = flow_rig(context)
    rig.node.flow.estimator = NanFlow(rig.node.flow.estimator)  # type: ignore[assignment]
    frame = texture(H, W)
    rig.send(image_from_array(frame, "mono8", 1 * MS))
    rig.send(image_from_array(frame, "mono8", 34 * MS))
    assert rig.received[FLOW] == [] and rig.node.skipped == {"bad_flow": 1}
    assert "1 non-finite vectors" in rig.statuses[-1].message


def test_bad_parameters_are_one_clear_error(context: Context) -> None:
    with pytest.raises(ParameterError, match=r"parameter method must be one of .*, got 'farnback'"):
        OpticalFlowNode(NodeOptions(context=context, parameter_overrides={"method": "farnback"}))
    with pytest.raises(ParameterError, match=r"parameter grid_width must be within \[1, inf\), got 0"):
        OpticalFlowNode(NodeOptions(context=context, parameter_overrides={"grid_width": 0}))
