"""KinPose (physpose.simpoe.kinfit): the kinematic fit to 2D keypoints of a generated third-person bag.

The bag comes from the project's generator (the humanoid physically walking a turn, seen by a fixed
third-person camera): its camera_info, its ground-truth 2D keypoints (the `kp_*` sites projected) and
its HumanPose ground truth, with the camera's ground plane from the generator's extrinsics.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from physpose.bag import BagReader
from physpose.calibration import CameraCalibration, calibration_from_camera_info
from physpose.calibration.ground import GroundPlane
from physpose.errors import PhysposeError
from physpose.humanoid.keypoint_points import COCO_POINTS, keypoint_points
from physpose.humanoid.kinematics import body_positions
from physpose.humanoid.metrics import mpjpe, pa_mpjpe
from physpose.humanoid.model import BODY_NAMES, Humanoid
from physpose.interfaces import deserialize
from physpose.keypoints.skeleton import BODY_SOURCES, COCO_17
from physpose.policies import PolicyError
from physpose.sim.cameras import project
from physpose.simpoe import KinematicFit, KinematicFitError, KinFitResult, KinFitSettings
from physpose.simpoe.kinfit import ground_from_extrinsics

NOISE_PX = 2.0
DROPPED = "left_lower_arm"  # the elbow: occluded over frames 20-39 of the noisy sequence


@dataclass
class Sequence:
    calibration: CameraCalibration
    ground: GroundPlane
    extrinsics: np.ndarray  # world -> optical
    names: list[str]
    keypoints: np.ndarray  # (T, K, 3) ground truth u, v, visible
    qpos: np.ndarray  # (T, nq) ground truth
    joints: np.ndarray  # (T, 15, 3) ground truth body positions
    keypoints_3d: np.ndarray  # (T, K, 3) world


@pytest.fixture(scope="module")
def seq(tmp_path_factory: pytest.TempPathFactory) -> Sequence:
    from physpose.sim.generate import GenerateOptions, generate

    out = tmp_path_factory.mktemp("kinfit") / "turn.mcap"
    generate(GenerateOptions("walker/turn_right0", cameras=("third",), seconds=2.0, seed=3), out, progress=None)
    by_topic: dict[str, list[Any]] = {}
    with BagReader(out) as reader:
        for m in reader.messages(["/human_pose", "/cam0/keypoints", "/cam0/camera_info"]):
            by_topic.setdefault(m.topic, []).append(deserialize(m.data, m.type_name))
    arrays = np.load(out.with_suffix(".npz"), allow_pickle=False)
    kps = by_topic["/cam0/keypoints"]
    names = list(kps[0].keypoint_names)
    keypoints = np.array([np.asarray(k.keypoints, dtype=np.float64).reshape(len(names), 3) for k in kps])
    poses = by_topic["/human_pose"]
    ext = arrays["cam0_extrinsics"]
    assert np.allclose(ext, ext[0])  # a fixed camera
    return Sequence(
        calibration_from_camera_info(by_topic["/cam0/camera_info"][0]),
        ground_from_extrinsics(ext[0]),
        ext[0],
        names,
        keypoints,
        np.array([p.qpos for p in poses]),
        np.asarray(arrays["body_positions"]),
        np.asarray(arrays["keypoints_3d"]),
    )


@pytest.fixture(scope="module")
def humanoid() -> Humanoid:
    return Humanoid()


def _noisy(seq: Sequence) -> np.ndarray:
    rng = np.random.default_rng(11)
    kp = seq.keypoints.copy()
    kp[..., :2] += rng.normal(0.0, NOISE_PX, kp[..., :2].shape)
    kp[20:40, seq.names.index(DROPPED), 2] = 0.0
    return kp


@dataclass
class Fitted:
    results: list[KinFitResult]
    qpos: np.ndarray
    joints: np.ndarray

    def report(self, seq: Sequence, label: str) -> dict[str, float]:
        root = 1000 * np.linalg.norm(self.joints[:, 0] - seq.joints[:, 0], axis=1).mean()
        row = {
            "mpjpe_mm": mpjpe(self.joints, seq.joints),
            "pa_mpjpe_mm": pa_mpjpe(self.joints, seq.joints),
            "root_mm": float(root),
            "reprojection_px": float(np.mean([r.reprojection_error_px for r in self.results])),
            "iterations": float(np.mean([r.iterations for r in self.results])),
        }
        print(f"\n[kinfit] {label}: " + ", ".join(f"{k} {v:.1f}" for k, v in row.items()))
        return row


def _fit(
    humanoid: Humanoid,
    seq: Sequence,
    keypoints: np.ndarray,
    names: list[str] | None = None,
    landmarks: np.ndarray | None = None,
) -> Fitted:
    fit = KinematicFit(humanoid, names or seq.names, seq.calibration, seq.ground)
    results = fit.fit_sequence(keypoints, landmarks)
    qpos = np.array([r.qpos for r in results])
    return Fitted(results, qpos, body_positions(humanoid, qpos))


@pytest.fixture(scope="module")
def exact(humanoid: Humanoid, seq: Sequence) -> Fitted:
    return _fit(humanoid, seq, seq.keypoints)


@pytest.fixture(scope="module")
def noisy(humanoid: Humanoid, seq: Sequence) -> Fitted:
    return _fit(humanoid, seq, _noisy(seq))


def test_exact_keypoints_give_the_pose(seq: Sequence, exact: Fitted) -> None:
    row = exact.report(seq, "exact 2D")
    assert all(r.fitted and r.keypoints_used == len(seq.names) for r in exact.results)
    assert row["mpjpe_mm"] < 35 and row["pa_mpjpe_mm"] < 35
    assert row["root_mm"] < 80  # monocular depth, from the feet on the floor
    assert row["reprojection_px"] < 1.0
    # frame by frame too, not only on average
    per_frame = 1000 * np.linalg.norm(exact.joints - seq.joints, axis=-1).mean(axis=1)
    assert per_frame.max() < 150


def test_noisy_keypoints_with_an_occluded_elbow(seq: Sequence, noisy: Fitted) -> None:
    row = noisy.report(seq, f"{NOISE_PX:.0f} px noise, {DROPPED} dropped in frames 20-39")
    assert [r.keypoints_used for r in noisy.results[18:22]] == [18, 18, 17, 17]
    assert row["mpjpe_mm"] < 60 and row["pa_mpjpe_mm"] < 50 and row["root_mm"] < 100
    assert NOISE_PX * 0.5 < row["reprojection_px"] < NOISE_PX * 2  # fits the noise about as well as it can
    hand = BODY_NAMES.index("left_hand")
    err = 1000 * np.linalg.norm(noisy.joints[20:40, hand] - seq.joints[20:40, hand], axis=-1)
    assert err.mean() < 150  # the occluded arm stays near where it was


def test_joint_limits_hold(humanoid: Humanoid, exact: Fitted, noisy: Fitted) -> None:
    lo, hi = humanoid.jnt_range[:, 0], humanoid.jnt_range[:, 1]
    for fitted in (exact, noisy):
        angles = humanoid.joint_qpos(fitted.qpos)
        assert np.all(angles >= lo - 1e-9) and np.all(angles <= hi + 1e-9)
        assert np.allclose(np.linalg.norm(fitted.qpos[:, 3:7], axis=1), 1.0)


def test_a_pose_beyond_the_limits_is_fitted_within_them(humanoid: Humanoid, seq: Sequence) -> None:
    """Keypoints of an elbow bent 40 degrees the wrong way (its range ends at +5): the fit stops at the limit."""
    elbow = humanoid.hinge_names.index("right_elbow")
    adr = humanoid.actuator_qpos[elbow]
    points = keypoint_points(humanoid, seq.names)
    d = mujoco.MjData(humanoid.model)
    kp = np.ones((10, len(seq.names), 3))
    for t in range(10):
        d.qpos[:] = seq.qpos[t]
        d.qpos[adr] = np.radians(40.0)
        mujoco.mj_kinematics(humanoid.model, d)
        kp[t, :, :2] = project(points.world(d), seq.extrinsics, seq.calibration.k)[0]
    results = KinematicFit(humanoid, seq.names, seq.calibration, seq.ground).fit_sequence(kp)
    angles = np.array([r.qpos[adr] for r in results])
    hi = humanoid.jnt_range[elbow, 1]
    assert np.all(angles <= hi + 1e-12) and np.allclose(angles[3:], hi, atol=np.radians(2))


def test_feet_on_the_floor(humanoid: Humanoid, seq: Sequence, exact: Fitted, noisy: Fitted) -> None:
    d = mujoco.MjData(humanoid.model)
    for fitted in (exact, noisy):
        for q in fitted.qpos:
            d.qpos[:] = q
            mujoco.mj_kinematics(humanoid.model, d)
            assert abs(humanoid.foot_corners(d)[..., 2].min()) < 1e-6
    # ... where the simulated body's feet were (its contacts let them sink a few millimetres)
    gt = []
    for q in seq.qpos:
        d.qpos[:] = q
        mujoco.mj_kinematics(humanoid.model, d)
        gt.append(humanoid.foot_corners(d)[..., 2].min())
    assert np.abs(gt).max() < 0.02


def test_nan_and_zero_confidence_are_left_out(humanoid: Humanoid, seq: Sequence, exact: Fitted) -> None:
    fit = KinematicFit(humanoid, seq.names, seq.calibration, seq.ground)
    first = fit.fit(seq.keypoints[0])
    kp = seq.keypoints[1].copy()
    kp[seq.names.index("head_top")] = np.nan
    kp[seq.names.index("right_hand"), :2] = [1e6, -1e6]  # garbage, but with zero confidence
    kp[seq.names.index("right_hand"), 2] = 0.0
    kp[seq.names.index("left_toe"), 2] = np.nan
    r = fit.fit(kp)
    assert r.fitted and r.keypoints_used == len(seq.names) - 3 and np.all(np.isfinite(r.qpos))
    assert np.isfinite(r.reprojection_error_px) and r.reprojection_error_px < 1.0
    joints = body_positions(humanoid, r.qpos)[0]
    assert 1000 * np.linalg.norm(joints - seq.joints[1], axis=-1).mean() < 60
    # a frame with nothing usable keeps the previous pose instead of failing
    blank = fit.fit(np.full_like(kp, np.nan))
    assert not blank.fitted and blank.keypoints_used == 0 and np.array_equal(blank.qpos, r.qpos)
    assert np.isnan(blank.reprojection_error_px)
    again = fit.fit(seq.keypoints[2])
    assert again.fitted and again.reprojection_error_px < 1.0
    assert first.fitted


def test_a_camera_without_calibration_is_one_clear_error(humanoid: Humanoid, seq: Sequence) -> None:
    # what an uncalibrated camera's all-zero CameraInfo stands for
    zero = CameraCalibration(
        seq.calibration.width, seq.calibration.height, np.zeros((3, 3)), np.zeros(5), camera_name="cam0_optical_frame"
    )
    with pytest.raises(KinematicFitError, match=r"cam0_optical_frame.*not calibrated") as info:
        KinematicFit(humanoid, seq.names, zero, seq.ground)
    assert isinstance(info.value, PolicyError) and isinstance(info.value, PhysposeError)
    assert "\n" not in str(info.value)
    with pytest.raises(KinematicFitError, match="no camera calibration"):
        KinematicFit(humanoid, seq.names, None, seq.ground)
    with pytest.raises(KinematicFitError, match="no ground plane"):
        KinematicFit(humanoid, seq.names, seq.calibration, None)
    below = GroundPlane(seq.ground.rotation, seq.ground.translation * np.array([1.0, 1.0, -1.0]))
    with pytest.raises(KinematicFitError, match="not above the floor"):
        KinematicFit(humanoid, seq.names, seq.calibration, below)
    with pytest.raises(KinematicFitError, match=r"no point for keypoint.*elbow_pad"):
        KinematicFit(humanoid, [*seq.names[:-1], "elbow_pad"], seq.calibration, seq.ground)
    fit = KinematicFit(humanoid, seq.names, seq.calibration, seq.ground)
    with pytest.raises(KinematicFitError, match=r"expected \(18, 3\) keypoints"):
        fit.fit(seq.keypoints[0, :17])


def test_coco_points_agree_with_the_body_map() -> None:
    assert set(COCO_POINTS) == set(COCO_17)
    for body, sources in BODY_SOURCES.items():
        if len(sources) == 1:  # a body made of one keypoint: that keypoint is the body's origin
            name = sources[0][0]
            assert COCO_POINTS[name] == (body, (0.0, 0.0, 0.0)), name


def test_coco_keypoints(humanoid: Humanoid, seq: Sequence) -> None:
    """COCO-17 keypoints (the detector's set) as the camera sees the humanoid's COCO points, with noise."""
    points = keypoint_points(humanoid, COCO_17)
    d = mujoco.MjData(humanoid.model)
    rng = np.random.default_rng(5)
    kp = np.empty((len(seq.qpos), len(COCO_17), 3))
    for t, q in enumerate(seq.qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(humanoid.model, d)
        uv, _ = project(points.world(d), seq.extrinsics, seq.calibration.k)
        kp[t, :, :2] = uv + rng.normal(0.0, NOISE_PX, uv.shape)
        kp[t, :, 2] = rng.uniform(0.5, 1.0, len(COCO_17))
    fitted = _fit(humanoid, seq, kp, list(COCO_17))
    row = fitted.report(seq, f"COCO-17, {NOISE_PX:.0f} px noise")
    assert row["mpjpe_mm"] < 70 and row["pa_mpjpe_mm"] < 60 and row["reprojection_px"] < 2 * NOISE_PX


def test_3d_landmarks_fix_the_depth(humanoid: Humanoid, seq: Sequence, noisy: Fitted) -> None:
    """Camera-frame 3D landmarks (here: the true points with 1 cm noise, some missing) pin the depth down."""
    rng = np.random.default_rng(2)
    world = seq.keypoints_3d
    cam = world @ seq.extrinsics[:3, :3].T + seq.extrinsics[:3, 3] + rng.normal(0.0, 0.01, world.shape)
    cam[:, ::3] = np.nan  # every third landmark unknown
    with_3d = _fit(humanoid, seq, _noisy(seq), landmarks=cam)
    row = with_3d.report(seq, "noisy 2D + 3D landmarks")
    base = 1000 * np.linalg.norm(noisy.joints[:, 0] - seq.joints[:, 0], axis=1).mean()
    assert row["root_mm"] < 30 and row["root_mm"] < 0.6 * base
    assert row["mpjpe_mm"] < 45


def test_distorted_camera(humanoid: Humanoid, seq: Sequence, exact: Fitted) -> None:
    """Keypoints of a camera with lens distortion (the same rays, distorted pixels) fit like undistorted ones."""
    import cv2

    d = np.array([-0.6, 0.4, 0.002, -0.002, 0.0])
    cal = CameraCalibration(seq.calibration.width, seq.calibration.height, seq.calibration.k, d, camera_name="lens")
    cam = seq.keypoints_3d @ seq.extrinsics[:3, :3].T + seq.extrinsics[:3, 3]
    px, _ = cv2.projectPoints(cam.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), cal.k, d)
    kp = seq.keypoints.copy()
    kp[..., :2] = px.reshape(kp.shape[0], kp.shape[1], 2)
    assert np.abs(kp[..., :2] - seq.keypoints[..., :2]).max() > 3  # the distortion moves pixels
    results = KinematicFit(humanoid, seq.names, cal, seq.ground).fit_sequence(kp[:15])
    joints = body_positions(humanoid, np.array([r.qpos for r in results]))
    err = 1000 * np.linalg.norm(joints - exact.joints[:15], axis=-1).mean()
    assert err < 15 and max(r.reprojection_error_px for r in results) < 1.0


def test_keypoint_points_are_the_sites(humanoid: Humanoid, seq: Sequence) -> None:
    """Site names resolve to the kp_* sites, so the fit's points are the generator's ground truth."""
    points = keypoint_points(humanoid, seq.names)
    d = mujoco.MjData(humanoid.model)
    d.qpos[:] = seq.qpos[7]
    mujoco.mj_kinematics(humanoid.model, d)
    assert np.allclose(points.world(d), seq.keypoints_3d[7], atol=1e-9)
    scaled = Humanoid(size=type(humanoid.size)(height=1.8))
    nose = keypoint_points(scaled, ["nose"]).offsets[0]
    assert np.allclose(nose, np.array(COCO_POINTS["nose"][1]) * scaled.size.scale)


def test_fit_path_is_real_files(seq: Sequence) -> None:
    assert seq.keypoints.shape == (61, 18, 3) and seq.qpos.shape == (61, 35)
    assert Path(seq.calibration.camera_name).name == "cam0_optical_frame"


@pytest.mark.parametrize("headings", [1, 4])
@pytest.mark.parametrize("frame", [0, 30, 60])
def test_first_frame_from_the_standing_pose(humanoid: Humanoid, seq: Sequence, frame: int, headings: int) -> None:
    """A fresh fit (no previous frame) starts standing where the feet meet the floor, turned by the hips and
    shoulders: any frame of the turn, facing wherever it faces, comes out right on its own (with the
    estimated heading alone, too)."""
    fit = KinematicFit(humanoid, seq.names, seq.calibration, seq.ground, KinFitSettings(headings=headings))
    r = fit.fit(seq.keypoints[frame])
    joints = body_positions(humanoid, r.qpos)[0]
    err = 1000 * np.linalg.norm(joints - seq.joints[frame], axis=-1)
    yaw = np.degrees(2 * np.arctan2(r.qpos[6], r.qpos[3]) - 2 * np.arctan2(seq.qpos[frame, 6], seq.qpos[frame, 3]))
    yaw = (yaw + 180) % 360 - 180
    print(
        f"\n[kinfit] first frame {frame}, {headings} heading(s): {err.mean():.1f} mm, heading off by {yaw:.1f} deg, "
        f"{r.iterations} iterations"
    )
    assert r.fitted and err.mean() < 60 and abs(yaw) < 15


def test_a_lost_track_restarts_from_the_standing_pose(humanoid: Humanoid, seq: Sequence, noisy: Fitted) -> None:
    """Keypoints that jump (another person, a cut: frame 60 after frame 9) are fitted afresh, not dragged
    from the previous pose; a steady sequence never restarts after its first frame."""
    frames = [*range(10), 60, 59, 58]
    for fraction, restart in ((KinFitSettings().restart_fraction, True), (float("inf"), False)):
        fit = KinematicFit(humanoid, seq.names, seq.calibration, seq.ground, KinFitSettings(restart_fraction=fraction))
        results = [fit.fit(seq.keypoints[t]) for t in frames]
        assert [r.restarted for r in results[:10]] == [True] + [False] * 9
        assert results[10].restarted is restart
        if restart:
            assert max(r.reprojection_error_px for r in results[10:]) < 1.0
        else:
            assert results[10].reprojection_error_px > 3.0  # stuck where the previous pose led it
    assert noisy.results[0].restarted and not any(r.restarted for r in noisy.results[1:])
