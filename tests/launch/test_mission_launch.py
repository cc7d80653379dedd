"""`make demo`'s graph: launch/physpose.launch.yaml on the demo bag prints the summary screen with a rate
for every output, and its summary JSON has them (the benchmark reads it)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
OUTPUTS = ("ego_pose", "body_pose", "/pose_forecast", "/trajectories", "/decision",
           "/perception/object_recognition/objects", "/people", "/humans/bodies/tracked")  # fmt: skip


def test_the_whole_mission_prints_every_output_rate(processes: Any, zenoh_endpoint: str, tmp_path: Path) -> None:
    summary = tmp_path / "summary.json"
    result = processes.run("launch", str(ROOT / "launch" / "physpose.launch.yaml"), "--duration", "6",
                           f"summary_json:={summary}", timeout=240)  # fmt: skip
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-4000:]
    assert "Traceback" not in output, output[-4000:]
    screens = output.split("== physpose: ")[1:]
    assert screens, output[-4000:]
    last = screens[-1]
    assert "nodes" in last.split("\n", 1)[0] and "cpu:" in last
    medians = json.loads(summary.read_text())["medians"]
    for name in OUTPUTS:
        assert medians.get(name, {}).get("rate Hz", 0) > 0, (name, medians)
        assert name in output
    assert medians["ego_pose"]["latency p50 ms"] > 0 and "MPJPE mm" in medians["ego_pose"]
    assert any(k.startswith("process ") for k in medians)
