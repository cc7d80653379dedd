"""Loaders and retargeting on small synthetic clips (edge cases) and on the shared clips."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from physpose.humanoid.dataset import MotionDataset, clip_split, clip_type
from physpose.humanoid.kinematics import body_positions
from physpose.humanoid.loaders import ClipFormatError, load_amp, load_clip, load_deepmimic
from physpose.humanoid.model import BODY_NAMES, Humanoid
from physpose.humanoid.motion import finite_difference_qvel
from physpose.humanoid.retarget import concatenate, heading, loop, mirror, resample, retarget

IDENTITY = [1.0, 0.0, 0.0, 0.0]


def _deepmimic_row(dt: float, root: list[float], knee: float = 0.0, root_q: list[float] = IDENTITY) -> list[float]:
    row = [dt, *root, *root_q, *IDENTITY, *IDENTITY]  # root, chest, neck
    row += [*IDENTITY, knee, *IDENTITY, *IDENTITY, 0.0]  # right hip, knee, ankle, shoulder, elbow
    row += [*IDENTITY, knee, *IDENTITY, *IDENTITY, 0.0]
    assert len(row) == 44
    return row


def _write_deepmimic(path: Path, rows: list[list[float]], loop: str = "none") -> Path:
    path.write_text(json.dumps({"Loop": loop, "Frames": rows}))
    return path


def test_deepmimic_axes_and_knee_sign(tmp_path: Path) -> None:
    rows = [_deepmimic_row(0.05, [1.0, 0.9, 0.5], knee=-0.5), _deepmimic_row(0.0, [1.1, 0.9, 0.5], knee=-0.5)]
    clip = load_deepmimic(_write_deepmimic(tmp_path / "c.txt", rows))
    np.testing.assert_allclose(clip.root_pos[0], [1.0, -0.5, 0.9])  # Y-up (x, y, z) -> Z-up (x, -z, y)
    h = Humanoid()
    mo = retarget(clip, h, fps=30.0, ground=False)
    knee = h.model.jnt_qposadr[h.model.joint("right_knee").id]
    # DeepMimic's knee (about +z right, flexion negative) is +0.5 rad about the model's +y
    np.testing.assert_allclose(mo.qpos[:, knee], 0.5, atol=1e-9)
    # flexion moves the ankle behind the knee
    pos = body_positions(h, mo.qpos[:1])[0]
    shin, foot = BODY_NAMES.index("right_shin"), BODY_NAMES.index("right_foot")
    assert pos[foot, 0] < pos[shin, 0] - 0.15


def test_variable_frame_rate_is_resampled(tmp_path: Path) -> None:
    rows = [_deepmimic_row(dt, [0.5 * t, 0.9, 0.0]) for dt, t in [(0.1, 0.0), (0.05, 0.1), (0.15, 0.15), (0.0, 0.3)]]
    clip = load_deepmimic(_write_deepmimic(tmp_path / "v.txt", rows))
    mo = retarget(clip, Humanoid(), fps=30.0, ground=False)
    assert mo.num_frames == 10  # 0.3 s at 30 Hz, both ends
    np.testing.assert_allclose(mo.qpos[:, 0], 0.5 * np.arange(10) / 30, atol=1e-9)
    np.testing.assert_allclose(mo.qvel[:, 0], 0.5, atol=1e-9)  # finite differences of a straight walk


@pytest.mark.parametrize(
    "content",
    ['{"Frames": [[1, 2, 3]]}', "not json", '{"Loop": "wrap"}', json.dumps({"Frames": [[0.0] * 44, [0.0] * 44]})],
)
def test_bad_deepmimic_files_raise(tmp_path: Path, content: str) -> None:
    path = tmp_path / "bad.txt"
    path.write_text(content)
    with pytest.raises(ClipFormatError, match=r"bad\.txt"):
        load_deepmimic(path)


def test_amp_npz_any_node_order_and_no_pickle(tmp_path: Path) -> None:
    order = list(reversed(BODY_NAMES))
    rot = np.zeros((3, 15, 4))
    rot[..., 3] = 1.0  # x y z w identity
    r = Rotation.from_euler("XYZ", [0.1, -0.2, 0.3]).as_quat()  # x y z w
    rot[:, order.index("left_thigh")] = r
    np.savez(
        tmp_path / "a.npz",
        rotation=rot,
        root_translation=np.tile([0.0, 0.0, 1.0], (3, 1)),
        fps=np.float64(60),
        node_names=np.array(order),
    )
    h = Humanoid()
    mo = retarget(load_amp(tmp_path / "a.npz"), h, ground=False)
    adr = h.model.jnt_qposadr[h.model.joint("left_hip_x").id]
    np.testing.assert_allclose(mo.qpos[0, adr : adr + 3], [0.1, -0.2, 0.3], atol=1e-9)
    obj = tmp_path / "o.npz"
    np.savez(obj, rotation=np.array([object()], dtype=object), root_translation=np.zeros(3), fps=1.0)
    with pytest.raises(ClipFormatError):
        load_amp(obj)


def test_forward_kinematics_matches_clip_rotations(dataset: MotionDataset) -> None:
    """World rotation of each body from FK equals the product of the clip's local rotations."""
    h = Humanoid()
    raw = dataset.raw("deepmimic/humanoid3d_walk")
    mo = retarget(raw, h, fps=raw.times.size / raw.times[-1], clamp=False, ground=False)
    from physpose.humanoid.kinematics import forward_kinematics

    _, rot, _ = forward_kinematics(h, mo.qpos[:5])
    # chain pelvis -> torso -> head at frame 0, computed from the raw quaternions
    q = raw.local_rot[0][:, [1, 2, 3, 0]]
    head = Rotation.from_quat(q[0]) * Rotation.from_quat(q[1]) * Rotation.from_quat(q[2])
    np.testing.assert_allclose(rot[0, 2], head.as_matrix(), atol=1e-6)


def test_shared_clips_retarget_grounded(dataset: MotionDataset) -> None:
    h = Humanoid()
    from physpose.humanoid.kinematics import lowest_points

    for key in ("deepmimic/humanoid3d_walk", "amp/walk", "walker/turn_left0"):
        mo = dataset.motion(key, h)
        assert mo.fps == 30.0
        low = lowest_points(h, mo.qpos)
        assert low.min() > -0.002
        if key != "amp/walk":  # that take hovers 4 cm for half its frames (both feet up): kept as it is
            assert np.percentile(low, 50) < 0.01
        speed = np.linalg.norm(mo.qvel[:, :2], axis=1).mean()
        assert 0.7 < speed < 1.8


def test_loop_mirror_concatenate_resample(dataset: MotionDataset) -> None:
    h = Humanoid()
    walk = dataset.motion("deepmimic/humanoid3d_walk", h)
    looped = loop(walk, h, 3)
    assert looped.num_frames == 3 * walk.num_frames - 2
    # the seams are no bigger than the clip's own frame-to-frame changes
    jumps = np.abs(np.diff(looped.qpos[:, 7:], axis=0)).max(axis=1)
    seam = walk.num_frames - 1
    assert jumps[seam - 1 : seam + 1].max() <= np.abs(np.diff(walk.qpos[:, 7:], axis=0)).max(axis=1).max() + 1e-9
    assert looped.qpos[-1, 0] - looped.qpos[0, 0] > 2.5 * (walk.qpos[-1, 0] - walk.qpos[0, 0])
    yaw = heading(looped.qpos[:, 3:7])
    assert np.abs(np.angle(np.exp(1j * (yaw - yaw[0])))).max() < np.radians(15)  # a straight walk stays straight

    turn = loop(dataset.motion("walker/turn_left0", h), h, 4)
    total = np.degrees(np.unwrap(heading(turn.qpos[:, 3:7])))
    assert total[-1] - total[0] > 60  # a turning clip keeps turning

    m1 = mirror(walk, h)
    np.testing.assert_allclose(mirror(m1, h).qpos, walk.qpos, atol=1e-12)
    pos, pos_m = body_positions(h, walk.qpos[:3]), body_positions(h, m1.qpos[:3])
    i, j = BODY_NAMES.index("right_hand"), BODY_NAMES.index("left_hand")
    np.testing.assert_allclose(pos_m[:, j] * [1, -1, 1], pos[:, i], atol=1e-9)

    seq = concatenate([walk, dataset.motion("walker/turn_left0", h)], h, blend_s=0.3)
    assert seq.num_frames == walk.num_frames + 38 - 9
    assert np.linalg.norm(np.diff(seq.qpos[:, :2], axis=0), axis=1).max() < 0.1  # no teleport at the seam

    slow = resample(walk, h, 60.0)
    assert slow.num_frames == 2 * walk.num_frames - 1
    np.testing.assert_allclose(slow.qpos[::2, 7:], walk.qpos[:, 7:], atol=1e-9)
    np.testing.assert_allclose(finite_difference_qvel(h.model, walk.qpos, walk.dt), walk.qvel)


def test_dataset_lists_every_clip_with_a_fixed_split(dataset: MotionDataset) -> None:
    keys = {c.key for c in dataset.clips}
    assert {"deepmimic/humanoid3d_walk", "amp/walk", "walker/turn_left0"} <= keys
    assert "deepmimic/long/humanoid3d_long_walk1" in keys
    assert len(dataset.clips) >= 36
    assert {c.split for c in dataset.clips} == {"train", "val", "test"}
    for c in dataset.clips:
        assert c.duration > 0.5 and c.fps > 10
        if c.key.endswith("_mirror"):
            assert c.split == clip_split(c.key.removesuffix("_mirror"))
    assert clip_type("humanoid3d_long_walk1_mirror") == "walk" and clip_type("0walk_forward") == "walk"
    assert clip_split("someone/else") == clip_split("someone/else")
    assert load_clip(dataset.find("amp/run").path).local_rot.shape[1] == 15
