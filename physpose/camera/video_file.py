"""A video file read frame by frame as RGB (OpenCV), for the offline tools: the evaluations on real footage
and the ground-plane calibration from people. The live camera node reads files through OpenCVSource."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np
import numpy.typing as npt

from physpose.camera.errors import CameraError

__all__ = ["VideoFile"]


class VideoFile:
    """`width`, `height`, `fps` (0.0 when the file does not say) and `frame_count` (0 likewise) of the file;
    `frames(limit)` yields its frames in order as contiguous RGB arrays, `read` counts those yielded."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._cap = cv2.VideoCapture(str(path))
        if not self._cap.isOpened():
            raise CameraError(f"{path}: cannot be opened as a video")
        self.width = int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        self.fps = float(self._cap.get(cv2.CAP_PROP_FPS))
        self.frame_count = int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.read = 0

    def frames(self, limit: int | None = None) -> Iterator[npt.NDArray[np.uint8]]:
        while limit is None or self.read < limit:
            ok, bgr = self._cap.read()
            if not ok:
                return
            self.read += 1
            yield np.ascontiguousarray(bgr[:, :, ::-1])

    def close(self) -> None:
        self._cap.release()

    def __enter__(self) -> VideoFile:
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None) -> None:
        self.close()
