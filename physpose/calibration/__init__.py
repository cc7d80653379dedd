"""Camera intrinsics (ChArUco), the ROS camera_info YAML format, and ground-plane extrinsics."""

from physpose.calibration.board import DICTIONARIES, BoardSpec, Rect, board_rectangles
from physpose.calibration.camera_info import (
    DISTORTION_MODELS,
    CameraCalibration,
    calibration_from_camera_info,
    camera_info_message,
    read_camera_info,
    resolve_camera_info_url,
    write_camera_info,
)
from physpose.calibration.detection import BoardDetection, BoardDetector
from physpose.calibration.errors import CalibrationError
from physpose.calibration.intrinsics import (
    IntrinsicsOptions,
    IntrinsicsResult,
    ViewReport,
    ViewSelector,
    calibrate_intrinsics,
)
from physpose.calibration.printable import PAPER_SIZES_MM, board_pdf, board_png, write_board

__all__ = [
    "DICTIONARIES",
    "DISTORTION_MODELS",
    "PAPER_SIZES_MM",
    "BoardDetection",
    "BoardDetector",
    "BoardSpec",
    "CalibrationError",
    "CameraCalibration",
    "IntrinsicsOptions",
    "IntrinsicsResult",
    "Rect",
    "ViewReport",
    "ViewSelector",
    "board_pdf",
    "board_png",
    "board_rectangles",
    "calibrate_intrinsics",
    "calibration_from_camera_info",
    "camera_info_message",
    "read_camera_info",
    "resolve_camera_info_url",
    "write_board",
    "write_camera_info",
]
