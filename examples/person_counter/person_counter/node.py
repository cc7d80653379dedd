"""`person_counter`: the people seen in each frame of 2D keypoints, published as one number.

It subscribes to `keypoints` (physpose_msgs/msg/Keypoints2D: what the `keypoints` node detects, or what a
bag holds) and publishes on `people` (std_msgs/msg/UInt32) how many of the frame's people have at least
`min_keypoints` keypoints at or above `min_confidence`. It logs each change of the count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physpose.interfaces.messages import Keypoints2D
from physpose.node import Node, NodeOptions, param
from physpose.qos import SENSOR_DATA


@dataclass
class PersonCounterParams:
    min_confidence: float = param(0.3, "a keypoint counts when its confidence is at least this", low=0.0, high=1.0)
    min_keypoints: int = param(5, "a person counts when at least this many of their keypoints count", low=1)


def count_people(msg: Keypoints2D, min_confidence: float, min_keypoints: int) -> int:
    """The people of one Keypoints2D with enough confident keypoints."""
    n, names = int(msg.num_people), len(msg.keypoint_names)
    if n == 0 or names == 0:
        return 0
    confidence = np.asarray(msg.keypoints, dtype=np.float32).reshape(n, names, 3)[:, :, 2]
    return int(((confidence >= min_confidence).sum(axis=1) >= min_keypoints).sum())


class PersonCounter(Node):
    """Keypoints2D on `keypoints` in; the number of people on `people` out, one per frame."""

    Params = PersonCounterParams  # shown by `physpose run person_counter --pkg person_counter --help`
    params: PersonCounterParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("person_counter", options)
        self.last: int | None = None
        self.pub = self.create_publisher("std_msgs/msg/UInt32", "people")
        self.create_subscription(Keypoints2D, "keypoints", self.on_keypoints, SENSOR_DATA)  # a typed callback

    def on_keypoints(self, msg: Keypoints2D) -> None:
        count = count_people(msg, self.params.min_confidence, self.params.min_keypoints)
        self.pub.publish(self.msg("std_msgs/msg/UInt32")(data=count))
        if count != self.last:
            self.get_logger().info("people: %d", count)
            self.last = count
