"""The egocentric sequences EgoPose trains and is evaluated on, rendered by physpose.sim.

Each sequence is a motion (a clip, its mirror image, a loop of a short clip, or a concatenation of
pieces of clips blended into one another) that the expert follows physically in a randomized room while
the head camera records it, with the flow computed by the optical_flow node's own code from the JPEG
images the bag holds (`GenerateOptions(flow=True)`). The clips come from the motion library's fixed
split (physpose.humanoid.dataset): walking and turning only, the motions the expert follows within the
residual bound (models/humanoid/README.md).
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "EGO_SEQUENCES",
    "EgoSequence",
    "SequenceSpec",
    "build_motion",
    "content_hash",
    "generate_sequences",
    "load_sequence",
    "motion_from_file",
]

Array = NDArray[np.float64]

# the locomotion clips of each split of the library (a clip's mirror shares its split)
_TRAIN_PIECES = (
    "deepmimic/humanoid3d_walk",
    "walker/0walk_forward",
    "walker/turn_left0",
    "deepmimic/humanoid3d_stealthy_walk",
)


@dataclass(frozen=True)
class SequenceSpec:
    """One rendered sequence: `clips` are (clip key, mirrored) pieces; one piece is used whole (looped
    when short), several are cut into 2-4 s pieces and concatenated. `seed` seeds the room and the cuts."""

    name: str
    clips: tuple[tuple[str, bool], ...]
    seconds: float
    seed: int
    quality: int = 80
    speed: float = 1.0  # the motion played this much faster (resampled: a new motion, not a new render)


def _one(
    key: str, seconds: float, seed: int, mirror: bool = False, quality: int = 80, speed: float = 1.0
) -> SequenceSpec:
    stem = key.rsplit("/", 1)[-1].removeprefix("humanoid3d_")
    name = f"{stem}{'_mirror' if mirror else ''}{f'_x{speed:g}' if speed != 1.0 else ''}"
    return SequenceSpec(name, ((key, mirror),), seconds, seed, quality, speed)


def _mix(name: str, seconds: float, seed: int, quality: int) -> SequenceSpec:
    pieces = tuple((key, m) for key in _TRAIN_PIECES for m in (False, True))
    return SequenceSpec(name, pieces, seconds, seed, quality)


EGO_SEQUENCES: dict[str, tuple[SequenceSpec, ...]] = {
    "train": (
        _one("deepmimic/long/humanoid3d_long_walk1", 32.0, 11, quality=70),
        _one("deepmimic/long/humanoid3d_long_walk1_mirror", 32.0, 12, quality=85),
        _one("deepmimic/long/humanoid3d_stealthy_walk0", 60.0, 13, quality=75),
        _one("deepmimic/humanoid3d_walk", 12.0, 14, quality=70),
        _one("deepmimic/humanoid3d_walk", 12.0, 15, mirror=True, quality=90),
        _one("deepmimic/humanoid3d_stealthy_walk", 12.0, 16, quality=80),
        _one("deepmimic/humanoid3d_stealthy_walk", 12.0, 17, mirror=True, quality=65),
        _one("walker/0walk_forward", 12.0, 18, quality=75),
        _one("walker/0walk_forward", 12.0, 19, mirror=True, quality=85),
        _one("walker/turn_left0", 12.0, 20, quality=70),
        _one("walker/turn_left0", 12.0, 21, mirror=True, quality=80),
        _mix("mix_a", 30.0, 22, 70),
        _mix("mix_b", 30.0, 23, 80),
        _mix("mix_c", 30.0, 24, 90),
        # faster and slower: the same clips resampled, in other rooms
        _one("deepmimic/long/humanoid3d_long_walk1", 24.0, 51, quality=80, speed=1.2),
        _one("deepmimic/long/humanoid3d_long_walk1_mirror", 24.0, 52, quality=70, speed=0.85),
        _one("deepmimic/long/humanoid3d_stealthy_walk0", 40.0, 53, quality=85, speed=1.25),
        _one("deepmimic/humanoid3d_walk", 12.0, 54, quality=75, speed=1.2),
        _one("deepmimic/humanoid3d_walk", 12.0, 55, mirror=True, quality=80, speed=0.85),
        _one("walker/0walk_forward", 12.0, 56, quality=70, speed=1.15),
        _one("walker/turn_left0", 12.0, 57, quality=85, speed=0.9),
        _one("walker/turn_left0", 12.0, 58, mirror=True, quality=75, speed=1.15),
        _mix("mix_d", 30.0, 59, 75),
        _mix("mix_e", 30.0, 60, 85),
    ),
    "val": (
        _one("deepmimic/long/humanoid3d_stealthy_walk1", 30.0, 31, quality=70),
        _one("walker/turn_left1", 12.0, 32, quality=80),
        _one("walker/turn_left1", 12.0, 33, mirror=True, quality=70),
    ),
    "test": (
        _one("deepmimic/long/humanoid3d_long_walk2", 24.0, 41, quality=70),
        _one("deepmimic/long/humanoid3d_long_walk2_mirror", 24.0, 42, quality=80),
        _one("walker/turn_right0", 12.0, 43, quality=70),
        _one("walker/turn_right0", 12.0, 44, mirror=True, quality=80),
    ),
}


def motion_from_file(path: str, seconds: float) -> SequenceSpec:
    """A sequence of any motion file or clip name (the eval command's `--motions`)."""
    return SequenceSpec(Path(path).stem, ((path, False),), seconds, 0)


def build_motion(spec: SequenceSpec, data: str | None = None):  # type: ignore[no-untyped-def]
    """The spec's Motion on the nominal humanoid at 30 Hz."""
    from dataclasses import replace

    from physpose.humanoid.model import Humanoid
    from physpose.humanoid.motion import finite_difference_qvel
    from physpose.humanoid.retarget import concatenate, loop, mirror, resample
    from physpose.sim.generate import load_motion

    h = Humanoid()
    fps = 1.0 / h.control_dt
    rng = np.random.default_rng(spec.seed)

    def clip(key: str, flip: bool):  # type: ignore[no-untyped-def]
        mo = load_motion(key, h, fps, data)
        if spec.speed != 1.0:  # sampled at fps / speed, played at fps
            mo = replace(resample(mo, h, fps / spec.speed), fps=fps)
            mo = replace(mo, qvel=finite_difference_qvel(h.model, mo.qpos, 1.0 / fps))
        return mirror(mo, h) if flip else mo

    if len(spec.clips) == 1:
        mo = clip(*spec.clips[0])
        if mo.loop and mo.duration < spec.seconds:
            mo = loop(mo, h, int(np.ceil(spec.seconds / max(mo.duration, 1e-3))) + 1)
        return mo
    pieces, total = [], 0.0
    while total < spec.seconds + 1.0:
        key, flip = spec.clips[int(rng.integers(len(spec.clips)))]
        mo = clip(key, flip)
        length = float(rng.uniform(2.0, 4.0))
        if mo.loop and mo.duration < length + 0.1:
            mo = loop(mo, h, int(np.ceil((length + 0.1) / max(mo.duration, 1e-3))) + 1)
        start = int(rng.integers(0, max(1, mo.num_frames - round(length * fps))))
        pieces.append(mo.window(start, start + round(length * fps) + 1))
        total += length
    return replace(concatenate(pieces, h, blend_s=0.5), name=spec.name)


def _generate_one(args: tuple[SequenceSpec, str, str | None]) -> str:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from physpose.sim.generate import GenerateOptions, generate

    spec, out_dir, data = args
    out = Path(out_dir) / f"{spec.name}.mcap"
    opts = GenerateOptions(
        motion=spec.name,
        cameras=("ego",),
        seconds=spec.seconds,
        seed=spec.seed,
        jpeg_quality=spec.quality,
        flow=True,
        data=data,
        overwrite=True,
    )
    generate(opts, out, progress=None, motion=build_motion(spec, data))
    return str(out.with_suffix(".npz"))


def generate_sequences(
    specs: Sequence[SequenceSpec],
    out_dir: str | Path,
    *,
    data: str | None = None,
    jobs: int = 2,
    progress: Callable[[int, int, str], None] | None = None,
) -> list[Path]:
    """Renders every spec whose arrays are not in `out_dir` yet (in `jobs` processes); their .npz paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    todo = [s for s in specs if not (out / f"{s.name}.npz").is_file()]
    done = 0
    if todo:
        # spawned, not forked: a fork of a process with threads (Zenoh, onnxruntime) can deadlock
        with ProcessPoolExecutor(max(1, jobs), mp_context=multiprocessing.get_context("spawn")) as pool:
            for path in pool.map(_generate_one, [(s, str(out), data) for s in todo]):
                done += 1
                if progress is not None:
                    progress(done, len(todo), path)
    return [out / f"{s.name}.npz" for s in specs]


@dataclass
class EgoSequence:
    """The arrays of one rendered sequence that EgoPose uses (see physpose.sim.generate.ARRAYS_DOC)."""

    name: str
    flow: NDArray[np.float32]  # (T, gh, gw, 2)
    flow_valid: NDArray[np.bool_]
    qpos: Array
    qvel: Array
    features: Array
    resets: NDArray[np.bool_]
    failing: NDArray[np.bool_]
    body_positions: Array
    hash: str = ""
    segments: list[tuple[int, int]] = field(default_factory=list)  # [start, stop) stretches without a reset

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])


def content_hash(arrays: dict[str, NDArray[np.generic]]) -> str:
    """sha256 over the arrays' bytes (the .npz container itself carries time stamps)."""
    h = hashlib.sha256()
    for key in sorted(arrays):
        h.update(key.encode())
        h.update(np.ascontiguousarray(arrays[key]).tobytes())
    return h.hexdigest()


def load_sequence(path: str | Path) -> EgoSequence:
    keys = ("ego_flow", "ego_flow_valid", "qpos", "qvel", "features", "resets", "failing", "body_positions")
    with np.load(path, allow_pickle=False) as f:
        missing = [k for k in keys if k not in f]
        if missing:
            raise ValueError(f"{path}: not an ego sequence with flow (missing {', '.join(missing)})")
        a = {k: np.asarray(f[k]) for k in keys}
    seq = EgoSequence(
        Path(path).stem,
        a["ego_flow"].astype(np.float32),
        a["ego_flow_valid"].astype(bool),
        a["qpos"],
        a["qvel"],
        a["features"],
        a["resets"].astype(bool),
        a["failing"].astype(bool),
        a["body_positions"],
        content_hash(a),
    )
    # stretches between resets, without failing frames (not physical ground truth)
    bad = seq.resets | seq.failing
    start = 0
    for k in range(1, seq.num_frames + 1):
        if k == seq.num_frames or bad[k]:
            if k - start >= 2:
                seq.segments.append((start, k))
            start = k + 1 if k < seq.num_frames and seq.failing[k] else k
    return seq
