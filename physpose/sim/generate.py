"""Synthetic data: the humanoid follows a motion physically (the inverse-dynamics expert, through the
environment of physpose.humanoid.env), then the scene's cameras render what it did; everything goes into
an MCAP bag on sim time, plus an `.npz` of arrays.

Two passes: physics first (`physpose.humanoid.expert.track`: bounded residual, resets in place on a
failure), then the scene is built around the path the simulated body actually took and each step is
rendered. Ground truth (bodies, keypoints) is the forward kinematics of the recorded state, i.e. after
the last substep of the step into it.

Per 30 Hz control step k (log time = sim time = k / 30 s, starting at 0):
  /clock                              rosgraph_msgs/Clock
  /human_pose                         physpose_msgs/HumanPose (ground truth of the simulated humanoid:
                                      residual of the step into it, fail_safe on a reset, failing before one)
  /<cam>/image_raw/compressed         sensor_msgs/CompressedImage (JPEG or PNG; `raw` writes
                                      sensor_msgs/Image on /<cam>/image_raw instead)
  /<cam>/camera_info                  sensor_msgs/CameraInfo (K from MuJoCo's fovy and the size)
  /<cam>/keypoints                    physpose_msgs/Keypoints2D (the `kp_*` sites projected)
with <cam> = `ego` (the head camera) and `cam0`, `cam1`, ... (fixed third-person cameras).

The arrays file (`<bag stem>.npz`, plain arrays, loads with allow_pickle=False) holds what training
needs without decoding the bag: see `ARRAYS_DOC`.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.bag import BagWriter, Compression, WriterOptions
from physpose.calibration import camera_info_message
from physpose.errors import PhysposeError
from physpose.flow import DEFAULT_FLOW, GridFlow
from physpose.humanoid.env import Physics
from physpose.humanoid.expert import track
from physpose.humanoid.features import state_features
from physpose.humanoid.kinematics import forward_kinematics
from physpose.humanoid.model import BODY_NAMES, Humanoid
from physpose.humanoid.motion import Motion
from physpose.interfaces import (
    compress,
    decompress,
    header,
    human_pose,
    image_from_array,
    msg_class,
    ns_from_time,
    serialize,
    time_from_ns,
)
from physpose.sim.cameras import PinholeCamera, camera_extrinsics, project
from physpose.sim.render import SceneRenderer
from physpose.sim.world import EGO_CAMERA, Scene, SceneOptions, build_scene

__all__ = [
    "ARRAYS_DOC",
    "CAMERA_KINDS",
    "GenerateOptions",
    "GenerateResult",
    "SimError",
    "arrays_path",
    "fit_length",
    "generate",
    "load_motion",
]

CAMERA_KINDS = ("ego", "third")
IMAGE_FORMATS = ("jpeg", "png", "raw")

ARRAYS_DOC = {
    "stamps_ns": "(T,) int64 sim time of each step = the bag's log times",
    "qpos": "(T, nq) simulated humanoid qpos (root xyz, root quat wxyz, 28 hinges)",
    "qvel": "(T, nv) simulated qvel",
    "ref_qpos": "(T, nq) the reference the expert tracked, anchored where the body was (reference.py)",
    "ref_qvel": "(T, nv) the clip's qvel",
    "targets": "(T-1, nu) expert servo targets applied over step k -> k+1",
    "residuals": "(T-1, 6) residual root force and torque (heading frame) applied over k -> k+1 (bounded)",
    "needed": "(T-1, 6) the residual the expert asked for over k -> k+1, before the bound",
    "saturated": "(T-1,) bool: the bound cut the residual over k -> k+1",
    "residual_bound": "(2,) the bound: force (BW), torque (N m)",
    "features": "(T, 67) physpose.humanoid.features.state_features of (qpos, qvel)",
    "resets": "(T,) bool: the humanoid failed before step k and was reset onto the reference there",
    "reset_causes": "(R,) str, one per reset: head (a fall) or unstable (MuJoCo's check)",
    "failing": "(T,) bool: frames of a failing stretch before a reset (not physical ground truth)",
    "ego_flow": "(T, gh, gw, 2) float32 pooled flow into frame k as the optical_flow node computes it from the "
    "bag's images (with --flow; frame 0 and frames after a reset are zero)",
    "ego_flow_valid": "(T,) bool: ego_flow[k] is a flow (False at frame 0 and right after a reset)",
    "body_names": "(15,) str",
    "body_positions": "(T, 15, 3) world positions of the bodies",
    "keypoint_names": "(S,) str, the kp_* sites without the prefix",
    "keypoints_3d": "(T, S, 3) world positions of the keypoint sites",
    "<cam>_keypoints": "(T, S, 3) u, v (pixels, OpenCV centres at integers), visible (0/1; no occlusion test)",
    "<cam>_K": "(3, 3) intrinsics",
    "<cam>_extrinsics": "(T, 4, 4) world -> optical frame (x right, y down, z forward)",
    "cameras": "(C,) str, the <cam> names",
    "meta_json": "() str, the generation options and results as JSON",
}


class SimError(PhysposeError):
    """Bad input to the generator (motion, cameras, sizes): one message that says what to fix."""


@dataclass(frozen=True)
class GenerateOptions:
    motion: str  # a clip file (.txt/.json DeepMimic, .npz AMP) or a clip name of the shared data set
    cameras: tuple[str, ...] = CAMERA_KINDS
    seconds: float = 10.0
    seed: int = 0
    width: int = 320
    height: int = 240
    third_cameras: int = 1
    image_format: str = "jpeg"
    jpeg_quality: int = 80
    arrays: bool = True
    flow: bool = False  # also compute the ego camera's flow as the optical_flow node would (arrays only)
    render: bool = True  # False: no images (the bag holds poses only; cameras, keypoints in the arrays)
    data: str | None = None  # data folder for clip names (default: physpose.resources.data_dir)
    overwrite: bool = False


@dataclass
class GenerateResult:
    bag: Path
    arrays: Path | None
    frames: int
    rendered_frames: int
    wall_s: float
    render_s: float
    physics_s: float
    resets: int
    topics: dict[str, str] = field(default_factory=dict)
    fps: float = 30.0

    @property
    def sim_s(self) -> float:
        return (self.frames - 1) / self.fps

    @property
    def render_fps(self) -> float:
        return self.rendered_frames / self.render_s if self.render_s > 0 else float("nan")


def arrays_path(bag: str | Path) -> Path:
    return Path(bag).with_suffix(".npz")


def load_motion(name: str, humanoid: Humanoid, fps: float, data: str | None = None) -> Motion:
    """A motion from a clip file, or by clip name from the shared data set (`walk`, `amp/walk`, ...)."""
    from physpose.humanoid.loaders import ClipFormatError, load_clip
    from physpose.humanoid.retarget import retarget

    path = Path(name).expanduser()
    if path.is_file():
        try:
            return retarget(load_clip(path), humanoid, fps=fps)
        except (ClipFormatError, ValueError, KeyError, OSError) as err:
            raise SimError(f"cannot read motion file {path}: {err}") from err
    if path.suffix in (".txt", ".json", ".npz"):  # a file name, not a clip name
        raise SimError(f"motion file {path} does not exist")
    from physpose.humanoid.dataset import MotionDataset
    from physpose.resources import data_dir

    try:
        ds = MotionDataset(data_dir(data))
        return ds.motion(name, humanoid, fps=fps)
    except FileNotFoundError as err:
        raise SimError(f"motion {name!r} is not a file, and the clip library is missing: {err}") from err
    except KeyError as err:
        raise SimError(f"motion {name!r} is neither a file nor a clip name ({err.args[0]})") from err


def fit_length(motion: Motion, humanoid: Humanoid, seconds: float) -> Motion:
    """`motion` cut (a looping one repeated) to `seconds`, as a generated sequence plays it."""
    from physpose.humanoid.retarget import loop

    if seconds <= 0:
        raise SimError(f"--seconds must be positive, not {seconds}")
    n = round(seconds * motion.fps) + 1
    if motion.num_frames < n and motion.loop:
        motion = loop(motion, humanoid, int(np.ceil(n / max(motion.num_frames - 1, 1))) + 1)
    if motion.num_frames < n:
        print(
            f"[sim] {motion.name} lasts {motion.duration:.2f} s and does not loop: generating {motion.duration:.2f} s",
            file=sys.stderr,
        )
    return motion.window(0, min(n, motion.num_frames))


@dataclass
class _Camera:
    topic: str  # namespace: ego, cam0, ...
    mj_name: str
    model: PinholeCamera
    frame_id: str
    keypoints: list[NDArray[np.float32]] = field(default_factory=list)
    extrinsics: list[NDArray[np.float64]] = field(default_factory=list)


class _Messages:
    """Builds the per-step messages (rosbags dataclasses) and writes them as CDR."""

    def __init__(self, writer: BagWriter, humanoid: Humanoid, kp_names: list[str], fmt: str, quality: int) -> None:
        self.w = writer
        self.h = humanoid
        self.kp_names = kp_names
        self.fmt = fmt
        self.quality = quality
        self.Clock = msg_class("rosgraph_msgs/msg/Clock")
        self.Keypoints2D = msg_class("physpose_msgs/msg/Keypoints2D")
        writer.add_channel("/clock", "rosgraph_msgs/msg/Clock")
        writer.add_channel("/human_pose", "physpose_msgs/msg/HumanPose")

    def add_camera(self, cam: _Camera) -> None:
        if self.fmt == "raw":
            self.w.add_channel(f"/{cam.topic}/image_raw", "sensor_msgs/msg/Image")
        else:
            self.w.add_channel(f"/{cam.topic}/image_raw/compressed", "sensor_msgs/msg/CompressedImage")
        self.w.add_channel(f"/{cam.topic}/camera_info", "sensor_msgs/msg/CameraInfo")
        self.w.add_channel(f"/{cam.topic}/keypoints", "physpose_msgs/msg/Keypoints2D")

    def _write(self, topic: str, t: int, msg: Any, type_name: str) -> None:
        self.w.write(topic, t, serialize(msg, type_name))

    def clock(self, t: int) -> None:
        self._write("/clock", t, self.Clock(clock=time_from_ns(t)), "rosgraph_msgs/msg/Clock")

    def pose(
        self,
        t: int,
        qpos: NDArray[np.float64],
        qvel: NDArray[np.float64],
        bodies: NDArray[np.float64],
        residual: NDArray[np.float64],
        resets: int,
        fail_safe: bool,
        failing: bool,
    ) -> None:
        msg = human_pose(
            t,
            "world",
            list(self.h.hinge_names),
            qpos,
            qvel,
            list(BODY_NAMES),
            bodies,
            fail_safe=fail_safe,
            resets=resets,
            residual=residual,
            failing=failing,
        )
        self._write("/human_pose", t, msg, "physpose_msgs/msg/HumanPose")

    def camera_image(self, t: int, cam: _Camera, rgb: NDArray[np.uint8]) -> Any:
        """The image message of a frame, as written to the bag (what a node downstream will decode)."""
        if self.fmt == "raw":
            return image_from_array(rgb, "rgb8", t, cam.frame_id)
        return compress(rgb, "rgb8", t, cam.frame_id, fmt=self.fmt, quality=self.quality)

    def camera(self, t: int, cam: _Camera, img: Any, kps: NDArray[np.float32]) -> None:
        pm = cam.model
        if self.fmt == "raw":
            self._write(f"/{cam.topic}/image_raw", t, img, "sensor_msgs/msg/Image")
        else:
            self._write(f"/{cam.topic}/image_raw/compressed", t, img, "sensor_msgs/msg/CompressedImage")
        info = camera_info_message(pm.calibration(), pm.width, pm.height, t, cam.frame_id)
        self._write(f"/{cam.topic}/camera_info", t, info, "sensor_msgs/msg/CameraInfo")
        visible = kps[:, 2] > 0
        if visible.any():
            uv = kps[visible, :2]
            lo, hi = uv.min(axis=0), uv.max(axis=0)
            pad = 0.1 * (hi - lo) + 4.0
            box = np.array([*(lo - pad), *(hi + pad)], dtype=np.float32)
            box[[0, 2]] = box[[0, 2]].clip(0, pm.width - 1)
            box[[1, 3]] = box[[1, 3]].clip(0, pm.height - 1)
            people, flat, boxes = 1, kps.reshape(-1), box
            scores, ids = np.array([visible.mean()], np.float32), np.array([0], np.int32)
        else:
            people, flat, boxes = 0, np.zeros(0, np.float32), np.zeros(0, np.float32)
            scores, ids = np.zeros(0, np.float32), np.zeros(0, np.int32)
        msg = self.Keypoints2D(
            header=header(t, cam.frame_id),
            keypoint_names=list(self.kp_names),
            num_people=people,
            keypoints=np.ascontiguousarray(flat, dtype=np.float32),
            boxes=boxes,
            scores=scores,
            track_ids=ids,
            image_width=pm.width,
            image_height=pm.height,
        )
        self._write(f"/{cam.topic}/keypoints", t, msg, "physpose_msgs/msg/Keypoints2D")


def _keypoints(points: NDArray[np.float64], ext: NDArray[np.float64], cam: PinholeCamera) -> NDArray[np.float32]:
    uv, z = project(points, ext, cam.k)
    inside = (z > 0.05) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= cam.width - 0.5)
    inside &= (uv[:, 1] >= -0.5) & (uv[:, 1] <= cam.height - 0.5)
    uv = np.where(z[:, None] > 0.05, uv, 0.0)
    return np.concatenate([uv, inside[:, None]], axis=1).astype(np.float32)


ProgressFn = Callable[[int, int, float], None]


def _stderr_progress(done: int, total: int, fps: float) -> None:
    end = "\n" if done == total else ""
    print(f"\r[sim] {done}/{total} steps, {fps:.1f} rendered frames/s", end=end, file=sys.stderr, flush=True)


def generate(
    options: GenerateOptions,
    output: str | Path,
    *,
    progress: ProgressFn | None = _stderr_progress,
    motion: Motion | None = None,
) -> GenerateResult:
    """Runs the expert along the motion for `options.seconds`, rendering and recording every step.

    `motion` (already on the nominal humanoid at 30 Hz: mirrored, concatenated, ...) replaces loading
    `options.motion`, which then only names it.
    """
    opts = options
    unknown = [c for c in opts.cameras if c not in CAMERA_KINDS]
    if unknown or not opts.cameras:
        raise SimError(f"unknown camera kind {', '.join(unknown) or '(none)'} (choose from {', '.join(CAMERA_KINDS)})")
    if opts.image_format not in IMAGE_FORMATS:
        raise SimError(f"unknown image format {opts.image_format!r} (one of {', '.join(IMAGE_FORMATS)})")
    if opts.width < 16 or opts.height < 16 or opts.third_cameras < 1:
        raise SimError(f"bad size {opts.width}x{opts.height} or camera count {opts.third_cameras}")
    out = Path(output)
    if out.exists() and not opts.overwrite:
        raise SimError(f"{out} exists (pass --overwrite to replace it)")

    physics = Physics()
    h = physics.humanoid
    fps = 1.0 / h.control_dt
    if motion is None:
        motion = load_motion(opts.motion, h, fps, opts.data)
    elif abs(motion.fps - fps) > 1e-6 or motion.qpos.shape[1] != h.nq:
        raise SimError(f"motion {motion.name} is at {motion.fps} fps for nq {motion.qpos.shape[1]}, not {fps} / {h.nq}")
    motion = fit_length(motion, h, opts.seconds)
    t_start = time.perf_counter()
    tracked = track(physics, motion)  # the physics pass
    physics_s = time.perf_counter() - t_start
    n = motion.num_frames
    qpos, qvel = tracked.qpos, tracked.qvel
    resets = np.zeros(n, dtype=bool)
    resets[tracked.reset_frames] = True
    bodies, _, sites = forward_kinematics(h, qpos)  # ground truth after the last substep of each step
    features = np.array([state_features(h, q, v) for q, v in zip(qpos, qvel, strict=True)])

    rng = np.random.default_rng(opts.seed)
    third = opts.third_cameras if "third" in opts.cameras else 0
    scene: Scene = build_scene(
        rng, qpos[:, :2], SceneOptions(width=opts.width, height=opts.height, third_cameras=max(third, 1))
    )
    renderer = SceneRenderer(scene)
    cams: list[_Camera] = []
    names = ([("ego", EGO_CAMERA)] if "ego" in opts.cameras else []) + [(n, n) for n in scene.third_names[:third]]
    for topic, mj_name in names:
        pin = PinholeCamera.from_model(scene.model, mj_name, opts.width, opts.height)
        cams.append(_Camera(topic, mj_name, pin, f"{topic}_optical_frame"))
    cam_ids = [renderer.camera_id(c.mj_name) for c in cams]
    kp_names = [h.model.site(i).name.removeprefix("kp_") for i in h.site_ids]
    render_sites = [renderer.model.site(f"kp_{n}").id for n in kp_names]
    flow = GridFlow(DEFAULT_FLOW) if opts.flow and opts.render and "ego" in opts.cameras else None
    ego_flow = np.zeros((n, DEFAULT_FLOW.grid_height, DEFAULT_FLOW.grid_width, 2), np.float32) if flow else None
    flow_valid = np.zeros(n, dtype=bool)
    prev_frame: NDArray[np.uint8] | None = None

    stamps = np.array([round(k * 1e9 / fps) for k in range(n)], dtype=np.int64)
    render_s = 0.0
    rendered = 0
    # Chunks close by size only (not wall time): the same command gives the same file, byte for byte.
    wopts = WriterOptions(compression=Compression.ZSTD, chunk_interval_ns=None, overwrite=opts.overwrite)
    try:
        with BagWriter(out, wopts) as writer:
            msgs = _Messages(writer, h, kp_names, opts.image_format, opts.jpeg_quality)
            for cam in cams:
                msgs.add_camera(cam)
            # what made the bag, without how it was written: reruns of one command give the identical file
            made_by = {k: v for k, v in asdict(opts).items() if k != "overwrite"}
            writer.add_metadata("physpose_sim", {"options": json.dumps(made_by), "motion": motion.name})
            for k in range(n):
                t = int(stamps[k])
                msgs.clock(t)
                t0 = time.perf_counter()
                renderer.set_state(qpos[k])
                frames = []
                for cam, cid in zip(cams, cam_ids, strict=True):
                    if opts.render:
                        frames.append(renderer.render(cid))
                    ext = camera_extrinsics(renderer.data, cid)
                    cam.extrinsics.append(ext)
                    cam.keypoints.append(_keypoints(renderer.data.site_xpos[render_sites], ext, cam.model))
                render_s += time.perf_counter() - t0
                rendered += len(frames)
                for cam, rgb in zip(cams[: len(frames)], frames, strict=True):
                    img = msgs.camera_image(t, cam, rgb)
                    msgs.camera(t, cam, img, cam.keypoints[-1])
                    if flow is not None and ego_flow is not None and cam.topic == "ego":
                        decoded = img if opts.image_format == "raw" else _decoded(img)
                        frame = flow.prepare(decoded)
                        if prev_frame is not None and not resets[k]:
                            ego_flow[k] = flow.compute(prev_frame, frame)[0]
                            flow_valid[k] = True
                        prev_frame = frame
                residual = tracked.residuals[k - 1] if k > 0 else np.zeros(6)
                msgs.pose(
                    t,
                    qpos[k],
                    qvel[k],
                    bodies[k],
                    residual,
                    int(resets[: k + 1].sum()),
                    bool(resets[k]),
                    bool(tracked.failing[k]),
                )
                if progress is not None and ((k + 1) % 15 == 0 or k == n - 1):
                    progress(k + 1, n, rendered / render_s if render_s > 0 else 0.0)
            topics = dict(writer.topics)
    finally:
        renderer.close()
    wall = time.perf_counter() - t_start
    result = GenerateResult(out, None, n, rendered, wall, render_s, physics_s, int(resets.sum()), topics, fps)
    if opts.arrays:
        result.arrays = arrays_path(out)
        bound = physics.bound
        meta = {
            "options": asdict(opts),
            "motion": motion.name,
            "fps": fps,
            "frames": n,
            "resets": result.resets,
            "reset_causes": tracked.reset_causes,
            "residual_bound": [bound.force_bw, bound.torque_nm],
            "flow": asdict(DEFAULT_FLOW) if flow is not None else None,
            "scene": {"room": scene.room, "boxes": scene.boxes, "cameras": [asdict(c) for c in scene.cameras]},
            "arrays": ARRAYS_DOC,
        }
        arrays: dict[str, NDArray[Any]] = {
            "stamps_ns": stamps,
            "qpos": qpos,
            "qvel": qvel,
            "ref_qpos": tracked.ref_qpos,
            "ref_qvel": motion.qvel,
            "targets": tracked.targets,
            "residuals": tracked.residuals,
            "needed": tracked.needed,
            "saturated": tracked.saturated,
            "residual_bound": np.array([bound.force_bw, bound.torque_nm]),
            "features": features,
            "resets": resets,
            "reset_causes": np.array(tracked.reset_causes, dtype=str),
            "failing": tracked.failing,
            "body_names": np.array(BODY_NAMES),
            "body_positions": bodies,
            "keypoint_names": np.array(kp_names),
            "keypoints_3d": sites,
            "cameras": np.array([c.topic for c in cams]),
            "meta_json": np.array(json.dumps(meta)),
        }
        if ego_flow is not None:
            arrays["ego_flow"], arrays["ego_flow_valid"] = ego_flow, flow_valid
        for cam in cams:
            arrays[f"{cam.topic}_keypoints"] = np.array(cam.keypoints)
            arrays[f"{cam.topic}_K"] = cam.model.k
            arrays[f"{cam.topic}_extrinsics"] = np.array(cam.extrinsics)
        np.savez_compressed(result.arrays, **arrays)  # type: ignore[arg-type]
    return result


def _decoded(msg: Any) -> Any:
    """A CompressedImage as the image_decoder node turns it into a sensor_msgs/Image."""
    image, encoding = decompress(msg)
    return image_from_array(image, encoding, ns_from_time(msg.header.stamp), msg.header.frame_id)
