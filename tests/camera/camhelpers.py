"""Helpers of the camera tests: a demo video made with cv2.VideoWriter, a node that collects messages,
and an executor spinning on a thread (conditions are waited for with physpose.testing.wait_for)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from physpose.node import Context, Node, NodeOptions
from physpose.node import Spinner as Spinner  # re-exported for the camera tests
from physpose.qos import SENSOR_DATA

WIDTH, HEIGHT, FPS = 640, 480, 30.0


def frame_pattern(index: int, width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """A BGR frame whose top-left 64x64 block has grey level 20 + 5*index (index < 47; readable after JPEG), and a red
    band on the left and a blue band on the right (to check channel order)."""
    frame = np.full((height, width, 3), 60, np.uint8)
    frame[:64, :64] = 20 + 5 * index
    frame[100:200, :80] = (0, 0, 255)  # BGR red
    frame[100:200, -80:] = (255, 0, 0)  # BGR blue
    cv2.putText(frame, f"{index}", (200, 300), cv2.FONT_HERSHEY_SIMPLEX, 4, (255, 255, 255), 6)
    return frame


def frame_index(image: np.ndarray) -> int:
    """The index `frame_pattern` drew, from any encoding (mono8, bgr8, rgb8)."""
    h, w = image.shape[:2]
    block = image[h * 8 // 480 : h * 56 // 480, w * 8 // 640 : w * 56 // 640]  # inside the block at any size
    return round((float(block.mean()) - 20) / 5)


def write_video(path: Path, frames: int, fps: float = FPS, size: tuple[int, int] = (WIDTH, HEIGHT)) -> Path:
    """An MJPG .avi (the codec the headless OpenCV wheel writes) of `frame_pattern` frames."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), fps, size)
    assert writer.isOpened(), "cv2.VideoWriter cannot write MJPG .avi here"
    for i in range(frames):
        writer.write(frame_pattern(i, *size))
    writer.release()
    return path


class Collector(Node):
    """Subscribes to topics and keeps every message with its arrival time."""

    def __init__(self, context: Context, topics: dict[str, str], name: str = "collector") -> None:
        super().__init__(name, NodeOptions(context=context))
        self.messages: dict[str, list[Any]] = {topic: [] for topic in topics}
        self.arrivals: dict[str, list[int]] = {topic: [] for topic in topics}
        self._lock = threading.Lock()
        for topic, msg_type in topics.items():
            self.create_subscription(msg_type, topic, self._keeper(topic), SENSOR_DATA.with_depth(200))

    def _keeper(self, topic: str) -> Callable[[Any], None]:
        def keep(msg: Any) -> None:
            with self._lock:
                self.messages[topic].append(msg)
                self.arrivals[topic].append(time.time_ns())

        return keep

    def count(self, topic: str) -> int:
        with self._lock:
            return len(self.messages[topic])
