"""The head camera's own motion read from the optical flow by geometry (issue 25: the head's motion from the video).

The optical_flow node publishes the dense flow from the previous image to this one, pooled onto a grid
(physpose_msgs/OpticalFlow: grid_height x grid_width cells, each cell's mean flow in full-resolution
pixels). Each cell centre c of the previous image moves to c + flow in this one. With the camera's
intrinsics K:

- the rotation and the direction of translation between the two frames come from the essential matrix of
  those correspondences (OpenCV: `findEssentialMat` with RANSAC, `recoverPose`), as x_now = R x_before + t
  in camera coordinates (OpenCV's optical frame: x right, y down, z forward);
- the translation's length comes from the floor: the cells below the horizon that move as one plane are
  taken as floor, their homography decomposed (`decomposeHomographyMat`) and the solution whose plane normal
  is nearest the floor's (the camera's up, from the rotation of gravity the caller gives, or -y) is scaled
  by the camera's height above the floor, `height_m` (a head camera: about the eye height).

The RANSAC thresholds were chosen on the val split's renders (`physpose eval ego --split val`): 0.1 px for
the essential matrix (0.1 / 0.25 / 0.5 / 1 / 2 px gave 6.3 / 7.2 / 8.8 / 11.9 / 16.7 deg/s of rotation error
on the stealthy walk), 0.3 px for the floor's homography (against 1 px: speed error 0.062 against 0.075 m/s).

A frame with too few cells moving (a still camera, a blank view) gives no rotation and is reported as
such (None); the angular speed is reported in deg/s and the speed in m/s at the frames' interval.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = ["CameraMotion", "camera_motion", "motion_errors", "rotation_angle_deg"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class CameraMotion:
    """One frame's camera motion: x_now = rotation @ x_before + translation (metres; its direction from the
    essential matrix, its length from the floor, or NaN without a floor)."""

    rotation: Array  # (3, 3)
    translation: Array  # (3,)
    inliers: int  # correspondences the essential matrix kept
    floor_cells: int  # cells of the floor homography (0: no length)


def rotation_angle_deg(r: Array) -> float:
    """The angle of a rotation matrix (degrees)."""
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


def _cells(grid_h: int, grid_w: int, image_w: int, image_h: int) -> Array:
    ys = (np.arange(grid_h) + 0.5) * image_h / grid_h - 0.5
    xs = (np.arange(grid_w) + 0.5) * image_w / grid_w - 0.5
    return np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)


def camera_motion(
    flow: NDArray[np.floating],
    k: Array,
    image_w: int,
    image_h: int,
    *,
    height_m: float = 1.5,
    up: Array | None = None,
    min_moving_px: float = 0.05,
) -> CameraMotion | None:
    """The camera's motion from one pooled flow grid (grid_h, grid_w, 2); `up`: the world's up in the
    previous camera's frame (default -y, a level camera). None when too few cells move."""
    f = np.asarray(flow, dtype=np.float64)
    gh, gw = f.shape[:2]
    p0 = _cells(gh, gw, image_w, image_h)
    d = f.reshape(-1, 2)
    ok = np.isfinite(d).all(axis=1)
    p0, d = p0[ok], d[ok]
    if len(p0) < 16 or float(np.median(np.linalg.norm(d, axis=1))) < min_moving_px:
        return None
    p1 = p0 + d
    e, mask = cv2.findEssentialMat(p0, p1, k, method=cv2.RANSAC, prob=0.999, threshold=0.1)
    if e is None or e.shape != (3, 3):
        return None
    # cheirality over every distance: a frame's baseline is centimetres, so the scene is at hundreds of
    # baselines, past recoverPose's default cut of 50 (which then counts no point and may flip t)
    n_in, r, t, _, _ = cv2.recoverPose(e[:3], p0, p1, k, distanceThresh=1e4, mask=mask)
    r = np.asarray(r, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64).reshape(3)
    up_c = np.array([0.0, -1.0, 0.0]) if up is None else np.asarray(up, dtype=np.float64)
    # the floor: cells whose ray points well below the horizon (15 degrees and more against `up`: nearer than
    # 6 m to a head 1.6 m up; a far floor barely moves and fits any plane), one plane by RANSAC
    rays = np.linalg.solve(k, np.concatenate([p0, np.ones((len(p0), 1))], axis=1).T).T
    below = rays @ up_c < -np.sin(np.radians(15.0)) * np.linalg.norm(rays, axis=1)
    length = np.nan
    floor_cells = 0
    if below.sum() >= 12:
        hmat, hmask = cv2.findHomography(p0[below], p1[below], cv2.RANSAC, 0.3)
        if hmat is not None:
            _, _, ts, ns = cv2.decomposeHomographyMat(hmat, k)
            # the floor's normal in the previous camera's frame points down from the camera to the floor:
            # H = R + t n^T / d with n the plane's unit normal and d the camera's distance to it
            best = max(range(len(ns)), key=lambda i: float(-np.asarray(ns[i]).reshape(3) @ up_c))
            if float(-np.asarray(ns[best]).reshape(3) @ up_c) > 0.8:
                length = float(np.linalg.norm(np.asarray(ts[best]).reshape(3))) * height_m
                floor_cells = int(np.count_nonzero(hmask))
    return CameraMotion(r, t / max(float(np.linalg.norm(t)), 1e-12) * length, int(n_in), floor_cells)


def motion_errors(
    flows: list[tuple[int, int, NDArray[np.floating], int, int]], stamps: NDArray[np.int64], extrinsics: Array, k: Array
) -> dict[str, float]:
    """Each flow's camera motion (`camera_motion`) against the true one of a rendered sequence: flows are
    (stamp, previous stamp, grid, image width, height); the truth is the camera's world -> optical
    extrinsics (T, 4, 4) at `stamps` (physpose.sim.generate's arrays). The camera's height above the floor
    is the truth's (a head camera's eye height, which the estimate could take from the body). Medians over
    the frames: rotation error (deg/s), speed error (m/s), direction-of-travel error (deg); beside them the
    true angular speed and speed, which a "no motion" guess would get wrong by exactly that."""
    index = {int(s): i for i, s in enumerate(stamps)}
    rot_err, rot_true, speed_err, speed_true, dir_err = [], [], [], [], []
    missing = 0
    for stamp, before, grid, width, height in flows:
        if stamp not in index or before not in index or stamp <= before:
            continue
        i, j = index[stamp], index[before]
        dt = (stamp - before) / 1e9
        rj = extrinsics[j][:3, :3]
        r_true = extrinsics[i][:3, :3] @ rj.T
        t_true = extrinsics[i][:3, 3] - r_true @ extrinsics[j][:3, 3]
        camera = -rj.T @ extrinsics[j][:3, 3]
        motion = camera_motion(grid, k, width, height, height_m=float(camera[2]), up=rj @ np.array([0.0, 0.0, 1.0]))
        rot_true.append(rotation_angle_deg(r_true) / dt)
        speed_true.append(float(np.linalg.norm(t_true)) / dt)
        if motion is None:
            missing += 1
            continue
        rot_err.append(rotation_angle_deg(motion.rotation @ r_true.T) / dt)
        if np.isfinite(motion.translation).all():
            est = motion.translation
            speed_err.append(abs(float(np.linalg.norm(est)) - float(np.linalg.norm(t_true))) / dt)
            cos = est @ t_true / (np.linalg.norm(est) * np.linalg.norm(t_true) + 1e-12)
            dir_err.append(float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))))

    def med(x: list[float]) -> float:
        return float(np.median(x)) if x else float("nan")

    return {
        "frames": float(len(rot_true)),
        "no_motion_frames": float(missing),
        "rotation_error_deg_s": med(rot_err),
        "angular_speed_deg_s": med(rot_true),
        "speed_error_m_s": med(speed_err),
        "speed_m_s": med(speed_true),
        "direction_error_deg": med(dir_err),
        "floor_frames": float(len(speed_err)),
    }
