"""A camera nobody calibrated: intrinsics from a field of view, height and tilt from the people it sees."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from physpose.calibration import CalibrationError, read_camera_info
from physpose.calibration.ground import ground_from_height_pitch, ground_to_pixel, read_ground
from physpose.calibration.people import ground_from_people, intrinsics_from_fov
from physpose.cli.main import main
from physpose.resources import share_dir


def test_intrinsics_from_a_field_of_view(tmp_path: Path) -> None:
    cal = intrinsics_from_fov(640, 480, 90.0)
    assert cal.k[0, 0] == pytest.approx(320.0) and cal.k[1, 1] == pytest.approx(320.0)
    assert (
        main(
            [
                "calibrate",
                "intrinsics",
                "--fov",
                "70",
                "--width",
                "640",
                "--height",
                "480",
                "-o",
                str(tmp_path / "cam.yaml"),
            ]
        )
        == 0
    )
    assert read_camera_info(tmp_path / "cam.yaml").k[0, 2] == pytest.approx(319.5)
    assert main(["calibrate", "intrinsics", "--fov", "70", "-o", str(tmp_path / "x.yaml")]) == 2
    with pytest.raises(CalibrationError, match="field of view"):
        intrinsics_from_fov(640, 480, 200.0)


def test_height_and_pitch_from_people_of_varied_height() -> None:
    cal = intrinsics_from_fov(640, 480, 70.0)
    truth = ground_from_height_pitch(3.2, 22.0)
    rng = np.random.default_rng(3)
    n = 80
    floor = np.column_stack([rng.uniform(3, 14, n), rng.uniform(-5, 5, n), np.zeros(n)])
    tall = rng.normal(1.70, 0.07, n)
    feet = ground_to_pixel(truth, cal, floor) + rng.normal(0, 2.0, (n, 2))
    heads = ground_to_pixel(truth, cal, floor + np.column_stack([np.zeros((n, 2)), tall])) + rng.normal(0, 2.0, (n, 2))
    seen = (feet[:, 0] > 0) & (feet[:, 0] < 640) & (feet[:, 1] < 480) & (heads[:, 1] > 0)
    heads[np.flatnonzero(seen)[:5]] += [0, 60]  # five people sitting (their heads lower): outliers
    fit = ground_from_people(cal, feet[seen], heads[seen])
    assert fit.height_m == pytest.approx(3.2, rel=0.08) and fit.pitch_deg == pytest.approx(22.0, abs=2.0)
    assert fit.inliers < fit.people  # the sitting people are set aside
    with pytest.raises(CalibrationError, match="at least 8"):
        ground_from_people(cal, feet[:3], heads[:3])


def test_the_demo_cameras_height_and_pitch_from_the_walker() -> None:
    """The demo bag's cam0 (1.85 m, pitch 10.65 deg) from NanoDet's boxes of its walker (1.70 m assumed)."""
    from physpose.bag import BagReader
    from physpose.interfaces import decompress, deserialize
    from physpose.keypoints import EstimatorConfig, KeypointEstimator, OnnxModel

    root = share_dir()
    cal = read_camera_info(root / "calibration" / "demo_cam0.yaml")
    truth = read_ground(root / "calibration" / "demo_cam0_ground.yaml")
    models = root / "models"
    landmarks = OnnxModel(models / "blazepose" / "pose_landmark_full.yaml")
    detector = OnnxModel(models / "nanodet" / "nanodet.yaml")
    est = KeypointEstimator(landmarks, detector, EstimatorConfig(score_threshold=0.45))
    feet, heads = [], []
    try:
        with BagReader(root / "recordings" / "demo_walk.mcap") as r:
            for k, m in enumerate(r.messages(["/cam0/image_raw/compressed"])):
                if k % 10:
                    continue
                image, _ = decompress(deserialize(m.data, "sensor_msgs/msg/CompressedImage"), "rgb8")
                for b in est(np.asarray(image)).boxes:
                    if b[1] > 2 and b[3] < cal.height - 2:
                        feet.append(((b[0] + b[2]) / 2, b[3]))
                        heads.append(((b[0] + b[2]) / 2, b[1]))
    finally:
        est.close()
    fit = ground_from_people(cal, feet, heads)
    _, pitch, _ = truth.angles_deg()
    assert fit.height_m == pytest.approx(truth.height_m, rel=0.1), fit
    assert fit.pitch_deg == pytest.approx(pitch, abs=3.0), fit
