"""Frame sources: V4L2 devices, video files and streams (OpenCV), Luxonis OAK (depthai), image folders."""

from physpose.camera.backoff import Backoff
from physpose.camera.errors import CameraError
from physpose.camera.folder import IMAGE_PATTERNS, list_images, read_image
from physpose.camera.frame import Frame
from physpose.camera.oak import OakSettings, OakSource
from physpose.camera.opencv_source import CaptureSettings, OpenCVSource
from physpose.camera.source import SourceKind, SourceSpec, parse_source

__all__ = [
    "IMAGE_PATTERNS",
    "Backoff",
    "CameraError",
    "CaptureSettings",
    "Frame",
    "OakSettings",
    "OakSource",
    "OpenCVSource",
    "SourceKind",
    "SourceSpec",
    "list_images",
    "parse_source",
    "read_image",
]
