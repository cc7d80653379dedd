"""The README's vision launch on a video file: camera → optical flow → keypoints in one container."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import cv2
from tiny_models import draw_people, heatmap_model, person_at, pose_card, save

ROOT = Path(__file__).resolve().parents[2]


def write_walk_video(path: Path, frames: int = 90) -> Path:
    """A person of grey dots walking across a 640x480 MJPG video at 30 frames/s."""
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 30.0, (640, 480))
    assert writer.isOpened()
    for i in range(frames):
        rgb = draw_people(480, 640, [person_at(120 + 3 * i, 100)])
        writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def test_camera_flow_and_keypoints_on_a_video(processes: Any, zenoh_endpoint: str, tmp_path: Path) -> None:
    video = write_walk_video(tmp_path / "walk.avi")
    model = save(heatmap_model(), tmp_path, "pose", pose_card({"type": "heatmap"}))
    result = processes.run(
        "launch",
        str(ROOT / "launch" / "vision.launch.yaml"),
        f"video:={video}",
        "keypoints:=true",
        f"model:={model}",
        "report_s:=1.0",
        "--duration",
        "6",
        timeout=60,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    flows = [float(r) for r in re.findall(r"dis_fast: ([0-9.]+) flows/s", output)]
    people = [float(r) for r in re.findall(r"\] ([0-9.]+) frames/s; ms per frame", output)]
    assert flows and max(flows) > 10, output  # a 30 Hz video; the bounds only catch a stalled pipeline
    assert people and max(people) > 5, output
