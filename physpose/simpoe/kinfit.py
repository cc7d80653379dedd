"""KinPose: a per-frame kinematic fit of the humanoid to 2D keypoints from a calibrated camera.

The kinematic baseline of SimPoE (thesis ch. 5: "we assume the camera intrinsic parameters are
calibrated and optimize ... by minimizing the reprojection loss of 2D keypoints"). Each frame, the
humanoid's qpos (root position, root quaternion w-x-y-z, 28 hinges; MuJoCo's layout) minimises, by
Levenberg-Marquardt with analytic Jacobians (`mujoco.mj_jac` of each keypoint's body point),

    sum_k c_k huber(|proj(X_k(q)) - x_k|)           confidence-weighted reprojection (px)
  + |prior_weights (q (-) q_pred)|^2     toward the previous frame's pose, moved on by prior_velocity
                                         of its last change (q (-) q': MuJoCo's tangent difference)
  + |rest_weight (hinges - rest)|^2      toward the standing pose (what no keypoint sees)
  + sum_k |landmark_weight (X_k^cam(q) - L_k)|^2    optional camera-frame 3D landmarks
  + |ground_weight z_lowest_foot_point|^2           the feet on the floor

with hinges kept inside the model's joint ranges (projection plus an active set) and, at the end of
each frame, the root shifted so the lowest foot-box corner lies on the floor. Everything is in the
calibration's ground frame (z up, z = 0 on the floor: physpose.calibration.ground). Which humanoid
point each keypoint is comes from physpose.humanoid.keypoint_points. The first frame (and any frame
after `reset`) starts from the standing pose, placed where the feet's pixels meet the floor and turned
to the hips' and shoulders' left-right direction, trying a few headings and keeping the best fit; a
tracked frame that fits badly (the track was lost) is fitted that way too, and the better fit is kept.

Run time only: numpy and mujoco (OpenCV only to undistort the pixels of a camera with distortion).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.calibration import CameraCalibration
from physpose.calibration.ground import GroundPlane, pixel_to_ground
from physpose.humanoid.keypoint_points import KeypointPoints, keypoint_points
from physpose.humanoid.model import Humanoid
from physpose.policies.onnx import PolicyError

__all__ = ["KinFitResult", "KinFitSettings", "KinematicFit", "KinematicFitError", "ground_from_extrinsics"]

Array = NDArray[np.float64]


class KinematicFitError(PolicyError):
    """The fit cannot run: no usable camera calibration or ground plane, or keypoints it cannot take."""


@dataclass(frozen=True)
class KinFitSettings:
    """How the fit weighs its terms and when it stops. Weights turn each term into pixels of residual,
    so they compare with the reprojection error directly."""

    max_iterations: int = 15  # Levenberg-Marquardt iterations per frame (after the first)
    first_iterations: int = 40  # per heading tried on the first frame
    tolerance: float = 1e-4  # stop when an accepted step lowers the cost by less than this fraction
    prior_weight: float = 20.0  # px per rad (hinges, root rotation) away from the predicted pose
    prior_position_weight: float = 100.0  # px per m of root position away from the predicted pose
    prior_velocity: float = 0.8  # predicted pose: the previous one moved on by this fraction of its last change
    first_rest_weight: float = 10.0  # px per rad of hinge angle away from the standing pose, on a first frame
    rest_weight: float = 3.0  # the same on the frames after, which the prior toward the previous one steadies
    landmark_weight: float = 300.0  # px per m of error of a given camera-frame 3D landmark
    ground: bool = True  # keep the lowest foot point on the floor (residual, then an exact shift per frame)
    ground_weight: float = 1000.0  # px per m of the lowest foot point off the floor, during the iterations
    huber_px: float = 4.0  # reprojection errors beyond this count linearly (robust to outliers); inf: squared
    min_confidence: float = 0.0  # keypoints with confidence at or below this (or NaN) are left out
    min_keypoints: int = 4  # fewer usable keypoints: the frame keeps the previous pose, fitted=False
    damping: float = 1e-3  # initial Levenberg-Marquardt damping (relative to the Gauss-Newton diagonal)
    headings: int = 4  # headings tried on the first frame (the estimated one first, then turns of 360/n deg)
    restart_fraction: float = 0.05  # a tracked frame whose mean reprojection error exceeds this fraction of
    # the keypoints' bounding-box diagonal is also fitted afresh, as a first frame, keeping the better fit
    restart_headings: int = 2  # headings such a fresh fit tries (the estimated one first; val: 2 of 1, 2, 4)
    restart_iterations: int = 20  # its iterations per heading and of its final refinement (val: 20 of 10, 20, 40)
    restart_backoff: int = 10  # after a fresh fit that did not beat the tracked one, this many frames try none
    # (0: every frame over the fraction). Real footage's fits sit above the fraction on most frames (another
    # body than the humanoid's, a guessed camera): a fresh try on each was three quarters of the fit's cost


@dataclass(frozen=True)
class KinFitResult:
    """One frame's fit: qpos in the ground frame (MuJoCo layout), its mean reprojection error (px, over
    the keypoints used, in undistorted pixels), LM iterations (all starts of a first frame together),
    keypoints used, whether it fitted (False: too few keypoints, the previous pose kept), the final value
    of the objective (px^2) and whether it started from the standing pose (a first frame, or a frame the
    tracking had lost: see KinFitSettings.restart_fraction)."""

    qpos: Array
    reprojection_error_px: float
    iterations: int
    keypoints_used: int
    fitted: bool
    cost: float
    restarted: bool


def ground_from_extrinsics(world_to_optical: Array) -> GroundPlane:
    """The ground plane of a camera whose world -> optical 4x4 transform is given, in a z-up world with
    the floor at z = 0 (as physpose.sim's `<cam>_extrinsics`)."""
    e = np.asarray(world_to_optical, dtype=np.float64).reshape(4, 4)
    r = e[:3, :3]
    return GroundPlane(r.T, -r.T @ e[:3, 3], origin="board")


def _check_camera(calibration: CameraCalibration | None, ground: GroundPlane | None) -> None:
    if calibration is None:
        raise KinematicFitError("kinematic fit: no camera calibration (camera_info): calibrate the camera first")
    k = np.asarray(calibration.k)
    if not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0 or k[2, 2] != 1.0:
        raise KinematicFitError(
            f"kinematic fit: camera {calibration.camera_name!r} is not calibrated (K = {k.reshape(-1).tolist()}): "
            "calibrate the camera first"
        )
    if not np.all(np.isfinite(calibration.d)):
        raise KinematicFitError(f"kinematic fit: camera {calibration.camera_name!r} has non-finite distortion")
    if ground is None:
        raise KinematicFitError(
            f"kinematic fit: no ground plane for camera {calibration.camera_name!r} (calibrate its extrinsics)"
        )
    if not np.all(np.isfinite(ground.translation)) or ground.translation[2] <= 0:
        raise KinematicFitError(
            f"kinematic fit: camera {calibration.camera_name!r} is not above the floor "
            f"(height {ground.translation[2]:.3f} m in its ground plane)"
        )


@dataclass
class _Frame:
    raw: Array  # (K, 2) pixels as given (0 where not used)
    uv: Array  # (K, 2) the same, undistorted
    conf: Array  # (K,) confidence, 0 where not used
    used: NDArray[np.bool_]  # (K,)
    landmarks: Array | None  # (K, 3) camera frame, rows of NaN not used
    prev: Array | None  # the predicted qpos (prior), None on the first frame
    rest: float  # weight of the pull toward the standing pose


class KinematicFit:
    """Fits the humanoid to one frame of keypoints after another (`fit`), each frame starting from and
    drawn toward the previous one. `keypoint_names` name the rows of the keypoints (COCO-17 or the
    humanoid's `kp_*` site names); pixels are those of `calibration`'s image size."""

    def __init__(
        self,
        humanoid: Humanoid,
        keypoint_names: Sequence[str],
        calibration: CameraCalibration | None,
        ground: GroundPlane | None,
        settings: KinFitSettings | None = None,
    ) -> None:
        _check_camera(calibration, ground)
        assert calibration is not None and ground is not None
        self.humanoid = humanoid
        self.calibration = calibration
        self.ground = ground
        self.settings = KinFitSettings() if settings is None else settings
        try:
            self.points: KeypointPoints = keypoint_points(humanoid, keypoint_names)
        except KeyError as err:
            raise KinematicFitError(f"kinematic fit: {err.args[0]}") from err
        m = humanoid.model
        self.model = m
        self.data = mujoco.MjData(m)
        self._k2 = np.asarray(calibration.k[:2, :2], dtype=np.float64)
        self._c = np.asarray(calibration.k[:2, 2], dtype=np.float64)
        self._distorted = bool(np.any(np.asarray(calibration.d) != 0))
        self._r = ground.rotation  # optical -> ground
        self._t = ground.translation
        self._hq = np.asarray(humanoid.actuator_qpos)
        self._hd = np.asarray(humanoid.actuator_dof)
        self._lo = humanoid.jnt_range[:, 0].copy()
        self._hi = humanoid.jnt_range[:, 1].copy()
        self._rest = m.qpos0[self._hq].copy()
        self._foot_bodies = np.array([m.geom_bodyid[g] for g in humanoid.foot_geom_ids])
        self._jacp = np.zeros((3, m.nv))
        self._prior_weights = np.full(m.nv, self.settings.prior_weight)
        self._prior_weights[:3] = self.settings.prior_position_weight
        self._prior_jacobian = np.diag(self._prior_weights)  # the prior's residual is linear in the tangent
        self._rest_jacobian = np.zeros((len(self._hd), m.nv))  # ... and the rest pull's, per unit weight
        self._rest_jacobian[np.arange(len(self._hd)), self._hd] = 1.0
        self.previous: Array | None = None
        self._before: Array | None = None  # the frame before `previous`
        self._quiet = 0  # frames left without a fresh try (restart_backoff)
        # the standing pose at the origin, facing +x, and its points: what _standing places and turns
        self._stand: Array = np.asarray(m.qpos0, dtype=np.float64).copy()
        self.data.qpos[:] = self._stand
        mujoco.mj_kinematics(m, self.data)
        self._stand_points = self.points.world(self.data)
        self._stand_points[:, :2] -= self._stand[:2]

    def reset(self) -> None:
        """Forget the previous frame: the next `fit` starts from the standing pose again."""
        self.previous = None
        self._before = None
        self._quiet = 0

    # ---- one frame -------------------------------------------------------------------------------

    def fit(self, keypoints: Array, landmarks: Array | None = None) -> KinFitResult:
        """Fits one frame: `keypoints` (K, 3) as u, v, confidence (NaN or confidence <= min_confidence:
        left out); `landmarks` (K, 3) optional camera-frame (optical) 3D points, NaN rows left out."""
        frame = self._frame(keypoints, landmarks)
        s = self.settings
        n_used = int(frame.used.sum())
        if n_used < s.min_keypoints:
            q = self.previous if self.previous is not None else self._standing(frame, 0.0)
            return KinFitResult(q.copy(), float("nan"), 0, n_used, False, float("nan"), False)
        if self.previous is None:
            q, cost, iterations = self._first(frame)
            restarted = True
        else:
            assert frame.prev is not None
            q, cost, iterations = self._solve(frame.prev, frame, s.max_iterations)
            restarted = False
        if s.ground:
            q = self._on_floor(q)
        error = self._reprojection_error(q, frame)
        if self._quiet > 0:
            self._quiet -= 1
        elif not restarted and error > s.restart_fraction * self._extent(frame):  # lost: try from scratch
            fresh = replace(frame, prev=None, rest=s.first_rest_weight)
            q2, _, it = self._first(fresh, s.restart_headings, s.restart_iterations)
            iterations += it
            if s.ground:
                q2 = self._on_floor(q2)
            error2 = self._reprojection_error(q2, frame)
            if error2 < error:
                q, error, restarted = q2, error2, True
            else:
                self._quiet = s.restart_backoff
        cost = self._terms(q, frame, jacobian=False)[2]
        self._before, self.previous = (None if restarted else self.previous), q.copy()
        return KinFitResult(q, error, iterations, n_used, True, float(cost), restarted)

    def reprojection_gradient(self, q: Array, keypoints: Array) -> tuple[Array, Array]:
        """The gradient of the confidence-weighted (Huber) reprojection loss with respect to the 3D
        keypoint points of pose q: ((K, 3) px^2 per m in the ground frame, 0 for keypoints not used;
        the points themselves (K, 3)). SimPoE's refinement feature (thesis §5.3)."""
        frame = self._frame(keypoints, None)
        d = self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        x = self.points.world(d)
        cam = (x - self._t) @ self._r
        grad = np.zeros_like(x)
        used = np.flatnonzero(frame.used & (cam[:, 2] > 1e-3))
        if used.size:
            z = cam[used, 2]
            n = cam[used, :2] / z[:, None]
            e = n @ self._k2.T + self._c - frame.uv[used]
            dist = np.linalg.norm(e, axis=1)
            hub = self.settings.huber_px
            robust = np.where(dist <= hub, 1.0, hub / np.maximum(dist, 1e-12))
            g_uv = 2.0 * (frame.conf[used] * robust)[:, None] * e  # d loss / d uv
            g_n = g_uv @ self._k2  # d loss / d normalized coordinates
            g_cam = np.concatenate([g_n / z[:, None], -(g_n * n).sum(1, keepdims=True) / z[:, None]], axis=1)
            grad[used] = g_cam @ self._r.T  # cam = R^T (x - t)
        return grad, x

    def limited(self, q: Array) -> Array:
        """q with its hinges inside the joint ranges and a unit root quaternion."""
        return self._project(np.asarray(q, dtype=np.float64))

    def _first(
        self, frame: _Frame, headings: int | None = None, first_iterations: int | None = None
    ) -> tuple[Array, float, int]:
        """A fit from the standing pose: each heading tried, the best refined with the lighter rest pull."""
        s = self.settings
        n = max(1, s.headings if headings is None else headings)
        iters = s.first_iterations if first_iterations is None else first_iterations
        best: tuple[Array, float] | None = None
        yaw0 = self._heading(frame)
        iterations = 0
        for i in range(n):
            q0 = self._standing(frame, yaw0 + 2.0 * math.pi * i / n)
            q, cost, it = self._solve(q0, frame, iters)
            iterations += it
            if best is None or cost < best[1]:
                best = (q, cost)
        assert best is not None
        q, cost, it = self._solve(best[0], replace(frame, rest=s.rest_weight), iters)
        return q, cost, iterations + it

    @staticmethod
    def _extent(frame: _Frame) -> float:
        """Diagonal (px) of the bounding box of the keypoints used."""
        uv = frame.uv[frame.used]
        return float(np.linalg.norm(uv.max(axis=0) - uv.min(axis=0)))

    def fit_sequence(self, keypoints: Array, landmarks: Array | None = None) -> list[KinFitResult]:
        """`fit` of each frame of (T, K, 3) keypoints (and (T, K, 3) landmarks), in order."""
        kp = np.asarray(keypoints, dtype=np.float64)
        if kp.ndim != 3:
            raise KinematicFitError(f"kinematic fit: expected (T, K, 3) keypoints, got shape {kp.shape}")
        return [self.fit(kp[t], None if landmarks is None else landmarks[t]) for t in range(kp.shape[0])]

    # ---- input -----------------------------------------------------------------------------------

    def _frame(self, keypoints: Array, landmarks: Array | None) -> _Frame:
        k = len(self.points.names)
        kp = np.asarray(keypoints, dtype=np.float64)
        if kp.shape != (k, 3):
            raise KinematicFitError(f"kinematic fit: expected ({k}, 3) keypoints (u, v, confidence), got {kp.shape}")
        conf = np.nan_to_num(kp[:, 2], nan=0.0)
        used = np.all(np.isfinite(kp), axis=1) & (conf > self.settings.min_confidence)
        raw = np.where(used[:, None], kp[:, :2], 0.0)
        uv = raw.copy()
        if self._distorted and used.any():
            uv[used] = self._undistort(uv[used])
        lm = None
        if landmarks is not None:
            lm = np.asarray(landmarks, dtype=np.float64)
            if lm.shape != (k, 3):
                raise KinematicFitError(f"kinematic fit: expected ({k}, 3) landmarks, got {lm.shape}")
        prev = self._predicted()
        rest = self.settings.first_rest_weight if prev is None else self.settings.rest_weight
        return _Frame(raw, uv, np.where(used, conf, 0.0), used, lm, prev, rest)

    def _predicted(self) -> Array | None:
        """The pose the prior draws toward: the previous one, moved on by prior_velocity of its last change."""
        if self.previous is None:
            return None
        if self._before is None or self.settings.prior_velocity == 0:
            return self.previous
        change = np.zeros(self.model.nv)
        mujoco.mj_differentiatePos(self.model, change, 1.0, self._before, self.previous)
        out = self.previous.copy()
        mujoco.mj_integratePos(self.model, out, change, self.settings.prior_velocity)
        return self._project(out)

    def _undistort(self, px: Array) -> Array:
        import cv2

        cal = self.calibration
        pts = px.reshape(-1, 1, 2)
        if cal.distortion_model == "equidistant":
            out = cv2.fisheye.undistortPoints(pts, cal.k, cal.d, P=cal.k)
        else:
            out = cv2.undistortPoints(pts, cal.k, cal.d, P=cal.k)
        return np.asarray(out, dtype=np.float64).reshape(-1, 2)

    # ---- initialisation --------------------------------------------------------------------------

    def _on_plane(self, pixels: Array, heights: Array) -> Array:
        """Points (N, 3) where the rays of raw pixels meet the horizontal planes z = heights (nan: never)."""
        out = np.full((len(pixels), 3), np.nan)
        for h in np.unique(heights):
            sel = heights == h
            raised = GroundPlane(self.ground.rotation, self.ground.translation - np.array([0.0, 0.0, h]))
            if raised.translation[2] <= 0:
                continue
            p = pixel_to_ground(raised, self.calibration, pixels[sel])
            p[:, 2] += h
            out[sel] = p
        return out

    def _heading(self, frame: _Frame) -> float:
        """Yaw (rad) from the left-right direction of hips and shoulders met at their standing heights;
        facing the camera when they are not seen."""
        px = frame.raw
        lateral = np.zeros(2)
        for left, right in (("left_thigh", "right_thigh"), ("left_upper_arm", "right_upper_arm")):
            li = [i for i in self.points.indices_on(left) if frame.used[i]]
            ri = [i for i in self.points.indices_on(right) if frame.used[i]]
            if not li or not ri:
                continue
            idx = np.array(li + ri)
            p = self._on_plane(px[idx], self._stand_points[idx, 2])
            d = p[: len(li), :2].mean(0) - p[len(li) :, :2].mean(0)
            if np.all(np.isfinite(d)):
                lateral += d
        if np.linalg.norm(lateral) < 1e-6:
            view = self.ground.rotation[:, 2]  # the optical axis in the ground frame
            return math.atan2(-view[1], -view[0])
        return math.atan2(-lateral[0], lateral[1])  # forward = lateral x z

    def _standing(self, frame: _Frame, yaw: float) -> Array:
        """The standing pose turned to `yaw`, its feet (or, unseen, its other points) where their pixels
        meet the planes at their standing heights."""
        q = self._stand.copy()
        q[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        feet = [i for b in ("left_foot", "right_foot") for i in self.points.indices_on(b) if frame.used[i]]
        c, s = math.cos(yaw), math.sin(yaw)
        for idx in (np.array(feet, dtype=np.int64), np.flatnonzero(frame.used)):
            if idx.size == 0:
                continue
            p = self._on_plane(frame.raw[idx], self._stand_points[idx, 2])
            offsets = self._stand_points[idx, :2] @ np.array([[c, s], [-s, c]])  # rotated by yaw
            xy = p[:, :2] - offsets
            ok = np.all(np.isfinite(xy), axis=1)
            if ok.any():  # else: the feet's rays miss the floor (above the horizon); try every point
                q[:2] = xy[ok].mean(0)
                break
        return q

    # ---- the least-squares problem ---------------------------------------------------------------

    def _terms(self, q: Array, frame: _Frame, *, jacobian: bool) -> tuple[Array, Array | None, float]:
        """Stacked residuals (px), their Jacobian in the tangent space (nv columns) and the cost; without
        the Jacobian only the cost (the residuals come back empty: what a trial step is judged by)."""
        m, d, s = self.model, self.data, self.settings
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        if jacobian:
            mujoco.mj_comPos(m, d)
        x = self.points.world(d)
        cam = (x - self._t) @ self._r  # ground -> optical
        rows: list[Array] = []
        jacs: list[Array] = []
        cost = 0.0
        nv = m.nv
        used = np.flatnonzero(frame.used & (cam[:, 2] > 1e-3))
        if used.size:
            z = cam[used, 2]
            n = cam[used, :2] / z[:, None]
            uv = n @ self._k2.T + self._c
            e = uv - frame.uv[used]
            dist = np.hypot(e[:, 0], e[:, 1])
            c = frame.conf[used]
            hub = s.huber_px
            robust = np.where(dist <= hub, 1.0, hub / np.maximum(dist, 1e-12))
            cost += float(np.sum(c * np.where(dist <= hub, dist**2, 2.0 * hub * dist - hub**2)))
            if jacobian:
                sw = np.sqrt(c * robust)
                rows.append((sw[:, None] * e).reshape(-1))
                jp = self._point_jacobians(x, used)  # (U, 3, nv), ground frame
                dn = np.zeros((used.size, 2, 3))  # d normalised / d optical point
                dn[:, 0, 0] = dn[:, 1, 1] = 1.0
                dn[:, :, 2] = -n
                dn /= z[:, None, None]
                a = (sw[:, None, None] * np.einsum("ab,ubc->uac", self._k2, dn)) @ self._r.T  # (U, 2, 3)
                jacs.append(np.einsum("uac,ucn->uan", a, jp).reshape(-1, nv))
        if frame.landmarks is not None:
            ok = np.flatnonzero(np.all(np.isfinite(frame.landmarks), axis=1))
            if ok.size:
                w = s.landmark_weight
                r = w * (cam[ok] - frame.landmarks[ok])
                cost += float(np.sum(r**2))
                if jacobian:
                    rows.append(r.reshape(-1))
                    jl = w * np.einsum("ab,ubn->uan", self._r.T, self._point_jacobians(x, ok))
                    jacs.append(jl.reshape(-1, nv))
        if frame.prev is not None:
            diff = np.zeros(nv)
            mujoco.mj_differentiatePos(m, diff, 1.0, frame.prev, q)
            r = self._prior_weights * diff
            cost += float(r @ r)
            if jacobian:
                rows.append(r)
                jacs.append(self._prior_jacobian)
        rest = frame.rest
        if rest > 0:
            r = rest * (q[self._hq] - self._rest)
            cost += float(r @ r)
            if jacobian:
                rows.append(r)
                jacs.append(rest * self._rest_jacobian)
        if s.ground and s.ground_weight > 0:
            corners = self.humanoid.foot_corners(d)  # (2, 8, 3)
            f, c8 = np.unravel_index(int(np.argmin(corners[..., 2])), corners.shape[:2])
            point = corners[f, c8]
            r = np.array([s.ground_weight * point[2]])
            cost += float(r @ r)
            if jacobian:
                rows.append(r)
                mujoco.mj_jac(m, d, self._jacp, None, point, int(self._foot_bodies[f]))
                jacs.append(s.ground_weight * self._jacp[2:3].copy())
        res = np.concatenate(rows) if rows else np.zeros(0)
        jac = np.vstack(jacs) if jacobian and jacs else (np.zeros((0, nv)) if jacobian else None)
        return res, jac, cost

    def _point_jacobians(self, x: Array, rows: NDArray[np.intp]) -> Array:
        """(len(rows), 3, nv) translational Jacobians of the keypoint points x[rows] (after mj_comPos)."""
        m, d = self.model, self.data
        out = np.empty((len(rows), 3, m.nv))
        for j, k in enumerate(rows):
            mujoco.mj_jac(m, d, out[j], None, x[k], int(self.points.body_ids[k]))
        return out

    def _project(self, q: Array) -> Array:
        out = q.copy()
        out[self._hq] = np.clip(out[self._hq], self._lo, self._hi)
        out[3:7] /= np.linalg.norm(out[3:7])
        return out

    def _step(self, jtj: Array, g: Array, lam: float, q: Array) -> Array:
        a = jtj + lam * np.diag(np.diag(jtj)) + 1e-9 * np.eye(len(g))
        step = np.linalg.solve(a, -g)
        angles = q[self._hq]
        blocked = ((angles <= self._lo + 1e-9) & (step[self._hd] < 0)) | (
            (angles >= self._hi - 1e-9) & (step[self._hd] > 0)
        )
        if blocked.any():  # hinges at a limit that the step pushes through: hold them, solve for the rest
            fixed = self._hd[blocked]
            a[fixed, :] = 0.0
            a[:, fixed] = 0.0
            a[fixed, fixed] = 1.0
            rhs = -g.copy()
            rhs[fixed] = 0.0
            step = np.linalg.solve(a, rhs)
        return np.asarray(step)

    def _solve(self, q0: Array, frame: _Frame, iterations: int) -> tuple[Array, float, int]:
        s = self.settings
        q = self._project(q0)
        r, jac, cost = self._terms(q, frame, jacobian=True)
        assert jac is not None
        lam = s.damping
        done = 0
        for it in range(1, iterations + 1):
            done = it
            jtj = jac.T @ jac
            g = jac.T @ r
            step = self._step(jtj, g, lam, q)
            trial = q.copy()
            mujoco.mj_integratePos(self.model, trial, step, 1.0)
            trial = self._project(trial)
            new_cost = self._terms(trial, frame, jacobian=False)[2]
            if new_cost < cost:
                gain = (cost - new_cost) / max(cost, 1e-12)
                q = trial
                lam = max(lam / 3.0, 1e-7)
                r, jac, cost = self._terms(q, frame, jacobian=True)
                assert jac is not None
                if gain < s.tolerance:
                    break
            else:
                lam *= 5.0
                if lam > 1e8:
                    break
        return q, cost, done

    def _on_floor(self, q: Array) -> Array:
        """q with the root shifted vertically so the lowest foot-box corner lies on the floor."""
        d = self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        out = q.copy()
        out[2] -= float(self.humanoid.foot_corners(d)[..., 2].min())
        return out

    def _reprojection_error(self, q: Array, frame: _Frame) -> float:
        """Mean pixel distance between the fitted and the observed keypoints used."""
        d = self.data
        d.qpos[:] = q
        mujoco.mj_kinematics(self.model, d)
        cam = (self.points.world(d) - self._t) @ self._r
        used = np.flatnonzero(frame.used & (cam[:, 2] > 1e-3))
        if used.size == 0:
            return float("nan")
        uv = cam[used, :2] / cam[used, 2:3] @ self._k2.T + self._c
        return float(np.linalg.norm(uv - frame.uv[used], axis=1).mean())
