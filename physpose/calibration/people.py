"""A camera nobody calibrated: its height and tilt from the people it sees, its intrinsics from a field of view.

`ground_from_people`: every person standing or walking on the floor gives two image points, the feet
(the bottom centre of their box) and the top of the head (the top centre), and a known fact, that the head
is about `person_height_m` above the feet. For a camera at height h, pitched p below the horizon (and
rolled r, with `fit_roll`), the feet pixel's ray meets the floor at a point; the head, that height above
it, projects to a pixel; the fit is the (h, p, r) that brings those pixels onto the observed heads, by
robust least squares (soft L1, so people sitting, cut off by the image border or mis-detected count
little). People's heights vary (sd ~7 cm): the camera height scales with the assumed mean, so state it.

`intrinsics_from_fov`: a pinhole camera_info from the image size and the horizontal field of view (square
pixels, principal point at the centre, no distortion), for a webcam whose data sheet gives its FOV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from physpose.calibration.camera_info import CameraCalibration
from physpose.calibration.errors import CalibrationError
from physpose.calibration.ground import GroundPlane, ground_from_height_pitch, ground_to_pixel, pixel_to_ground

__all__ = ["PeopleGroundFit", "ground_from_people", "intrinsics_from_fov"]

Array = npt.NDArray[np.float64]

PERSON_HEIGHT_M = 1.70  # adults' mean standing height (a walking person's box top is the head's top)


@dataclass(frozen=True)
class PeopleGroundFit:
    ground: GroundPlane
    height_m: float
    pitch_deg: float
    roll_deg: float
    rms_px: float  # head reprojection error of the people kept (inliers)
    people: int  # observations used
    inliers: int  # of them, within 3x the median error


def intrinsics_from_fov(width: int, height: int, hfov_deg: float, camera_name: str = "camera") -> CameraCalibration:
    """A pinhole camera of `width` x `height` pixels with a horizontal field of view of `hfov_deg`."""
    if not 10.0 <= hfov_deg <= 170.0:
        raise CalibrationError(f"horizontal field of view must be within 10..170 degrees, not {hfov_deg}")
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    k = np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])
    return CameraCalibration(width, height, k, np.zeros(5), camera_name=camera_name)


def _heads(ground: GroundPlane, cal: CameraCalibration, feet: Array, height: float) -> Array:
    points = pixel_to_ground(ground, cal, feet)
    points[:, 2] = height
    return np.asarray(ground_to_pixel(ground, cal, points), np.float64)


def ground_from_people(
    calibration: CameraCalibration,
    feet_px: npt.ArrayLike,
    heads_px: npt.ArrayLike,
    *,
    person_height_m: float = PERSON_HEIGHT_M,
    fit_roll: bool = False,
    initial: tuple[float, float] = (2.0, 15.0),
) -> PeopleGroundFit:
    """The camera height (m), pitch and roll (deg) that best explain the people's feet and head pixels."""
    feet = np.asarray(feet_px, np.float64).reshape(-1, 2)
    heads = np.asarray(heads_px, np.float64).reshape(-1, 2)
    if len(feet) != len(heads):
        raise CalibrationError(f"{len(feet)} feet points for {len(heads)} head points")
    keep = np.all(np.isfinite(feet), axis=1) & np.all(np.isfinite(heads), axis=1) & (feet[:, 1] > heads[:, 1] + 4)
    feet, heads = feet[keep], heads[keep]
    if len(feet) < 8:
        raise CalibrationError(f"{len(feet)} people seen whole: at least 8 are needed to find the floor")
    if not 0.5 <= person_height_m <= 2.5:
        raise CalibrationError(f"person height must be within 0.5..2.5 m, not {person_height_m}")
    scale = float(np.median(feet[:, 1] - heads[:, 1]))

    def residual(x: Array) -> Array:
        roll = x[2] if fit_roll else 0.0
        try:
            ground = ground_from_height_pitch(float(np.exp(x[0])), float(x[1]), float(roll))
        except CalibrationError:
            return np.full(2 * len(feet), 1e3)
        pred = _heads(ground, calibration, feet, person_height_m)
        r = (pred - heads) / scale
        return np.asarray(np.nan_to_num(r, nan=10.0, posinf=10.0, neginf=-10.0), np.float64).ravel()

    best = None
    for h0 in (1.0, initial[0], 5.0):  # a few starts: the cost has a shallow valley along height x pitch
        for p0 in (5.0, initial[1], 40.0):
            x0 = np.array([math.log(h0), p0] + ([0.0] if fit_roll else []))
            fit = least_squares(
                residual,
                x0,
                loss="soft_l1",
                f_scale=0.1,
                bounds=(
                    [math.log(0.2), -20.0] + ([-30.0] if fit_roll else []),
                    [math.log(30.0), 89.0] + ([30.0] if fit_roll else []),
                ),
            )
            if best is None or fit.cost < best.cost:
                best = fit
    assert best is not None
    x = best.x
    roll = float(x[2]) if fit_roll else 0.0
    ground = ground_from_height_pitch(float(np.exp(x[0])), float(x[1]), roll)
    err = np.linalg.norm(_heads(ground, calibration, feet, person_height_m) - heads, axis=1)
    inlier = np.isfinite(err) & (err <= 3 * np.nanmedian(err) + 1e-9)
    rms = float(np.sqrt(np.mean(err[inlier] ** 2))) if inlier.any() else math.nan
    return PeopleGroundFit(ground, float(np.exp(x[0])), float(x[1]), roll, rms, len(feet), int(inlier.sum()))
