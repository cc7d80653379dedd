"""Fixtures of the camera tests: a demo video generated once per session, a calibration file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from camhelpers import write_video

from physpose.calibration import CameraCalibration, write_camera_info


@pytest.fixture(scope="session")
def demo_video(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """45 frames (1.5 s) of 640x480 at 30 Hz, MJPG in .avi."""
    return write_video(tmp_path_factory.mktemp("video") / "demo.avi", 45)


@pytest.fixture(scope="session")
def camera_yaml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    calibration = CameraCalibration(
        640,
        480,
        np.array([[600.0, 0, 321.0], [0, 602.0, 239.0], [0, 0, 1]]),
        np.array([-0.1, 0.02, 0, 0, 0]),
        camera_name="demo",
    )
    return write_camera_info(calibration, tmp_path_factory.mktemp("calibration") / "demo.yaml")
