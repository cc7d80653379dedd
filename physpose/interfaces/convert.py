"""Conversions between messages and Python values: stamps as int nanoseconds, images as arrays."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from physpose.interfaces.typestore import InterfaceError, msg_class

__all__ = ["array_from_image", "header", "human_pose", "image_from_array", "ns_from_time", "time_from_ns"]

# encoding -> (dtype, channels)
_ENCODINGS: dict[str, tuple[str, int]] = {
    "rgb8": ("u1", 3),
    "bgr8": ("u1", 3),
    "rgba8": ("u1", 4),
    "bgra8": ("u1", 4),
    "mono8": ("u1", 1),
    "mono16": ("<u2", 1),
    "16UC1": ("<u2", 1),
    "32FC1": ("<f4", 1),
    "32FC2": ("<f4", 2),
}


def time_from_ns(ns: int) -> Any:
    """builtin_interfaces/Time from integer nanoseconds."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return msg_class("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


def ns_from_time(stamp: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def header(stamp_ns: int, frame_id: str = "") -> Any:
    """std_msgs/Header."""
    return msg_class("std_msgs/msg/Header")(stamp=time_from_ns(stamp_ns), frame_id=frame_id)


def image_from_array(array: npt.NDArray[Any], encoding: str, stamp_ns: int, frame_id: str = "") -> Any:
    """sensor_msgs/Image whose data is a flat view of `array` (no copy when it is contiguous)."""
    if encoding not in _ENCODINGS:
        raise InterfaceError(f"unsupported image encoding {encoding!r}")
    dtype, channels = _ENCODINGS[encoding]
    if array.ndim not in (2, 3) or (array.shape[2] if array.ndim == 3 else 1) != channels:
        raise InterfaceError(f"array of shape {array.shape} does not fit encoding {encoding}")
    array = np.ascontiguousarray(array, dtype=np.dtype(dtype))
    height, width = array.shape[:2]
    return msg_class("sensor_msgs/msg/Image")(
        header=header(stamp_ns, frame_id),
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=0,
        step=width * channels * array.itemsize,
        data=array.reshape(-1).view(np.uint8),
    )


def array_from_image(image: Any) -> npt.NDArray[Any]:
    """A (height, width[, channels]) view of a sensor_msgs/Image's data; checks sizes and encoding."""
    if image.encoding not in _ENCODINGS:
        raise InterfaceError(f"unsupported image encoding {image.encoding!r}")
    dtype, channels = _ENCODINGS[image.encoding]
    itemsize = np.dtype(dtype).itemsize
    row = image.width * channels * itemsize
    if image.height == 0 or image.width == 0:
        raise InterfaceError(f"empty image ({image.width}x{image.height})")
    if image.step < row or len(image.data) < image.step * image.height:
        raise InterfaceError(
            f"image data of {len(image.data)} bytes is too short for {image.width}x{image.height} "
            f"{image.encoding} with step {image.step}"
        )
    data = np.asarray(image.data, dtype=np.uint8)[: image.step * image.height]
    rows = data.reshape(image.height, image.step)[:, :row]
    out = rows.view(np.dtype(dtype).newbyteorder(">" if image.is_bigendian else "<"))
    shape = (image.height, image.width) if channels == 1 else (image.height, image.width, channels)
    return out.reshape(shape)


def human_pose(
    stamp_ns: int,
    frame_id: str,
    joint_names: list[str],
    qpos: npt.NDArray[np.float64],
    qvel: npt.NDArray[np.float64],
    body_names: list[str],
    body_positions: npt.NDArray[np.float64],
    *,
    value: float = 0.0,
    fail_safe: bool = False,
    resets: int = 0,
    residual: npt.NDArray[np.float64] | None = None,
    failing: bool = False,
) -> Any:
    """physpose_msgs/HumanPose of a humanoid state (qpos in MuJoCo's layout: root xyz, root w-x-y-z, hinges).

    root_pose is read from qpos; residual is the heading-frame force (N) and torque (N m) of the step.
    """
    q = np.asarray(qpos, dtype=np.float64)
    w = np.zeros(6) if residual is None else np.asarray(residual, dtype=np.float64)
    vec = msg_class("geometry_msgs/msg/Vector3")
    return msg_class("physpose_msgs/msg/HumanPose")(
        header=header(stamp_ns, frame_id),
        joint_names=list(joint_names),
        qpos=np.array(q, dtype=np.float64),
        qvel=np.array(qvel, dtype=np.float64),
        body_names=list(body_names),
        body_positions=np.array(body_positions, dtype=np.float64).reshape(-1),
        root_pose=msg_class("geometry_msgs/msg/Pose")(
            position=msg_class("geometry_msgs/msg/Point")(x=float(q[0]), y=float(q[1]), z=float(q[2])),
            orientation=msg_class("geometry_msgs/msg/Quaternion")(
                x=float(q[4]), y=float(q[5]), z=float(q[6]), w=float(q[3])
            ),
        ),
        value=float(value),
        fail_safe=bool(fail_safe),
        resets=int(resets),
        residual=msg_class("geometry_msgs/msg/Wrench")(
            force=vec(x=float(w[0]), y=float(w[1]), z=float(w[2])),
            torque=vec(x=float(w[3]), y=float(w[4]), z=float(w[5])),
        ),
        failing=bool(failing),
    )
