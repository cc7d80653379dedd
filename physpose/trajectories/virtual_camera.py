"""ETH/UCY walkers seen by a virtual calibrated camera: person detections as a camera pipeline makes them.

The annotated ground positions of a scene are interpolated to the camera's rate, moved into the
camera's ground frame, projected through the calibration (pinhole + ground plane) to the feet pixel,
and written as Keypoints2D boxes with pixel noise, random misses, weak detections, and optionally
one walker hidden for a while: the input the `tracker` node sees from a real camera, with the truth
known. Used by the pixels-to-forecast test and the tracker launch demo.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from physpose.bag import BagWriter
from physpose.calibration import CameraCalibration, write_camera_info
from physpose.calibration.ground import GroundPlane, ground_from_height_pitch, ground_to_pixel, write_ground
from physpose.interfaces import serialize, time_from_ns
from physpose.interfaces.messages import Header, Keypoints2D
from physpose.trajectories.eth_ucy import DT, FRAME_STEP, read_table

__all__ = ["VirtualCamera", "Walkers", "detections_bag", "walkers", "write_scene"]

Walkers = dict[int, tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]]  # id → stamps (ns), positions (T, 2)


@dataclass
class VirtualCamera:
    """A 1280×720 camera 6 m up, pitched 30° down, looking at the scene moved by `offset` (metres)."""

    calibration: CameraCalibration = field(
        default_factory=lambda: CameraCalibration(
            1280, 720, np.array([[900.0, 0, 640], [0, 900.0, 360], [0, 0, 1]]), np.zeros(5)
        )
    )
    ground: GroundPlane = field(default_factory=lambda: ground_from_height_pitch(6.0, 30.0))
    offset: tuple[float, float] = (9.0, -7.0)  # scene (world) → the camera's ground frame: a translation
    rate_hz: float = 10.0
    pixel_noise: float = 1.5
    miss_rate: float = 0.05
    weak_rate: float = 0.2  # detections given a low score (ByteTrack's second stage)
    box_height: float = 60.0


def walkers(scene: str | Path, seconds: float, camera: VirtualCamera, start_ns: int = 1_000_000_000) -> Walkers:
    """Per id: stamps and ground positions at the camera's rate, inside each annotated stretch."""
    table = read_table(scene)
    t0 = table[:, 0].min()
    table = table[table[:, 0] < t0 + seconds / DT * FRAME_STEP]
    step_ns = round(1e9 / camera.rate_hz)
    out: Walkers = {}
    for pid in np.unique(table[:, 1]).astype(int):
        rows = table[table[:, 1] == pid]
        if len(rows) < 2 or np.any(np.diff(rows[:, 0]) != FRAME_STEP):
            continue
        stamps = start_ns + ((rows[:, 0] - t0) / FRAME_STEP * DT * 1e9).astype(np.int64)
        fine = np.arange(stamps[0], stamps[-1] + 1, step_ns)
        xy = np.column_stack([np.interp(fine, stamps, rows[:, 2]), np.interp(fine, stamps, rows[:, 3])])
        out[pid] = (fine, xy + np.asarray(camera.offset))
    return out


def detections_bag(
    path: str | Path,
    truth: Walkers,
    camera: VirtualCamera,
    hidden: int | None = None,
    hidden_s: float = 0.5,
    seed: int = 0,
    topic: str = "/keypoints",
) -> Path:
    """One Keypoints2D (boxes and scores, no keypoints) per camera frame; `hidden` is occluded mid-track."""
    rng = np.random.default_rng(seed)
    calib = camera.calibration
    stamps = sorted({int(s) for st, _ in truth.values() for s in st})
    hide_from = truth[hidden][0][len(truth[hidden][0]) // 2] if hidden is not None else -1
    hide_until = hide_from + round(hidden_s * 1e9)
    header_cls, msg_cls = Header, Keypoints2D
    path = Path(path)
    with BagWriter(path) as writer:
        writer.add_channel(topic, "physpose_msgs/msg/Keypoints2D")
        for stamp in stamps:
            boxes, scores = [], []
            for pid, (st, xy) in truth.items():
                i = np.searchsorted(st, stamp)
                if i >= len(st) or st[i] != stamp:
                    continue
                if pid == hidden and hide_from <= stamp < hide_until:
                    continue
                if rng.random() < camera.miss_rate:
                    continue
                u, v = ground_to_pixel(camera.ground, calib, xy[i]) + rng.normal(0, camera.pixel_noise, 2)
                if not (0 <= u < calib.width and 0 <= v < calib.height):
                    continue
                h = camera.box_height
                boxes.append([u - h / 4, v - h, u + h / 4, v])
                scores.append(0.3 if rng.random() < camera.weak_rate else 0.9)
            msg = msg_cls(
                header=header_cls(stamp=time_from_ns(stamp), frame_id="camera_optical"),
                keypoint_names=[],
                num_people=len(boxes),
                keypoints=np.zeros(0, np.float32),
                boxes=np.asarray(boxes, np.float32).reshape(-1),
                scores=np.asarray(scores, np.float32),
                track_ids=np.zeros(0, np.int32),
                image_width=calib.width,
                image_height=calib.height,
            )
            writer.write(topic, stamp, serialize(msg))
    return path


def write_scene(
    scene: str | Path,
    output: str | Path,
    seconds: float = 60.0,
    camera: VirtualCamera | None = None,
    topic: str = "/keypoints",
) -> tuple[Path, Path, Path]:
    """A detections bag of `scene` and, beside it, the camera_info and ground YAML the tracker needs."""
    camera = camera or VirtualCamera()
    output = Path(output)
    bag = detections_bag(output, walkers(scene, seconds, camera), camera, topic=topic)
    info = write_camera_info(camera.calibration, output.with_name(output.name + ".camera.yaml"))
    ground = write_ground(camera.ground, output.with_name(output.name + ".ground.yaml"))
    return bag, info, ground
