"""Motion windows for diverse human motion forecasting (thesis §9.4): a past of 0.5 s (15 frames) and a future
of 2 s (60 frames) at 30 Hz of the humanoid's body joint positions, from the motion library's clips.

* Clips become humanoid qpos at 30 Hz with the library's own retargeting (physpose.humanoid.dataset /
  retarget); a looping clip shorter than a window is repeated (retarget.loop); a non-looping one that is
  too short is skipped (and listed as skipped).
* A pose is the 14 joints (body origins, physpose.humanoid.kinematics.body_positions) other than the pelvis,
  relative to the pelvis of the same frame: V = 42 values (the thesis's root-relative 3D joint positions).
  The pelvis path itself is kept apart (`root`), relative to the pelvis at the last past frame.
* Heading-normalised: every window is turned about the vertical so that the root's heading at its last past
  frame faces +x (its left is +y).
* Augmentation (training split only): the left-right mirror (retarget.mirror; a clip whose mirror is a file
  of the library is not mirrored again) and playback speeds (resampled, then read at 30 Hz).
* Splits: the library's fixed split by clip (physpose.humanoid.dataset.clip_split), so no test motion is
  trained on; val and test windows come from their splits without augmentation.

numpy only (no torch): the run-time node and the evaluation read the same windows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from physpose.forecasting.metrics import ForecastError
from physpose.humanoid.kinematics import body_positions
from physpose.humanoid.model import BODY_NAMES, Humanoid
from physpose.humanoid.motion import Motion
from physpose.humanoid.quat import yaw

__all__ = [
    "FPS",
    "FUTURE_FRAMES",
    "JOINTS",
    "LEG_COLUMNS",
    "PAST_FRAMES",
    "POSE_DIM",
    "ClipEntry",
    "MotionWindows",
    "clip_motions",
    "load_windows",
    "make_windows",
    "normalise_window",
]

FPS = 30.0
PAST_FRAMES = 15  # 0.5 s (thesis §9.5, Human3.6M setting)
FUTURE_FRAMES = 60  # 2 s
JOINTS: tuple[str, ...] = tuple(BODY_NAMES[1:])  # every body but the pelvis, relative to it
POSE_DIM = 3 * len(JOINTS)
# the pose vector's columns of the leg joints (thighs, shins, feet): J_s of controllable forecasts (§9.4.2)
LEG_COLUMNS = np.array(
    [3 * i + c for i, n in enumerate(JOINTS) if n.endswith(("thigh", "shin", "foot")) for c in range(3)], dtype=np.intp
)

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]


@dataclass(frozen=True)
class ClipEntry:
    """One clip file the windows were (or were not) cut from."""

    key: str
    path: str
    sha256: str
    split: str
    frames: int  # at 30 Hz, before looping and augmentation
    variants: tuple[str, ...] = ()  # the sequences cut into windows (mirror, speeds)
    skipped: str = ""  # why no window came from it

    def to_json(self) -> dict[str, object]:
        return {
            "key": self.key,
            "path": self.path,
            "sha256": self.sha256,
            "split": self.split,
            "frames": self.frames,
            "variants": list(self.variants),
            "skipped": self.skipped,
        }


@dataclass
class MotionWindows:
    """Windows of `past + future` frames over a few sequences: world joint positions (T_i, 15, 3) and root
    yaw (T_i,) per sequence, and `index` rows (sequence, first frame). `take` cuts and normalises them."""

    names: list[str]
    positions: list[F64]
    yaws: list[F64]
    index: NDArray[np.int64]
    past_frames: int = PAST_FRAMES
    future_frames: int = FUTURE_FRAMES
    clips: list[ClipEntry] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.index.shape[0])

    @property
    def frames(self) -> int:
        return int(sum(p.shape[0] for p in self.positions))

    def take(self, rows: NDArray[np.integer] | Sequence[int] | None = None) -> tuple[F32, F32, F32]:
        """past (n, H, V), future (n, T, V) and root path (n, H + T, 3) of windows `rows` (default all)."""
        rows = np.arange(len(self)) if rows is None else np.asarray(rows, dtype=np.int64)
        n, h, t = len(rows), self.past_frames, self.future_frames
        past = np.empty((n, h, POSE_DIM), np.float32)
        future = np.empty((n, t, POSE_DIM), np.float32)
        root = np.empty((n, h + t, 3), np.float32)
        for i, (s, a) in enumerate(self.index[rows]):
            pose, path = normalise_window(self.positions[s][a : a + h + t], float(self.yaws[s][a + h - 1]), h)
            past[i], future[i], root[i] = pose[:h], pose[h:], path
        return past, future, root


def normalise_window(positions: F64, heading: float, past_frames: int) -> tuple[F32, F32]:
    """Poses (T, V) and root path (T, 3) of world joint positions (T, 15, 3) whose root heading at frame
    `past_frames - 1` is `heading` (rad): root-relative joints and the path from that frame's pelvis, both
    turned by -heading about z (so that frame faces +x)."""
    c, s = math.cos(heading), math.sin(heading)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # v @ rot = R_z(-heading) v
    rel = (positions[:, 1:] - positions[:, :1]) @ rot
    path = (positions[:, 0] - positions[past_frames - 1, 0]) @ rot
    return rel.reshape(positions.shape[0], -1).astype(np.float32), path.astype(np.float32)


def make_windows(
    motions: Sequence[Motion],
    humanoid: Humanoid,
    stride: int,
    *,
    past_frames: int = PAST_FRAMES,
    future_frames: int = FUTURE_FRAMES,
    clips: Sequence[ClipEntry] = (),
) -> MotionWindows:
    """Every `stride`-th window of each motion at 30 Hz (motions shorter than a window give none)."""
    if stride < 1:
        raise ForecastError(f"window stride must be >= 1, got {stride}")
    need = past_frames + future_frames
    names: list[str] = []
    positions: list[F64] = []
    yaws: list[F64] = []
    index: list[NDArray[np.int64]] = []
    for mo in motions:
        if abs(mo.fps - FPS) > 1e-6:
            raise ForecastError(f"{mo.name}: motion windows need {FPS:g} Hz motions, got {mo.fps:g} Hz")
        if mo.num_frames < need:
            continue
        k = len(names)
        names.append(mo.name)
        positions.append(body_positions(humanoid, mo.qpos))
        yaws.append(np.asarray(yaw(mo.qpos[:, 3:7]), dtype=np.float64))
        starts = np.arange(0, mo.num_frames - need + 1, stride)
        index.append(np.stack([np.full(len(starts), k), starts], axis=1))
    rows = np.concatenate(index).astype(np.int64) if index else np.zeros((0, 2), np.int64)
    return MotionWindows(names, positions, yaws, rows, past_frames, future_frames, list(clips))


def _at_speed(motion: Motion, humanoid: Humanoid, speed: float) -> Motion:
    """The motion played `speed` times as fast, at 30 Hz (slerp for the root rotation, linear otherwise)."""
    from scipy.spatial.transform import Slerp

    from physpose.humanoid import quat
    from physpose.humanoid.motion import finite_difference_qvel

    if abs(speed - 1.0) < 1e-9:
        return motion
    t_in = np.arange(motion.num_frames) / FPS
    t_out = np.minimum(np.arange(0.0, t_in[-1] + 1e-9, speed / FPS), t_in[-1])
    q = np.stack([np.interp(t_out, t_in, motion.qpos[:, i]) for i in range(motion.qpos.shape[1])], axis=1)
    q[:, 3:7] = quat.from_rotation(Slerp(t_in, quat.to_rotation(motion.qpos[:, 3:7]))(t_out))
    qvel = finite_difference_qvel(humanoid.model, q, 1.0 / FPS)
    return replace(motion, name=f"{motion.name}@{speed:g}x", fps=FPS, qpos=q, qvel=qvel)


def clip_motions(
    split: str,
    humanoid: Humanoid,
    *,
    data: str | None = None,
    keys: Sequence[str] | None = None,
    files: Sequence[str] = (),
    mirror: bool = False,
    speeds: Sequence[float] = (1.0,),
    min_frames: int = PAST_FRAMES + FUTURE_FRAMES,
) -> tuple[list[Motion], list[ClipEntry]]:
    """The 30 Hz motions (with their augmented variants) of the library's `split` (or only `keys` of it), and
    of extra clip `files` (DeepMimic .txt/.json, AMP .npz), with one ClipEntry per clip file."""
    from physpose.humanoid.dataset import MotionDataset, clip_type
    from physpose.humanoid.loaders import ClipFormatError, load_clip
    from physpose.humanoid.retarget import loop, retarget
    from physpose.humanoid.retarget import mirror as mirror_motion
    from physpose.resources import data_dir, sha256_file

    if any(not (np.isfinite(s) and 0.25 <= s <= 4.0) for s in speeds):
        raise ForecastError(f"speeds must lie in [0.25, 4], got {list(speeds)}")
    sources: list[tuple[str, Path, str, bool]] = []  # key, path, split, may be mirrored
    if keys is None or keys:
        ds = MotionDataset(data_dir(data))
        infos = ds.split(split)
        if keys is not None:
            wanted = set(keys)
            infos = [c for c in infos if c.key in wanted]
            missing = wanted - {c.key for c in infos}
            if missing:
                raise ForecastError(f"no {split} clips {sorted(missing)} in {ds.root}")
        have = {c.key for c in ds.clips}
        for c in infos:
            sources.append((c.key, c.path, split, not c.key.endswith("_mirror") and f"{c.key}_mirror" not in have))
    for f in files:
        path = Path(f).expanduser()
        if not path.is_file():
            raise ForecastError(f"motion file {path} does not exist")
        sources.append((path.stem, path, split, True))
    motions: list[Motion] = []
    entries: list[ClipEntry] = []
    longest = max(speeds)
    for key, path, sp, mirrorable in sources:
        try:
            mo = retarget(load_clip(path), humanoid, fps=FPS)
        except (ClipFormatError, ValueError, KeyError, OSError) as err:
            raise ForecastError(f"cannot read motion file {path}: {err}") from err
        mo = replace(mo, name=key, kind=clip_type(path.stem))
        frames = mo.num_frames
        need = math.ceil(min_frames * longest) + 1
        if mo.num_frames < need and mo.loop and mo.num_frames >= 3:
            mo = replace(loop(mo, humanoid, math.ceil(need / (mo.num_frames - 1)) + 1), name=key)
        variants = [mo] + ([mirror_motion(mo, humanoid)] if mirror and mirrorable else [])
        kept = [v for base in variants for s in speeds if (v := _at_speed(base, humanoid, s)).num_frames >= min_frames]
        skipped = "" if kept else f"{frames} frames at 30 Hz, does not loop: shorter than a window ({min_frames})"
        entries.append(ClipEntry(key, str(path), sha256_file(path), sp, frames, tuple(v.name for v in kept), skipped))
        motions.extend(kept)
    return motions, entries


def load_windows(
    split: str,
    humanoid: Humanoid | None = None,
    *,
    data: str | None = None,
    keys: Sequence[str] | None = None,
    files: Sequence[str] = (),
    augment: bool = False,
    speeds: Sequence[float] = (0.8, 1.0, 1.2),
    stride: int = 1,
) -> MotionWindows:
    """The windows of a split (training: `augment` with mirrors and `speeds`; val/test: as recorded)."""
    h = humanoid or Humanoid()
    motions, entries = clip_motions(
        split, h, data=data, keys=keys, files=files, mirror=augment, speeds=speeds if augment else (1.0,)
    )
    windows = make_windows(motions, h, stride, clips=entries)
    if len(windows) == 0:
        raise ForecastError(f"no {split} motion windows of {PAST_FRAMES + FUTURE_FRAMES} frames in the clips given")
    return windows
