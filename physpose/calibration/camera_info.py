"""Camera intrinsics in the ROS camera_info YAML format, and sensor_msgs/CameraInfo messages from them.

The YAML layout is the one `camera_calibration` writes and `camera_info_manager` reads (`image_width`,
`camera_matrix: {rows, cols, data}`, ...), so files move between physpose and ROS unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from physpose.calibration.errors import CalibrationError
from physpose.interfaces.messages import CameraInfo, RegionOfInterest

__all__ = [
    "DISTORTION_MODELS",
    "CameraCalibration",
    "calibration_from_camera_info",
    "camera_info_message",
    "read_camera_info",
    "resolve_camera_info_url",
    "write_camera_info",
]

# distortion model -> number of coefficients (ROS sensor_msgs/distortion_models.hpp)
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8, "equidistant": 4}

Array = npt.NDArray[np.float64]


def _identity() -> Array:
    return np.eye(3)


@dataclass(frozen=True)
class CameraCalibration:
    """Pinhole intrinsics of one camera at one resolution; `k` is 3x3, `d` 1-D, `r` 3x3, `p` 3x4."""

    width: int
    height: int
    k: Array
    d: Array
    distortion_model: str = "plumb_bob"
    camera_name: str = "camera"
    r: Array = field(default_factory=_identity)
    p: Array | None = None  # None: K with a zero fourth column (no rectification)

    def __post_init__(self) -> None:
        object.__setattr__(self, "k", np.asarray(self.k, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "d", np.asarray(self.d, dtype=np.float64).reshape(-1))
        object.__setattr__(self, "r", np.asarray(self.r, dtype=np.float64).reshape(3, 3))
        p = np.hstack([self.k, np.zeros((3, 1))]) if self.p is None else np.asarray(self.p, dtype=np.float64)
        object.__setattr__(self, "p", p.reshape(3, 4))
        if self.width <= 0 or self.height <= 0:
            raise CalibrationError(f"image size must be positive, not {self.width}x{self.height}")
        if self.distortion_model not in DISTORTION_MODELS:
            raise CalibrationError(
                f"unknown distortion model {self.distortion_model!r} (known: {', '.join(DISTORTION_MODELS)})"
            )
        if self.distortion_model == "equidistant" and self.d.size != 4:
            raise CalibrationError(f"equidistant distortion takes 4 coefficients, not {self.d.size}")
        if self.distortion_model != "equidistant" and self.d.size not in (4, 5, 8, 12, 14):
            raise CalibrationError(f"{self.distortion_model} distortion cannot have {self.d.size} coefficients")

    @property
    def fx(self) -> float:
        return float(self.k[0, 0])

    @property
    def fy(self) -> float:
        return float(self.k[1, 1])

    @property
    def cx(self) -> float:
        return float(self.k[0, 2])

    @property
    def cy(self) -> float:
        return float(self.k[1, 2])

    @property
    def projection(self) -> Array:
        assert self.p is not None  # set in __post_init__
        return self.p

    def scaled(self, width: int, height: int) -> CameraCalibration:
        """The same camera at another resolution of the same sensor area (a binned or resized stream).

        Pixel coordinates scale about the top-left corner of the first pixel (OpenCV's pixel centres
        sit at integers, so cx' = (cx + 0.5) * s - 0.5). Refuses a change of aspect ratio: that would be
        a crop, which a calibration file cannot describe without knowing where it was cut.
        """
        if (width, height) == (self.width, self.height):
            return self
        sx, sy = width / self.width, height / self.height
        if not math.isclose(sx, sy, rel_tol=0.01):
            raise CalibrationError(
                f"calibration of {self.camera_name} is for {self.width}x{self.height}; "
                f"{width}x{height} has another aspect ratio (a crop), so it cannot be scaled"
            )
        scale = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])
        k = scale @ self.k
        p = scale @ self.projection
        return replace(self, width=width, height=height, k=k, p=p)


def _matrix(doc: dict[str, Any], key: str, rows: int | None, cols: int | None, where: str) -> Array:
    try:
        entry = doc[key]
        r, c, data = int(entry["rows"]), int(entry["cols"]), [float(v) for v in entry["data"]]
    except (KeyError, TypeError, ValueError) as err:
        raise CalibrationError(f"{where}: {key} must be a mapping with rows, cols and data") from err
    if len(data) != r * c or (rows is not None and r != rows) or (cols is not None and c != cols):
        raise CalibrationError(f"{where}: {key} has {len(data)} values for {r}x{c}")
    return np.array(data, dtype=np.float64).reshape(r, c)


def read_camera_info(path: str | Path) -> CameraCalibration:
    """Reads a ROS camera_info YAML file (as written by camera_calibration or `physpose calibrate`)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as err:
        raise CalibrationError(f"cannot read camera_info file {path}: {err}") from err
    if not isinstance(doc, dict):
        raise CalibrationError(f"{path}: not a camera_info YAML mapping")
    try:
        width, height = int(doc["image_width"]), int(doc["image_height"])
    except (KeyError, TypeError, ValueError) as err:
        raise CalibrationError(f"{path}: image_width and image_height are required integers") from err
    k = _matrix(doc, "camera_matrix", 3, 3, str(path))
    d = _matrix(doc, "distortion_coefficients", 1, None, str(path)).reshape(-1)
    r = _matrix(doc, "rectification_matrix", 3, 3, str(path)) if "rectification_matrix" in doc else np.eye(3)
    p = _matrix(doc, "projection_matrix", 3, 4, str(path)) if "projection_matrix" in doc else None
    model = str(doc.get("distortion_model") or "plumb_bob")
    try:
        return CameraCalibration(
            width=width,
            height=height,
            k=k,
            d=d,
            distortion_model=model,
            camera_name=str(doc.get("camera_name") or "camera"),
            r=r,
            p=p,
        )
    except CalibrationError as err:
        raise CalibrationError(f"{path}: {err}") from err


def _entry(matrix: Array) -> dict[str, Any]:
    rows, cols = (1, matrix.size) if matrix.ndim == 1 else matrix.shape
    return {"rows": int(rows), "cols": int(cols), "data": [float(v) for v in matrix.reshape(-1)]}


class _FlowLists(yaml.SafeDumper):  # type: ignore[misc]
    """Writes number lists on one line, as camera_calibration's files have them."""


def _represent_list(dumper: yaml.SafeDumper, data: list[Any]) -> yaml.Node:
    flow = all(isinstance(v, int | float) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_FlowLists.add_representer(list, _represent_list)


def write_camera_info(calibration: CameraCalibration, path: str | Path, comment: str = "") -> Path:
    """Writes `calibration` as camera_info YAML; `comment` lines (a report) go at the top as # lines."""
    path = Path(path)
    doc = {
        "image_width": calibration.width,
        "image_height": calibration.height,
        "camera_name": calibration.camera_name,
        "camera_matrix": _entry(calibration.k),
        "distortion_model": calibration.distortion_model,
        "distortion_coefficients": _entry(calibration.d),
        "rectification_matrix": _entry(calibration.r),
        "projection_matrix": _entry(calibration.projection),
    }
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    text = header + yaml.dump(doc, Dumper=_FlowLists, sort_keys=False, width=100_000)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as err:
        raise CalibrationError(f"cannot write {path}: {err}") from err
    return path


def resolve_camera_info_url(url: str) -> Path:
    """A file path from a camera_info_manager URL: `file:///abs/path`, `package://physpose/rel`, or a path."""
    if url.startswith("file://"):
        return Path(url[len("file://") :])
    if url.startswith("package://"):
        package, _, rest = url[len("package://") :].partition("/")
        if package != "physpose":
            raise CalibrationError(f"{url}: only package://physpose/... can be resolved here")
        from physpose.resources import share_dir

        return share_dir() / rest
    if "://" in url:
        raise CalibrationError(f"{url}: camera_info URLs are file://, package://physpose/ or a path")
    return Path(url).expanduser()


def camera_info_message(
    calibration: CameraCalibration | None, width: int, height: int, stamp_ns: int, frame_id: str
) -> Any:
    """sensor_msgs/CameraInfo for a `width`x`height` stream; None gives the all-zero 'uncalibrated' info
    that camera_info_manager publishes for a camera without a calibration file."""
    from physpose.interfaces import header

    cls = CameraInfo
    roi = RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    if calibration is None:
        return cls(
            header=header(stamp_ns, frame_id),
            height=height,
            width=width,
            distortion_model="",
            d=np.zeros(0),
            k=np.zeros(9),
            r=np.zeros(9),
            p=np.zeros(12),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )
    cal = calibration.scaled(width, height)
    return cls(
        header=header(stamp_ns, frame_id),
        height=height,
        width=width,
        distortion_model=cal.distortion_model,
        d=cal.d.copy(),
        k=cal.k.reshape(-1).copy(),
        r=cal.r.reshape(-1).copy(),
        p=cal.projection.reshape(-1).copy(),
        binning_x=0,
        binning_y=0,
        roi=roi,
    )


def calibration_from_camera_info(msg: CameraInfo) -> CameraCalibration:
    """The CameraCalibration a sensor_msgs/CameraInfo stands for (the inverse of camera_info_message)."""
    return CameraCalibration(
        int(msg.width),
        int(msg.height),
        np.asarray(msg.k, dtype=np.float64).reshape(3, 3),
        np.asarray(msg.d, dtype=np.float64),
        str(msg.distortion_model) or "plumb_bob",
        str(msg.header.frame_id),
    )
