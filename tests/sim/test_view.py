"""`physpose view`: contact sheet and MP4 from a generated bag; a bag without poses is one clear error."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from physpose.bag import BagWriter
from physpose.cli.main import main
from physpose.interfaces import deserialize, msg_class, serialize, time_from_ns


def test_contact_sheet(sim_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "sheet.png"
    assert main(["view", str(sim_bag), "-o", str(out), "--tiles", "6", "--columns", "3"]) == 0
    sheet = cv2.imread(str(out))
    # 2 rows x 3 columns of (pose render | cam0 image) panels of 320x240.
    assert sheet.shape == (480, 3 * 640, 3)
    tiles = [sheet[r * 240 : (r + 1) * 240, c * 640 : (c + 1) * 640] for r in range(2) for c in range(3)]
    assert all(t.std() > 10 for t in tiles)
    assert not np.array_equal(tiles[0][:, :320], tiles[-1][:, :320])  # the pose changed over the bag


def test_mp4(sim_bag: Path, tmp_path: Path) -> None:
    out = tmp_path / "walk.mp4"
    assert main(["view", str(sim_bag), "-o", str(out), "--camera", "ego", "--every", "2"]) == 0
    cap = cv2.VideoCapture(str(out))
    try:
        assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 31
        assert abs(cap.get(cv2.CAP_PROP_FPS) - 15.0) < 0.1
        ok, frame = cap.read()
        assert ok and frame.shape == (240, 640, 3)
    finally:
        cap.release()


def test_bag_without_pose_is_one_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "clock.mcap"
    with BagWriter(bag) as w:
        w.add_channel("/clock", "rosgraph_msgs/msg/Clock")
        w.write("/clock", 0, serialize(msg_class("rosgraph_msgs/msg/Clock")(clock=time_from_ns(0))))
    assert main(["view", str(bag), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no /human_pose (physpose_msgs/msg/HumanPose) topic (topics: /clock)" in err[0]
    assert not (tmp_path / "x.png").exists()


def test_bad_output_and_missing_bag(sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", str(sim_bag), "-o", str(tmp_path / "x.gif")]) == 2
    assert "-o must name an .mp4 video or a .png contact sheet" in capsys.readouterr().err
    assert main(["view", str(tmp_path / "none.mcap"), "-o", str(tmp_path / "x.png")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_rerun_recording_of_a_bag_holds_every_message_on_one_timeline(sim_bag: Path, tmp_path: Path) -> None:
    """`view BAG --rerun`: each camera's image and keypoints and the pose, one row per bag message, on the
    `stamp` timeline; the body's joints are the message's body positions."""
    from physpose.bag import BagReader
    from physpose.viewer.rerun_log import recording_summary

    out = tmp_path / "walk.rrd"
    assert main(["view", str(sim_bag), "--rerun", "-o", str(out)]) == 0
    with BagReader(sim_bag) as reader:
        counts = {t: i.message_count for t, i in reader.topics.items()}
        first_pose = next(deserialize(m.data, m.type_name) for m in reader.messages(["/human_pose"]))
    held = recording_summary(out)
    expected = {"/cam0/image": counts["/cam0/image_raw/compressed"], "/ego/image": counts["/ego/image_raw/compressed"],
                "/cam0/image/keypoints": counts["/cam0/keypoints"], "/world/human_pose/joints": counts["/human_pose"],
                "/world/human_pose/lines": counts["/human_pose"]}  # fmt: skip
    assert {e: held[e]["rows"] for e in expected} == expected and min(expected.values()) > 30
    assert all("stamp" in held[e]["timelines"] for e in expected)
    assert "EncodedImage" in held["/cam0/image"]["archetypes"]
    assert "Points3D" in held["/world/human_pose/joints"]["archetypes"]
    from rerun.chunk import RrdReader

    chunk = next(c for c in RrdReader(out).stream() if c.entity_path == "/world/human_pose/joints")
    batch = chunk.to_record_batch()
    joints = np.array(batch.column(batch.schema.names.index("Points3D:positions"))[0].as_py())
    np.testing.assert_allclose(joints, np.reshape(first_pose.body_positions, (-1, 3)), atol=1e-6)


def test_rerun_bad_sink_and_no_drawable_topic(
    sim_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["view", str(sim_bag), "--rerun", "-o", str(tmp_path / "x.mp4")]) == 2
    assert "with --rerun give FILE.rrd, 'serve'" in capsys.readouterr().err
    bag = tmp_path / "clock.mcap"
    with BagWriter(bag) as w:
        w.add_channel("/clock", "rosgraph_msgs/msg/Clock")
        w.write("/clock", 0, serialize(msg_class("rosgraph_msgs/msg/Clock")(clock=time_from_ns(0))))
    assert main(["view", str(bag), "--rerun", "-o", str(tmp_path / "c.rrd")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no topic Rerun can show (topics: /clock [rosgraph_msgs/msg/Clock])" in err[0]
    assert main(["view", "--live", "-o", str(tmp_path / "y.png")]) == 2
    assert "--live needs --rerun" in capsys.readouterr().err


def test_the_overlay_lands_on_the_keypoints_and_the_truth_panel_matches(tmp_path: Path) -> None:
    """On the demo bag: the ground truth drawn through cam0's calibration (--ground) lies on the bag's
    keypoints (exact projections), and a ground-truth panel of the same poses renders like the estimate."""
    from physpose.bag import BagReader, BagWriter
    from physpose.resources import share_dir
    from physpose.viewer.video import OVERLAY_BGR, ViewOptions, read_bag, render_frames

    demo = share_dir() / "recordings" / "demo_walk.mcap"
    bag = tmp_path / "short.mcap"
    with BagReader(demo) as reader, BagWriter(bag) as writer:
        wanted = ["/cam0/image_raw/compressed", "/cam0/camera_info", "/cam0/keypoints", "/human_pose"]
        for topic in wanted:
            writer.add_channel(topic, reader.topics[topic].type_name)
        writer.add_channel("/estimate", "physpose_msgs/msg/HumanPose")
        for m in reader.messages(wanted):
            if m.log_time_ns > 4_000_000_000:
                break
            writer.write(m.topic, m.log_time_ns, bytes(m.data))
            if m.topic == "/human_pose":
                writer.write("/estimate", m.log_time_ns, bytes(m.data))
    ground = str(share_dir() / "calibration" / "demo_cam0_ground.yaml")
    first_options = ViewOptions(pose_topic="/estimate", camera="cam0", truth_topic="/human_pose", ground=ground)
    frames, _ = read_bag(bag, first_options)
    h, w = frames[0].image.shape[:2]  # type: ignore[union-attr]
    picks = frames[10::40]
    options = ViewOptions(pose_topic="/estimate", camera="cam0", truth_topic="/human_pose", ground=ground, width=w,
                          height=h)  # fmt: skip
    with BagReader(bag) as reader:
        first = next(reader.messages(["/cam0/keypoints"]))
        names = list(deserialize(bytes(first.data), first.type_name).keypoint_names)
    bodies = [i for i, n in enumerate(names) if n in frames[0].body_names]  # head_top and the toes are no bodies
    assert len(bodies) == 15
    hits = misses = 0
    for frame, out in zip(picks, render_frames(picks, options), strict=True):
        assert out.shape == (h, 3 * w, 3)  # estimate | ground truth | image
        assert np.array_equal(out[20:, :w], out[20:, w : 2 * w])  # the same pose twice (below the time label)
        image = out[:, 2 * w :].astype(int)
        green = (image[..., 1] > 200) & (image[..., 0] < 80) & (image[..., 2] < 80)
        for person in frame.keypoints:  # type: ignore[union-attr]
            for u, v, c in person[bodies]:
                if c <= 0:
                    continue
                iu, iv = round(float(u)), round(float(v))
                near = green[max(iv - 3, 0) : iv + 4, max(iu - 3, 0) : iu + 4]
                hits, misses = hits + bool(near.any()), misses + (not near.any())
        assert green.mean() < 0.05  # the overlay is a skeleton, not a green image
    assert hits > 0 and misses == 0, (hits, misses)
    assert OVERLAY_BGR == (0, 255, 0)
