"""SimPoE's training and selection data: third-person views of the humanoid following motion clips.

Each sequence is one motion (physpose.egopose.sequences.SequenceSpec: the training split's clips, mirrored,
sped up and slowed down, concatenated) followed physically by the expert (`physpose sim generate` with
`render=False`: the physics and the cameras, no images), seen by `cameras` third-person cameras whose
placement the seed randomises (physpose.sim.world). What a view holds is what the estimator gets at run
time: the camera's calibration and ground plane and the exact 2D projection of the keypoints (the
training adds the detector-like noise of physpose.simpoe.noise), in two layouts per camera: the generator's
18 `kp_*` sites, and COCO-17 (BlazePose's layout: the points of physpose.humanoid.keypoint_points.COCO_POINTS
on the simulated humanoid), so that the policy sees both kinds of input it gets at run time.
"""

from __future__ import annotations

import json
import multiprocessing
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from physpose.calibration import CameraCalibration
from physpose.calibration.ground import GroundPlane
from physpose.egopose.sequences import SequenceSpec, content_hash
from physpose.simpoe.kinfit import ground_from_extrinsics

__all__ = ["BodySequence", "BodyView", "coco17_keypoints", "generate_body_sequences", "load_body_sequence"]

Array = NDArray[np.float64]


@dataclass
class BodyView:
    camera: str
    calibration: CameraCalibration
    ground: GroundPlane
    keypoints: Array  # (T, K, 3): u, v, visible (the exact projection)
    names: list[str]  # the keypoints' names (K)


@dataclass
class BodySequence:
    name: str
    stamps_ns: NDArray[np.int64]
    qpos: Array
    qvel: Array
    body_positions: Array  # (T, 15, 3)
    failing: NDArray[np.bool_]
    resets: NDArray[np.bool_]
    keypoint_names: list[str]
    views: list[BodyView] = field(default_factory=list)
    hash: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])

    def segments(self, minimum: int = 2) -> list[tuple[int, int]]:
        """[start, stop) stretches without a reset or a failing frame."""
        bad = self.resets | self.failing
        out, start = [], 0
        for k in range(1, self.num_frames + 1):
            if k == self.num_frames or bad[k]:
                if k - start >= minimum:
                    out.append((start, k))
                start = k + 1 if k < self.num_frames and self.failing[k] else k
        return out


def _generate_one(args: tuple[SequenceSpec, str, str | None, int, int]) -> str:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from physpose.egopose.sequences import build_motion
    from physpose.sim.generate import GenerateOptions, generate

    spec, out_dir, data, cameras, seed = args
    out = Path(out_dir) / f"{spec.name}.mcap"
    opts = GenerateOptions(
        motion=spec.name,
        cameras=("third",),
        third_cameras=cameras,
        seconds=spec.seconds,
        seed=seed,
        data=data,
        render=False,
        overwrite=True,
    )
    generate(opts, out, progress=None, motion=build_motion(spec, data))
    return str(out.with_suffix(".npz"))


def generate_body_sequences(
    specs: Sequence[SequenceSpec],
    out_dir: str | Path,
    *,
    cameras: int = 2,
    seed_offset: int = 5000,
    data: str | None = None,
    jobs: int = 2,
    progress: Callable[[int, int, str], None] | None = None,
) -> list[Path]:
    """Simulates every spec whose arrays are not in `out_dir` yet (in `jobs` processes); their .npz paths.
    The cameras' seed is `seed_offset` + the spec's seed."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    todo = [s for s in specs if not (out / f"{s.name}.npz").is_file()]
    if todo:
        # spawned, not forked: a fork of a process with threads (onnxruntime) can deadlock
        with ProcessPoolExecutor(max(1, jobs), mp_context=multiprocessing.get_context("spawn")) as pool:
            args = [(s, str(out), data, cameras, seed_offset + s.seed) for s in todo]
            for done, path in enumerate(pool.map(_generate_one, args), 1):
                if progress is not None:
                    progress(done, len(todo), path)
    return [out / f"{s.name}.npz" for s in specs]


def coco17_keypoints(qpos: Array, extrinsics: Array, k: Array, width: int, height: int) -> Array:
    """(T, 17, 3) COCO-17 keypoints (u, v, visible) of the humanoid at qpos, seen by a camera."""
    import mujoco

    from physpose.humanoid.keypoint_points import keypoint_points
    from physpose.humanoid.model import Humanoid
    from physpose.keypoints.skeleton import COCO_17
    from physpose.sim.cameras import project

    h = Humanoid()
    points = keypoint_points(h, list(COCO_17))
    d = mujoco.MjData(h.model)
    out = np.zeros((len(qpos), len(COCO_17), 3))
    for t, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(h.model, d)
        uv, z = project(points.world(d), extrinsics[t], k)
        inside = (z > 0.05) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= width - 0.5) & (uv[:, 1] >= -0.5)
        inside &= uv[:, 1] <= height - 0.5
        out[t, :, :2] = np.where(z[:, None] > 0.05, uv, 0.0)
        out[t, :, 2] = inside
    return out


def load_body_sequence(path: str | Path, coco17: bool = True) -> BodySequence:
    """The arrays of a generated third-person sequence (a ValueError names what is missing); with `coco17`,
    each camera gives a second view with the COCO-17 layout."""
    keys = ("stamps_ns", "qpos", "qvel", "body_positions", "failing", "resets", "keypoint_names", "cameras")
    with np.load(path, allow_pickle=False) as f:
        missing = [k for k in keys if k not in f]
        if missing:
            raise ValueError(f"{path}: not a generated sequence (missing {', '.join(missing)})")
        a = {k: np.asarray(f[k]) for k in f.files if k != "meta_json"}
        options = json.loads(str(f["meta_json"]))["options"] if "meta_json" in f else {}
    cams = [str(c) for c in a["cameras"] if str(c) != "ego"]
    if not cams:
        raise ValueError(f"{path}: no third-person camera")
    seq = BodySequence(
        Path(path).stem,
        a["stamps_ns"].astype(np.int64),
        a["qpos"],
        a["qvel"],
        a["body_positions"],
        a["failing"].astype(bool),
        a["resets"].astype(bool),
        [str(n) for n in a["keypoint_names"]],
        hash=content_hash(a),
    )
    for cam in cams:
        kp = np.asarray(a[f"{cam}_keypoints"], dtype=np.float64)
        k = np.asarray(a[f"{cam}_K"], dtype=np.float64)
        width, height = int(options.get("width", round(2 * k[0, 2]))), int(options.get("height", round(2 * k[1, 2])))
        cal = CameraCalibration(width, height, k, np.zeros(5), camera_name=cam)
        ext = np.asarray(a[f"{cam}_extrinsics"], dtype=np.float64)
        ground = ground_from_extrinsics(ext[0])
        seq.views.append(BodyView(cam, cal, ground, kp, seq.keypoint_names))
        if coco17:
            from physpose.keypoints.skeleton import COCO_17

            coco = coco17_keypoints(seq.qpos, ext, k, width, height)
            seq.views.append(BodyView(f"{cam}_coco17", cal, ground, coco, list(COCO_17)))
    return seq
