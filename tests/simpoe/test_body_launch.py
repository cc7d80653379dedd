"""The README's body launch on the demo bag, with the bag's exact keypoints (the model is the keypoints
tests' business): player and monitor in one process, body_pose in another, poses at the camera's rate."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]


def test_body_launch_on_the_demo_bag(processes: Any, zenoh_endpoint: str) -> None:
    result = processes.run(
        "launch",
        str(ROOT / "launch" / "body.launch.yaml"),
        "blazepose:=false",
        "keypoints_topic:=/cam0/keypoints",
        "--duration",
        "8",
        timeout=120,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    rates = [float(r) for r in re.findall(r"\[body_pose\] ([0-9.]+) Hz", output)]
    errors = [float(r) for r in re.findall(r"MPJPE ([0-9.]+) mm", output)]
    assert rates and max(rates) > 10, output  # a 30 Hz bag; the bound only catches a stalled pipeline
    assert errors and min(errors) < 300, output  # the ground truth arrives and the poses are near it
