"""The toy graph (`make demo-bus`): a synthetic camera, a transform, and a listener that reports rates and latency.

It checks the runtime (bus, timers, launch) without any model; the main job is the mission
(launch/physpose.launch.yaml). A user's own node lives in a package of its own: see examples/.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physpose.interfaces import array_from_image, image_from_array, ns_from_time
from physpose.interfaces.messages import Image
from physpose.node import Node, NodeOptions, param
from physpose.qos import DEFAULT, SENSOR_DATA


@dataclass
class TalkerParams:
    rate_hz: float = param(30.0, "frames published per second", above=0.0)
    width: int = param(320, "image width in pixels", low=1)
    height: int = param(240, "image height in pixels", low=1)
    frame_id: str = param("camera", "frame_id of the images")
    best_effort: bool = param(False, "publish best effort instead of reliable")


class Talker(Node):
    """Publishes a moving rgb8 test pattern on `image`."""

    Params = TalkerParams
    params: TalkerParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("talker", options)
        p = self.params
        self._pub = self.create_publisher(Image, "image", SENSOR_DATA if p.best_effort else DEFAULT)
        self._pattern = np.add.outer(np.arange(p.height), np.arange(p.width)).astype(np.uint8)
        self._count = 0
        self.create_timer(1.0 / p.rate_hz, self._tick)

    def _tick(self) -> None:
        shifted = np.roll(self._pattern, self._count, axis=1)
        frame = np.stack([shifted, shifted[::-1], np.full_like(shifted, self._count % 256)], axis=-1)
        self._pub.publish(image_from_array(frame, "rgb8", self.now_ns(), self.params.frame_id))
        self._count += 1


@dataclass
class RelayParams:
    scale: int = param(2, "downsampling factor applied to each image", low=1)


class Relay(Node):
    """Turns `image` into a downsampled grey `image_small` (a stand-in for a feature extractor)."""

    Params = RelayParams
    params: RelayParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("relay", options)
        self._pub = self.create_publisher(Image, "image_small", SENSOR_DATA)
        self.create_subscription(Image, "image", self._on_image, SENSOR_DATA)

    def _on_image(self, msg: Image) -> None:
        s = self.params.scale
        rgb = array_from_image(msg)
        grey = rgb[::s, ::s].mean(axis=-1).astype(np.uint8) if rgb.ndim == 3 else rgb[::s, ::s]
        self._pub.publish(image_from_array(grey, "mono8", ns_from_time(msg.header.stamp), msg.header.frame_id))


@dataclass
class ListenerParams:
    topic: str = param("image_small", "topic to listen to (sensor_msgs/Image)")
    report_s: float = param(1.0, "seconds between reports", above=0.0)


class Listener(Node):
    """Logs the rate and the stamp-to-arrival latency of an image stream."""

    Params = ListenerParams
    params: ListenerParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("listener", options)
        self.create_subscription(Image, self.params.topic, self._on_image, SENSOR_DATA)
        self.create_timer(self.params.report_s, self._report)
        self.received = 0
        self._window: list[int] = []

    def _on_image(self, msg: Image) -> None:
        self.received += 1
        self._window.append(self.now_ns() - ns_from_time(msg.header.stamp))

    def _report(self) -> None:
        latencies = np.array(self._window, dtype=float) / 1e6
        self._window.clear()
        if latencies.size == 0:
            self.get_logger().info("no messages on %s", self.resolve_topic(self.params.topic))
            return
        self.get_logger().info(
            "%s: %.1f Hz, latency p50 %.2f ms, max %.2f ms (%d received)",
            self.resolve_topic(self.params.topic),
            latencies.size / self.params.report_s,
            float(np.median(latencies)),
            float(latencies.max()),
            self.received,
        )
