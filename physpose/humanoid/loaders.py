"""Readers for the two clip formats, into one skeleton-level representation (`RawClip`).

DeepMimic JSON is Y-up with w-x-y-z quaternions and 1-D knees and elbows; AMP `.npz` is Z-up with
x-y-z-w quaternions. Both become Z-up (x forward, y left) local rotations per body in w-x-y-z, so
retargeting is written once. AMP files are read with allow_pickle=False: a clip never runs code.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from physpose.errors import PhysposeError
from physpose.humanoid.model import BODY_NAMES
from physpose.humanoid.quat import from_rotation, to_rotation

__all__ = ["ClipFormatError", "RawClip", "load_amp", "load_clip", "load_deepmimic"]

# DeepMimic's frame row after dt and the root: (body, number of values), in file order.
_DEEPMIMIC_JOINTS: tuple[tuple[str, int], ...] = (
    ("torso", 4),
    ("head", 4),
    ("right_thigh", 4),
    ("right_shin", 1),
    ("right_foot", 4),
    ("right_upper_arm", 4),
    ("right_lower_arm", 1),
    ("left_thigh", 4),
    ("left_shin", 1),
    ("left_foot", 4),
    ("left_upper_arm", 4),
    ("left_lower_arm", 1),
)
DEEPMIMIC_WIDTH = 1 + 3 + 4 + sum(n for _, n in _DEEPMIMIC_JOINTS)  # 44
# Y-up (x forward, y up, z right) to Z-up (x forward, y left, z up): a +90 degree turn about x.
_Y_TO_Z = Rotation.from_euler("x", 90, degrees=True)


class ClipFormatError(PhysposeError, ValueError):
    """A clip file that is not a valid DeepMimic or AMP clip; the message names the file."""


@dataclass(frozen=True)
class RawClip:
    """A clip on the 15-body skeleton: Z up, x forward; quaternions w-x-y-z.

    `local_rot[:, 0]` is the root's world rotation; the others are relative to the parent body.
    `times` are seconds from the first frame (strictly increasing).
    """

    name: str
    times: NDArray[np.float64]
    root_pos: NDArray[np.float64]
    local_rot: NDArray[np.float64]  # (T, 15, 4), BODY_NAMES order
    loop: bool
    source: str


def load_deepmimic(path: str | Path) -> RawClip:
    """A DeepMimic JSON clip ({"Loop": ..., "Frames": [[44 floats], ...]})."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
        frames = np.asarray(doc["Frames"], dtype=np.float64)
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ClipFormatError(f"{path}: not a DeepMimic clip ({err})") from err
    if frames.ndim != 2 or frames.shape[1] != DEEPMIMIC_WIDTH or frames.shape[0] < 2:
        raise ClipFormatError(f"{path}: expected at least 2 frames of {DEEPMIMIC_WIDTH} values, got {frames.shape}")
    if not np.all(np.isfinite(frames)):
        raise ClipFormatError(f"{path}: non-finite values")
    dt = frames[:, 0]
    if np.any(dt[:-1] <= 0):
        raise ClipFormatError(f"{path}: frame durations must be positive (the last may be 0)")
    times = np.concatenate([[0.0], np.cumsum(dt[:-1])])
    n = frames.shape[0]
    pos_y = frames[:, 1:4]
    root_pos = np.stack([pos_y[:, 0], -pos_y[:, 2], pos_y[:, 1]], axis=1)
    rot = np.zeros((n, len(BODY_NAMES), 4))
    rot[..., 0] = 1.0
    index = {b: i for i, b in enumerate(BODY_NAMES)}

    def to_z_up(q_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
        q = q_wxyz / np.linalg.norm(q_wxyz, axis=1, keepdims=True)
        return from_rotation(_Y_TO_Z * to_rotation(q.reshape(-1, 4)) * _Y_TO_Z.inv())

    rot[:, 0] = to_z_up(frames[:, 4:8])
    col = 8
    for body, width in _DEEPMIMIC_JOINTS:
        if width == 4:
            rot[:, index[body]] = to_z_up(frames[:, col : col + 4])
        else:  # a hinge about DeepMimic's z (right), which is -y in Z-up
            half = 0.5 * frames[:, col]
            q = np.stack([np.cos(half), np.zeros(n), np.zeros(n), np.sin(half)], axis=1)
            rot[:, index[body]] = to_z_up(q)
        col += width
    loop = str(doc.get("Loop", "none")).lower() == "wrap"
    return RawClip(path.stem, times, root_pos, rot, loop, "deepmimic")


def load_amp(path: str | Path) -> RawClip:
    """An AMP motion `.npz` (rotation (T, 15, 4) x-y-z-w, root_translation, fps, node_names)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            rotation = np.asarray(f["rotation"], dtype=np.float64)
            root = np.asarray(f["root_translation"], dtype=np.float64)
            fps = float(f["fps"])
            names = [str(x) for x in f["node_names"]] if "node_names" in f.files else list(BODY_NAMES)
    except (OSError, ValueError, KeyError) as err:
        raise ClipFormatError(f"{path}: not an AMP clip ({err})") from err
    if rotation.ndim != 3 or rotation.shape[2] != 4 or root.shape != (rotation.shape[0], 3) or rotation.shape[0] < 2:
        raise ClipFormatError(f"{path}: rotation {rotation.shape} and root_translation {root.shape} do not match")
    missing = [b for b in BODY_NAMES if b not in names]
    if missing or fps <= 0 or not np.all(np.isfinite(rotation)):
        raise ClipFormatError(f"{path}: bad clip (missing bodies {missing}, fps {fps})")
    order = [names.index(b) for b in BODY_NAMES]
    q = rotation[:, order][..., [3, 0, 1, 2]]
    q /= np.linalg.norm(q, axis=2, keepdims=True)
    times = np.arange(rotation.shape[0]) / fps
    return RawClip(path.stem, times, root, q, False, "amp")


def load_clip(path: str | Path) -> RawClip:
    """Either format, by extension (.npz is AMP, anything else DeepMimic JSON)."""
    path = Path(path)
    return load_amp(path) if path.suffix == ".npz" else load_deepmimic(path)
