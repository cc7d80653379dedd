"""The head camera's motion from the pooled flow by geometry (physpose.egopose.head_motion), on flow fields
made from a known motion: a floor 1.5 m below the camera and a wall 8 m ahead."""

from __future__ import annotations

import cv2
import numpy as np

from physpose.egopose.head_motion import camera_motion, motion_errors, rotation_angle_deg

W, H, GW, GH = 320, 240, 32, 24
K = np.array([[200.0, 0.0, 159.5], [0.0, 200.0, 119.5], [0.0, 0.0, 1.0]])


def _flow(r: np.ndarray, t: np.ndarray, height: float = 1.5, wall: float = 8.0) -> np.ndarray:
    """The pooled flow (GH, GW, 2) of a camera moving by x_now = r x_before + t over the floor and a wall."""
    ys = (np.arange(GH) + 0.5) * H / GH - 0.5
    xs = (np.arange(GW) + 0.5) * W / GW - 0.5
    p0 = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
    rays = np.linalg.solve(K, np.concatenate([p0, np.ones((len(p0), 1))], axis=1).T).T
    depth = np.where(rays[:, 1] > 1e-3, height / np.maximum(rays[:, 1], 1e-9), wall)  # floor below, else wall
    depth = np.minimum(depth, wall)
    x1 = (rays * depth[:, None]) @ r.T + t
    p1 = (x1 @ K.T)[:, :2] / (x1 @ K.T)[:, 2:3]
    return (p1 - p0).reshape(GH, GW, 2)


def _turn(deg: float, axis: tuple[float, float, float]) -> np.ndarray:
    return cv2.Rodrigues(np.radians(deg) * np.asarray(axis, dtype=np.float64))[0]


def test_rotation_and_speed_come_back_from_a_known_motion() -> None:
    r = _turn(1.5, (0.2, 1.0, 0.1))  # a head turning 45 deg/s at 30 Hz
    t = np.array([0.01, -0.005, -0.045])  # walking 1.4 m/s (forward is +z: the scene comes toward the camera)
    motion = camera_motion(_flow(r, t), K, W, H, height_m=1.5)
    assert motion is not None and motion.inliers > 300 and motion.floor_cells > 100
    assert rotation_angle_deg(motion.rotation @ r.T) < 0.1
    np.testing.assert_allclose(motion.translation, t, atol=0.004)
    # a still camera (no cell moves) gives nothing, not a guess
    assert camera_motion(np.zeros((GH, GW, 2)), K, W, H) is None


def test_errors_against_the_truth_are_per_second() -> None:
    steps, dt = 6, 1 / 30
    turn, move = _turn(1.0, (0.0, 1.0, 0.0)), np.array([0.0, 0.0, -0.04])
    ext = [np.eye(4)]
    ext[0][:3, 3] = [0.0, 1.5, 0.0]  # world -> optical: the world's origin 1.5 m below the camera... in y
    # the world as the camera's first frame, z up: world (x, y, z) -> optical (x, -z, y) at height 1.5
    base = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    ext[0][:3, :3] = base
    ext[0][:3, 3] = base @ -np.array([0.0, 0.0, 1.5])
    for _ in range(steps - 1):
        nxt = np.eye(4)
        nxt[:3, :3] = turn @ ext[-1][:3, :3]
        nxt[:3, 3] = turn @ ext[-1][:3, 3] + move
        ext.append(nxt)
    stamps = (np.arange(steps) * dt * 1e9).astype(np.int64)
    flows = [(int(stamps[i]), int(stamps[i - 1]), _flow(turn, move), W, H) for i in range(1, steps)]
    out = motion_errors(flows, stamps, np.array(ext), K)
    assert out["frames"] == steps - 1 and out["no_motion_frames"] == 0 and out["floor_frames"] == steps - 1
    assert abs(out["angular_speed_deg_s"] - 30.0) < 1e-6 and abs(out["speed_m_s"] - 1.2) < 1e-6
    assert out["rotation_error_deg_s"] < 3.0 and out["speed_error_m_s"] < 0.1 and out["direction_error_deg"] < 5.0
