"""Looking at a bag's HumanPose stream: an MP4 or a PNG contact sheet, and optionally Rerun logging.

Each frame shows the pose rendered by MuJoCo (the humanoid on a plain floor, from the scene's
tracking `side` camera) and, when the bag has one, the camera image of the same instant with the
2D keypoints of `/<cam>/keypoints` drawn on it. MP4 uses OpenCV's `mp4v` codec: the only MPEG-4
one opencv-contrib-python-headless 5.1 writes here (`avc1`/H.264 has no encoder in its FFmpeg).
"""

from __future__ import annotations

import bisect
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.bag import BagReader
from physpose.viewer.errors import ViewError

__all__ = ["PoseFrame", "ViewError", "ViewOptions", "read_bag", "render_frames", "write_mp4", "write_sheet"]

POSE_TYPE = "physpose_msgs/msg/HumanPose"
Image = NDArray[np.uint8]


@dataclass(frozen=True)
class ViewOptions:
    pose_topic: str = "/human_pose"
    camera: str | None = "auto"  # namespace of the image beside the pose (cam0, ego), None for none
    width: int = 320
    height: int = 240
    every: int = 1  # keep every n-th pose (MP4)
    tiles: int = 12  # frames on a contact sheet
    columns: int = 4
    truth_topic: str | None = None  # a HumanPose topic of ground truth, rendered as a third panel
    ground: str | None = None  # the camera's ground-plane YAML: the estimate's bodies drawn on the image


@dataclass
class PoseFrame:
    stamp_ns: int
    qpos: NDArray[np.float64]
    body_positions: NDArray[np.float64]
    body_names: list[str]
    fail_safe: bool
    image: Image | None = None  # BGR
    keypoints: NDArray[np.float32] | None = None  # (people, K, 3)
    extras: dict[str, Any] = field(default_factory=dict)
    truth_qpos: NDArray[np.float64] | None = None
    overlay: NDArray[np.float64] | None = None  # the bodies' pixels in the image (B, 2), NaN where not in view


def _image_topic(topics: dict[str, str], cam: str) -> str | None:
    for suffix in ("/image_raw/compressed", "/image_raw"):
        if f"/{cam}{suffix}" in topics:
            return f"/{cam}{suffix}"
    return None


def read_bag(path: str | Path, options: ViewOptions) -> tuple[list[PoseFrame], str | None]:
    """The poses of the bag, each with the latest image (and keypoints) at or before its stamp."""
    from physpose.interfaces import deserialize, ns_from_time, to_cv

    try:
        reader = BagReader(path)
    except Exception as err:
        raise ViewError(f"cannot open bag {path}: {err}") from err
    with reader:
        topics = {t: i.type_name for t, i in reader.topics.items()}
        if topics.get(options.pose_topic) != POSE_TYPE:
            have = ", ".join(sorted(topics)) or "none"
            raise ViewError(f"{path} has no {options.pose_topic} ({POSE_TYPE}) topic (topics: {have})")
        cam = options.camera
        if cam == "auto":
            cam = next((c for c in ("cam0", "ego") if _image_topic(topics, c)), None)
        image_topic = _image_topic(topics, cam) if cam else None
        if cam and image_topic is None:
            raise ViewError(f"{path} has no image topic for camera {cam!r} (/{cam}/image_raw[/compressed])")
        kp_topic = f"/{cam}/keypoints" if cam and f"/{cam}/keypoints" in topics else None
        info_topic = f"/{cam}/camera_info" if cam and f"/{cam}/camera_info" in topics else None
        truth = options.truth_topic
        if truth and topics.get(truth) != POSE_TYPE:
            raise ViewError(f"{path} has no {truth} ({POSE_TYPE}) topic for the ground truth")
        if options.ground and info_topic is None:
            raise ViewError(f"{path}: --ground needs /{cam}/camera_info in the bag")
        wanted = [options.pose_topic] + [t for t in (image_topic, kp_topic, info_topic, truth) if t]
        frames: list[PoseFrame] = []
        images: list[tuple[int, Image]] = []
        keypoints: list[tuple[int, NDArray[np.float32]]] = []
        truths: dict[int, NDArray[np.float64]] = {}
        calibration: Any = None
        for m in reader.messages(wanted):
            msg = deserialize(m.data, m.type_name)
            stamp = m.log_time_ns
            if m.topic == options.pose_topic:
                frames.append(
                    PoseFrame(
                        stamp,
                        np.array(msg.qpos, dtype=np.float64),
                        np.array(msg.body_positions, dtype=np.float64).reshape(-1, 3),
                        list(msg.body_names),
                        bool(msg.fail_safe),
                    )
                )
            elif m.topic == image_topic:
                img = to_cv(msg, "bgr8")
                images.append((stamp, np.asarray(img, dtype=np.uint8)))
            elif m.topic == info_topic and calibration is None:
                from physpose.calibration import calibration_from_camera_info

                calibration = calibration_from_camera_info(msg)
            elif m.topic == truth and m.topic != options.pose_topic:
                truths[ns_from_time(msg.header.stamp)] = np.array(msg.qpos, dtype=np.float64)
            elif m.topic == kp_topic:
                kps = np.array(msg.keypoints, dtype=np.float32).reshape(int(msg.num_people), len(msg.keypoint_names), 3)
                keypoints.append((stamp, kps))
            if m.topic == options.pose_topic and truth:
                frames[-1].extras["header_ns"] = ns_from_time(msg.header.stamp)
    if not frames:
        raise ViewError(f"{path}: {options.pose_topic} holds no messages")
    if truth:
        for f in frames:
            f.truth_qpos = truths.get(f.extras.get("header_ns", -1))
    if options.ground:
        from physpose.calibration.ground import ground_to_pixel, read_ground

        try:
            plane = read_ground(options.ground)
        except Exception as err:
            raise ViewError(f"--ground {options.ground}: {err}") from err
        for f in frames:
            f.overlay = ground_to_pixel(plane, calibration, f.body_positions)
    for items, attr in ((images, "image"), (keypoints, "keypoints")):
        stamps = [s for s, _ in items]
        for f in frames:
            i = bisect.bisect_right(stamps, f.stamp_ns) - 1
            if i >= 0:
                setattr(f, attr, items[i][1])
    return frames, cam


class _PoseRenderer:
    """The humanoid of a HumanPose on the plain floor scene, from its tracking `side` camera."""

    def __init__(self, width: int, height: int) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        from physpose.humanoid.model import Humanoid
        from physpose.sim.render import make_renderer

        self.h = Humanoid()
        self.model = self.h.model
        self.model.vis.global_.offwidth = max(width, int(self.model.vis.global_.offwidth))
        self.model.vis.global_.offheight = max(height, int(self.model.vis.global_.offheight))
        self.data = mujoco.MjData(self.model)
        self.renderer = make_renderer(self.model, height, width)
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self.cam = self.model.camera("side").id

    def render(self, qpos: NDArray[np.float64]) -> Image:
        if qpos.shape[0] != self.model.nq:
            raise ViewError(f"HumanPose qpos has {qpos.shape[0]} values; the humanoid has nq {self.model.nq}")
        self.data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self.data)
        for _ in range(2):  # twice: the floor is laid out around the previous update's camera
            self.renderer.update_scene(self.data, camera=self.cam)
        rgb = np.asarray(self.renderer.render(), dtype=np.uint8)
        return np.ascontiguousarray(rgb[..., ::-1])

    def close(self) -> None:
        self.renderer.close()


def _draw_keypoints(img: Image, kps: NDArray[np.float32] | None) -> Image:
    out = img.copy()
    if kps is None:
        return out
    for person in kps:
        for u, v, c in person:
            if c > 0:
                cv2.circle(out, (round(float(u)), round(float(v))), 2, (0, 0, 255), -1, cv2.LINE_AA)
    return out


OVERLAY_BGR = (0, 255, 0)  # the estimate's bodies and bones drawn on the camera image


def _draw_overlay(img: Image, frame: PoseFrame) -> Image:
    if frame.overlay is None:
        return img
    from physpose.viewer.skeleton import bones

    px = frame.overlay
    for a, b in bones(frame.body_names):
        if np.isfinite(px[[a, b]]).all():
            p, q = (round(float(v)) for v in px[a]), (round(float(v)) for v in px[b])
            cv2.line(img, tuple(p), tuple(q), OVERLAY_BGR, 1, cv2.LINE_AA)  # type: ignore[arg-type]
    for u, v in px:
        if np.isfinite([u, v]).all():
            cv2.circle(img, (round(float(u)), round(float(v))), 2, OVERLAY_BGR, -1, cv2.LINE_AA)
    return img


def _compose(frame: PoseFrame, pose_img: Image, width: int, height: int, truth_img: Image | None = None) -> Image:
    panels = [pose_img] + ([truth_img] if truth_img is not None else [])
    if frame.image is not None:
        img = _draw_overlay(_draw_keypoints(frame.image, frame.keypoints), frame)
        if img.shape[:2] != (height, width):
            img = np.asarray(cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA), np.uint8)
        if img.ndim == 2:
            img = np.asarray(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), np.uint8)
        panels.append(img)
    out = np.ascontiguousarray(np.hstack(panels))
    label = f"t {frame.stamp_ns / 1e9:7.2f} s" + ("  RESET" if frame.fail_safe else "")
    cv2.putText(out, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def render_frames(frames: list[PoseFrame], options: ViewOptions) -> Iterator[Image]:
    renderer = _PoseRenderer(options.width, options.height)
    blank = np.zeros((options.height, options.width, 3), np.uint8)
    try:
        for f in frames:
            truth = None
            if options.truth_topic:
                truth = renderer.render(f.truth_qpos) if f.truth_qpos is not None else blank
            yield _compose(f, renderer.render(f.qpos), options.width, options.height, truth)
    finally:
        renderer.close()


def _progress(done: int, total: int) -> None:
    if done % 30 == 0 or done == total:
        end = "\n" if done == total else ""
        print(f"\r[view] {done}/{total} frames", end=end, file=sys.stderr, flush=True)


def write_mp4(frames: list[PoseFrame], output: str | Path, options: ViewOptions) -> int:
    """Writes every `options.every`-th frame at the bag's rate; returns the number written."""
    kept = frames[:: max(1, options.every)]
    if len(kept) > 1:
        dt = np.median(np.diff([f.stamp_ns for f in kept])) / 1e9
        fps = float(1.0 / dt) if dt > 0 else 30.0
    else:
        fps = 30.0
    writer: cv2.VideoWriter | None = None
    n = 0
    try:
        for img in render_frames(kept, options):
            if writer is None:
                size = (img.shape[1], img.shape[0])
                writer = cv2.VideoWriter(str(output), cv2.VideoWriter.fourcc(*"mp4v"), fps, size)
                if not writer.isOpened():
                    raise ViewError(f"cannot write {output} (OpenCV's mp4v writer did not open)")
            writer.write(img)
            n += 1
            _progress(n, len(kept))
    finally:
        if writer is not None:
            writer.release()
    return n


def write_sheet(frames: list[PoseFrame], output: str | Path, options: ViewOptions) -> int:
    """A PNG grid of `options.tiles` frames spread evenly over the bag; returns the number of tiles."""
    count = min(options.tiles, len(frames))
    picks = [frames[i] for i in np.linspace(0, len(frames) - 1, count).round().astype(int)]
    tiles = list(render_frames(picks, options))
    cols = min(options.columns, len(tiles))
    rows = -(-len(tiles) // cols)
    th, tw = tiles[0].shape[:2]
    sheet = np.zeros((rows * th, cols * tw, 3), np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        sheet[r * th : (r + 1) * th, c * tw : (c + 1) * tw] = tile
    if not cv2.imwrite(str(output), sheet):
        raise ViewError(f"cannot write {output}")
    return len(tiles)
