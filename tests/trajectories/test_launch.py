"""The README's forecasting launch on a replayed scene: player → tracker → trajectories → planner."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from physpose.trajectories.bags import main as bags_main
from physpose.trajectories.eth_ucy import fold_dir

ROOT = Path(__file__).resolve().parents[2]


def test_tracker_trajectories_planner_launch_on_a_detections_bag(
    processes: Any, zenoh_endpoint: str, tmp_path: Path
) -> None:
    bag = tmp_path / "zara01.mcap"
    scene = fold_dir("zara1") / "test" / "crowds_zara01.txt"
    assert bags_main([str(scene), str(bag), "--detections", "--seconds", "20"]) == 0
    assert bag.with_name("zara01.mcap.camera.yaml").is_file() and bag.with_name("zara01.mcap.ground.yaml").is_file()
    result = processes.run(
        "launch",
        str(ROOT / "launch" / "trajectories.launch.yaml"),
        f"bag:={bag}",
        "fold:=zara1",
        "--duration",
        "8",
        timeout=90,
    )
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    decisions = re.findall(r"\[physpose\.planner\] (go|slow|stop): (.*)", output)
    # people reach the planner only through the tracker's tracks and the forecasts made from them
    assert any("person" in reason for _, reason in decisions), output
    assert "Traceback" not in output
