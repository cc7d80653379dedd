"""`physpose view --rerun --live` on a running graph: a bag played on the bus is shown in Rerun as it comes
(here into an .rrd, read back), the decoded copy of a camera left out when its compressed image is there."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

from physpose.bag import BagReader
from physpose.resources import share_dir


def test_the_live_view_shows_what_the_graph_publishes(processes: Any, tmp_path: Path) -> None:
    from physpose.viewer.rerun_log import recording_summary

    demo = share_dir() / "recordings" / "demo_walk.mcap"
    rrd = tmp_path / "live.rrd"
    view = processes.start("view", "--rerun", "--live", "-o", str(rrd))
    topics = ["/cam0/image_raw/compressed", "/cam0/keypoints", "/human_pose"]
    # --wait-matching: the player starts once the view has found and subscribed to all three topics
    played = processes.run("bag", "play", str(demo), "--topics", *topics, "--start-offset", "18",
                           "--wait-matching", "120", timeout=240)  # fmt: skip
    assert played.returncode == 0, played.stdout + played.stderr
    view.send_signal(signal.SIGINT)
    out, _ = view.communicate(timeout=60)
    assert view.returncode == 0, out
    assert "Traceback" not in out and "showing /human_pose [physpose_msgs/msg/HumanPose]" in out, out
    with BagReader(demo) as reader:
        sent = sum(1 for _ in reader.messages(["/human_pose"], start_offset_ns=18 * 10**9))
    held = recording_summary(rrd)
    assert set(held) >= {"/cam0/image", "/cam0/image/keypoints", "/world/human_pose/joints"}, sorted(held)
    # every message was asked for reliably; a loaded machine may still drop a few from the view's queue
    for entity in ("/cam0/image", "/cam0/image/keypoints", "/world/human_pose/joints"):
        assert sent // 2 <= held[entity]["rows"] <= sent, (entity, held[entity]["rows"], sent)
        assert "stamp" in held[entity]["timelines"]
