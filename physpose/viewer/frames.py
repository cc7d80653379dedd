"""Placing the viewers' frames: a tf2_msgs/TFMessage of fixed transforms (what the Foxglove bridge publishes
on /tf_static, and what the Rerun view reads), from "parent child x y z yaw_deg" lines."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from physpose.interfaces.convert import header
from physpose.interfaces.messages import Quaternion, TFMessage, Transform, TransformStamped, Vector3

__all__ = ["parse_transform", "static_transforms"]


def parse_transform(line: str) -> tuple[str, str, float, float, float, float]:
    """'parent child x y z yaw_deg' (metres, degrees about z) as its parts; ValueError says what is wrong."""
    parts = line.split()
    if len(parts) != 6:
        raise ValueError(f"transform {line!r}: give 'parent child x y z yaw_deg'")
    try:
        x, y, z, yaw = (float(v) for v in parts[2:])
    except ValueError as err:
        raise ValueError(f"transform {line!r}: x y z yaw_deg must be numbers") from err
    if not all(math.isfinite(v) for v in (x, y, z, yaw)) or parts[0] == parts[1]:
        raise ValueError(f"transform {line!r}: finite numbers, and a child other than its parent")
    return parts[0], parts[1], x, y, z, yaw


def static_transforms(stamp_ns: int, lines: Iterable[str]) -> Any:
    """A TFMessage of the transforms parent -> child of `lines` ('parent child x y z yaw_deg')."""
    vec, quat = Vector3, Quaternion
    out = []
    for line in lines:
        parent, child, x, y, z, yaw = parse_transform(line)
        half = math.radians(yaw) / 2
        out.append(
            TransformStamped(
                header=header(stamp_ns, parent),
                child_frame_id=child,
                transform=Transform(
                    translation=vec(x=x, y=y, z=z), rotation=quat(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))
                ),
            )
        )
    return TFMessage(transforms=out)
