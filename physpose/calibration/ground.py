"""The camera's pose relative to the floor, and projection between pixels and floor points in metres.

Ground frame (REP 103): x forward, y left, z up, z = 0 on the floor. By default its origin is the
floor point right below the camera and x is the camera's viewing direction projected onto the floor,
so a pose is just height, pitch (positive looking down) and roll; a board on the floor can instead be
the origin (`origin="board"`: x along the board's columns, y against its rows), which lets several
cameras share one floor frame. Rotations follow ROS: camera body (x forward, y left, z up) =
Ry(pitch) Rx(roll) in the ground frame, and the optical frame (x right, y down, z forward) is the body
rotated by rpy (-90°, 0, -90°).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
import yaml

from physpose.calibration.board import BoardSpec
from physpose.calibration.camera_info import CameraCalibration
from physpose.calibration.detection import BoardDetection
from physpose.calibration.errors import CalibrationError

__all__ = [
    "OPTICAL_IN_BODY",
    "GroundPlane",
    "ground_from_board",
    "ground_from_height_pitch",
    "ground_to_pixel",
    "pixel_to_ground",
    "read_ground",
    "write_ground",
]

Array = npt.NDArray[np.float64]

# columns: the optical frame's x (right), y (down), z (forward) in the body frame (x forward, y left, z up)
OPTICAL_IN_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def _rot_x(a: float) -> Array:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> Array:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> Array:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class GroundPlane:
    """`rotation` (3x3) and `translation` (3,) map optical-frame points into the ground frame:
    p_ground = rotation @ p_optical + translation; `translation` is the camera centre."""

    rotation: Array
    translation: Array
    origin: str = "camera"  # "camera": floor point below the camera; "board": the board's corner
    reprojection_error_px: float = float("nan")  # of the board fit (nan for a given height and pitch)

    def __post_init__(self) -> None:
        r = np.asarray(self.rotation, dtype=np.float64).reshape(3, 3)
        if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise CalibrationError("ground rotation is not a rotation matrix")
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation", np.asarray(self.translation, dtype=np.float64).reshape(3))

    @property
    def height_m(self) -> float:
        return float(self.translation[2])

    def angles_deg(self) -> tuple[float, float, float]:
        """(yaw, pitch, roll) of the camera body in the ground frame, in degrees (ZYX, as REP 103)."""
        body = self.rotation @ OPTICAL_IN_BODY.T
        pitch = math.asin(max(-1.0, min(1.0, -body[2, 0])))
        roll = math.atan2(body[2, 1], body[2, 2])
        yaw = math.atan2(body[1, 0], body[0, 0])
        return math.degrees(yaw), math.degrees(pitch), math.degrees(roll)

    def matrix(self) -> Array:
        """4x4 homogeneous transform ground <- optical."""
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = self.rotation, self.translation
        return out


def ground_from_height_pitch(height_m: float, pitch_deg: float, roll_deg: float = 0.0) -> GroundPlane:
    """A camera `height_m` above the floor, looking `pitch_deg` below the horizon, rolled by `roll_deg`."""
    if not height_m > 0:
        raise CalibrationError(f"camera height must be above the floor (positive), not {height_m}")
    if not -90.0 <= pitch_deg <= 90.0:
        raise CalibrationError(f"pitch must be within ±90°, not {pitch_deg}")
    body = _rot_y(math.radians(pitch_deg)) @ _rot_x(math.radians(roll_deg))
    return GroundPlane(body @ OPTICAL_IN_BODY, np.array([0.0, 0.0, height_m]))


def _normalized(calibration: CameraCalibration, pixels: Array) -> Array:
    """Undistorted normalized image coordinates (N, 2) of pixels (N, 2), iterated to convergence."""
    pts = pixels.reshape(-1, 1, 2).astype(np.float64)
    if calibration.distortion_model == "equidistant":
        out = cv2.fisheye.undistortPoints(pts, calibration.k, calibration.d)
    else:
        criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 40, 1e-10)
        out = cv2.undistortPoints(pts, calibration.k, calibration.d, None, None, None, criteria)
    return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def pixel_to_ground(ground: GroundPlane, calibration: CameraCalibration, pixels: npt.ArrayLike) -> Array:
    """Floor points (N, 3) in metres (z = 0) seen at `pixels` (N, 2) or (2,) of the raw, distorted image.

    Pixels whose ray does not meet the floor in front of the camera (at or above the horizon) give nan.
    """
    px = np.asarray(pixels, dtype=np.float64)
    single = px.ndim == 1
    norm = _normalized(calibration, px.reshape(-1, 2))
    rays = np.column_stack([norm, np.ones(len(norm))]) @ ground.rotation.T
    dz = rays[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(dz < -1e-12, -ground.translation[2] / dz, np.nan)
    points = ground.translation + rays * scale[:, None]
    points[:, 2] = np.where(np.isnan(scale), np.nan, 0.0)
    result: Array = points[0] if single else points
    return result


def ground_to_pixel(ground: GroundPlane, calibration: CameraCalibration, points: npt.ArrayLike) -> Array:
    """Pixels (N, 2) of the raw image where ground-frame points (N, 3), or floor points (N, 2), appear.

    Points behind the camera give nan. Points outside the image are returned as they project.
    """
    p = np.asarray(points, dtype=np.float64)
    single = p.ndim == 1
    p = p.reshape(-1, p.shape[-1])
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    optical = (p - ground.translation) @ ground.rotation  # rotation.T applied to each row
    in_front = optical[:, 2] > 1e-9
    out = np.full((len(p), 2), np.nan)
    if in_front.any():
        obj = optical[in_front].reshape(-1, 1, 3)
        zero = np.zeros(3)
        if calibration.distortion_model == "equidistant":
            proj, _ = cv2.fisheye.projectPoints(obj, zero, zero, calibration.k, calibration.d)
        else:
            proj, _ = cv2.projectPoints(obj, zero, zero, calibration.k, calibration.d)
        out[in_front] = proj.reshape(-1, 2)
    return out[0] if single else out


def ground_from_board(
    detection: BoardDetection,
    calibration: CameraCalibration,
    spec: BoardSpec,
    *,
    board_height_m: float = 0.0,
    origin: str = "camera",
) -> GroundPlane:
    """The floor from one view of the board lying flat on it, printed side up.

    `board_height_m` is how far the printed surface sits above the floor (a mat, a thick plate).
    """
    if origin not in ("camera", "board"):
        raise CalibrationError(f"origin must be 'camera' or 'board', not {origin!r}")
    if detection.count < 6:
        raise CalibrationError(
            f"{detection.name or 'image'}: {detection.count} board corners found (need at least 6): "
            "the whole board should be in view, sharp and not too far"
        )
    if (detection.image_size[0], detection.image_size[1]) != (calibration.width, calibration.height):
        calibration = calibration.scaled(*detection.image_size)
    obj = detection.points.reshape(-1, 1, 3).astype(np.float64)
    img = detection.corners.reshape(-1, 1, 2).astype(np.float64)
    if calibration.distortion_model == "equidistant":
        img = np.asarray(cv2.fisheye.undistortPoints(img, calibration.k, calibration.d, P=calibration.k), np.float64)
        dist = np.zeros(5)
    else:
        dist = calibration.d
    ok, rvec, tvec = cv2.solvePnP(obj, img, calibration.k, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationError(f"{detection.name or 'image'}: the board pose could not be solved")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, calibration.k, dist, rvec, tvec)
    projected, _ = cv2.projectPoints(obj, rvec, tvec, calibration.k, dist)
    error = float(np.sqrt(np.mean(np.sum((projected - img) ** 2, axis=-1))))
    r_cb = np.asarray(cv2.Rodrigues(rvec)[0], dtype=np.float64)  # board -> optical
    # board frame: x along columns, y down the rows, z into the board (into the floor): to REP 103, z up
    ground_in_board = np.column_stack([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    r_board_optical = r_cb.T
    camera_in_board = -r_cb.T @ tvec.reshape(3)
    rotation = ground_in_board.T @ r_board_optical
    translation = ground_in_board.T @ camera_in_board + np.array([0.0, 0.0, board_height_m])
    if translation[2] <= 0:
        raise CalibrationError("the camera comes out below the board: is the board face down or the size wrong?")
    plane = GroundPlane(rotation, translation, "board", error)
    if origin == "board":
        return plane
    yaw, _, _ = plane.angles_deg()
    turn = _rot_z(-math.radians(yaw))
    return GroundPlane(turn @ rotation, np.array([0.0, 0.0, translation[2]]), "camera", error)


def write_ground(ground: GroundPlane, path: str | Path, camera_name: str = "camera", comment: str = "") -> Path:
    """Writes the ground extrinsics as YAML: angles for people, the 4x4 matrix for programs."""
    yaw, pitch, roll = ground.angles_deg()
    doc: dict[str, Any] = {
        "camera_name": camera_name,
        "frame": "REP 103 ground frame (x forward, y left, z up); transform maps optical-frame points into it",
        "origin": ground.origin,
        "height_m": round(ground.height_m, 6),
        "pitch_deg": round(pitch, 6),
        "roll_deg": round(roll, 6),
        "yaw_deg": round(yaw, 6),
        "ground_from_optical": {"rows": 4, "cols": 4, "data": [float(v) for v in ground.matrix().reshape(-1)]},
    }
    if not math.isnan(ground.reprojection_error_px):
        doc["reprojection_error_px"] = round(ground.reprojection_error_px, 4)
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(
            header + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100_000), encoding="utf-8"
        )
    except OSError as err:
        raise CalibrationError(f"cannot write {path}: {err}") from err
    return path


def read_ground(path: str | Path) -> GroundPlane:
    """Reads a file written by `write_ground` (the matrix is authoritative; the angles are for people)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        data = np.array(doc["ground_from_optical"]["data"], dtype=np.float64).reshape(4, 4)
        origin = str(doc.get("origin", "camera"))
        error = float(doc.get("reprojection_error_px", float("nan")))
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise CalibrationError(f"cannot read ground extrinsics {path}: {err}") from err
    try:
        return GroundPlane(data[:3, :3], data[:3, 3], origin, error)
    except CalibrationError as err:
        raise CalibrationError(f"{path}: {err}") from err
