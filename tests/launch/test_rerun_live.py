"""`physpose view --rerun --live` on a running graph: a bag played on the bus is shown in Rerun as it comes
(here into an .rrd, read back), the decoded copy of a camera left out when its compressed image is there."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

from physpose.bag import BagReader
from physpose.node import Context, Node, NodeOptions
from physpose.resources import share_dir
from physpose.testing import wait_for


def test_the_live_view_shows_what_the_graph_publishes(processes: Any, tmp_path: Path) -> None:
    from physpose.viewer.rerun_log import recording_summary

    demo = share_dir() / "recordings" / "demo_walk.mcap"
    rrd = tmp_path / "live.rrd"
    view = processes.start("view", "--rerun", "--live", "-o", str(rrd))
    topics = ["/cam0/image_raw/compressed", "/cam0/keypoints", "/human_pose"]
    # --wait-matching: the player starts once the view has found and subscribed to all three topics
    played = processes.run(
        "bag", "play", str(demo), "--topics", *topics, "--start-offset", "18", "--wait-matching", "120", timeout=240
    )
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


def test_a_cameras_decoded_image_gives_way_to_its_compressed_one(tmp_path: Path) -> None:
    """Whatever order the graph comes up in: a decoded image whose camera has a compressed topic (published, or
    only a decoder's input so far) is not shown, and one shown before its compressed image appeared is dropped."""
    from nodes.rerun_view import COMPRESSED, RAW, RerunView

    context = Context()
    try:
        decoder = Node("cam0_decoder", NodeOptions(context=context))
        decoder.create_subscription(COMPRESSED, "/cam0/image_raw/compressed", lambda m: None)
        decoder.create_publisher(RAW, "/cam0/image")
        other = Node("cam1_source", NodeOptions(context=context))
        other.create_publisher(RAW, "/cam1/image")
        view = RerunView(NodeOptions(context=context, parameter_overrides={"sink": str(tmp_path / "v.rrd")}))
        try:  # the view looks at the graph on its own (each change): what it shows settles
            assert shown_settles(view, {"/cam1/image": RAW})  # cam0's player is not up yet: its decoded copy waits
            player = Node("player", NodeOptions(context=context))
            player.create_publisher(COMPRESSED, "/cam1/image_raw/compressed")
            assert shown_settles(view, {"/cam1/image_raw/compressed": COMPRESSED}), view.shown
            assert [s.topic for s in view.subscriptions] == ["/cam1/image_raw/compressed"]
        finally:
            view.destroy_node()
    finally:
        context.close()


def shown_settles(view: Any, expected: dict[str, str], timeout_s: float = 60.0) -> bool:
    def settled() -> bool:
        view.discover()
        return bool(view.shown == expected)

    return wait_for(settled, timeout_s, interval=0.05)


def test_each_body_is_shown_once_and_the_view_keeps_only_the_latest(tmp_path: Path) -> None:
    """A single-person topic gives way to its per-id one (/body_pose to /body_poses, /pose_forecast to
    /pose_forecasts), whichever comes up first; the view's queues are depth 1 ("latest only": nothing to warn
    about when it falls behind), and /tf_static is read transient-local."""
    from nodes.rerun_view import RerunView

    pose, poses = "physpose_msgs/msg/HumanPose", "physpose_msgs/msg/HumanPoses"
    forecast, forecasts = "physpose_msgs/msg/PoseForecast", "physpose_msgs/msg/PoseForecasts"
    context = Context()
    try:
        simpoe = Node("body_pose", NodeOptions(context=context))
        simpoe.create_publisher(pose, "/body_pose")
        simpoe.create_publisher(forecasts, "/pose_forecasts")
        simpoe.create_publisher(forecast, "/pose_forecast")
        simpoe.create_publisher("tf2_msgs/msg/TFMessage", "/tf_static")
        view = RerunView(NodeOptions(context=context, parameter_overrides={"sink": str(tmp_path / "v.rrd")}))
        try:
            assert shown_settles(
                view, {"/body_pose": pose, "/pose_forecasts": forecasts, "/tf_static": "tf2_msgs/msg/TFMessage"}
            ), view.shown
            simpoe.create_publisher(poses, "/body_poses")
            assert shown_settles(
                view, {"/body_poses": poses, "/pose_forecasts": forecasts, "/tf_static": "tf2_msgs/msg/TFMessage"}
            ), view.shown
            depth = {s.topic: (s.qos.depth, s.qos.durability.value) for s in view.subscriptions if s.topic != "/clock"}
            assert depth == {
                "/body_poses": (1, "volatile"),
                "/pose_forecasts": (1, "volatile"),
                "/tf_static": (100, "transient_local"),
            }, depth
        finally:
            view.destroy_node()
    finally:
        context.close()
