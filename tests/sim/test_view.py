"""`physpose view`: contact sheet and MP4 from a generated bag; a bag without poses is one clear error."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from physpose.bag import BagReader, BagWriter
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
    expected = {
        "/cam0/image": counts["/cam0/image_raw/compressed"],
        "/ego/image": counts["/ego/image_raw/compressed"],
        "/cam0/image/keypoints": counts["/cam0/keypoints"],
        "/world/human_pose/joints": counts["/human_pose"],
        "/world/human_pose/lines": counts["/human_pose"],
    }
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
    options = ViewOptions(
        pose_topic="/estimate", camera="cam0", truth_topic="/human_pose", ground=ground, width=w, height=h
    )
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


def _viewer_bag(path: Path, *, odom_in_world: bool = False) -> None:
    """A short bag of what the mission shows: the demo's two cameras with their keypoints and the ground truth
    (world), SimPoE's bodies and forecasts both ways (/body_pose and /body_poses/<id>, /pose_forecast and
    /pose_forecasts/<id>, frame ground), ego_pose and its forecast in odom (7 m off, as an estimate that
    starts at its own origin), and with `odom_in_world` a /tf_static placing odom."""
    from physpose.interfaces import human_poses
    from physpose.interfaces.convert import header
    from physpose.resources import share_dir

    demo = share_dir() / "recordings" / "demo_walk.mcap"
    wanted = [
        "/cam0/image_raw/compressed",
        "/cam0/keypoints",
        "/ego/image_raw/compressed",
        "/ego/keypoints",
        "/human_pose",
    ]
    made = {
        "/body_pose": "physpose_msgs/msg/HumanPose",
        "/body_poses": "physpose_msgs/msg/HumanPoses",
        "/pose_forecast": "physpose_msgs/msg/PoseForecast",
        "/pose_forecasts": "physpose_msgs/msg/PoseForecasts",
        "/ego_pose": "physpose_msgs/msg/HumanPose",
        "/ego_pose_forecast": "physpose_msgs/msg/PoseForecast",
        "/tf_static": "tf2_msgs/msg/TFMessage",
    }
    with BagReader(demo) as reader, BagWriter(path) as writer:
        for topic in wanted:
            writer.add_channel(topic, reader.topics[topic].type_name)
        for topic, type_name in made.items():
            writer.add_channel(topic, type_name)
        if odom_in_world:
            from physpose.viewer.frames import static_transforms

            writer.write("/tf_static", 0, serialize(static_transforms(0, ["world odom -7 0 0 0"])))
        for m in reader.messages(wanted):
            if m.log_time_ns > 1_000_000_000:
                break
            writer.write(m.topic, m.log_time_ns, bytes(m.data))
            if m.topic != "/human_pose":
                continue
            truth = deserialize(bytes(m.data), m.type_name)
            stamp = m.log_time_ns
            body = deserialize(bytes(m.data), m.type_name)
            body.header.frame_id = "ground"
            writer.write("/body_pose", stamp, serialize(body))
            writer.write("/body_poses", stamp, serialize(human_poses(stamp, "ground", [1], [body])))
            ego = deserialize(bytes(m.data), m.type_name)
            ego.header.frame_id = "odom"
            ego.body_positions = (np.reshape(truth.body_positions, (-1, 3)) + np.array([7.0, 0.0, 0.0])).reshape(-1)
            writer.write("/ego_pose", stamp, serialize(ego))
            names, k, steps = list(truth.body_names), 2, 60
            pos = np.tile(np.reshape(truth.body_positions, (1, 1, -1, 3)), (k, steps, 1, 1)).astype(np.float32)
            forecast_cls = msg_class("physpose_msgs/msg/PoseForecast")
            forecast = forecast_cls(
                header=header(stamp, "ground"),
                body_names=names,
                num_samples=k,
                num_steps=steps,
                dt=1 / 30,
                positions=pos.reshape(-1),
                weights=np.full(k, 0.5, np.float32),
            )
            writer.write("/pose_forecast", stamp, serialize(forecast))
            forecasts_cls = msg_class("physpose_msgs/msg/PoseForecasts")
            forecasts = forecasts_cls(
                header=header(stamp, "ground"), ids=np.array([1], np.uint32), forecasts=[forecast]
            )
            writer.write("/pose_forecasts", stamp, serialize(forecasts))
            forecast.header.frame_id = "odom"
            forecast.positions = (pos + np.float32(7.0) * np.array([1, 0, 0], np.float32)).reshape(-1)
            writer.write("/ego_pose_forecast", stamp, serialize(forecast))


def _first_colour(path: Path, entity: str, column: str) -> int:
    from rerun.chunk import RrdReader

    chunk = next(c for c in RrdReader(path).stream() if c.entity_path == entity and not c.is_static)
    batch = chunk.to_record_batch()
    return int(batch.column(batch.schema.names.index(column))[0].as_py()[0])


def test_a_rerun_recording_opens_on_one_view_per_camera_and_the_body_from_outside(tmp_path: Path) -> None:
    """What a person sees opening the .rrd: the recording's blueprint has a 2D view per camera (cam0 and ego
    apart, each with its keypoints: /ego/keypoints drawn too), a world 3D view whose eye is metres away from
    the body looking at it, each body and forecast once (the per-id topics), one colour per source, and
    ego_pose (frame odom, nothing placing it) in a space and view of its own, not walking about in world."""
    from physpose.viewer.rerun_log import recording_blueprint, recording_summary

    bag, out = tmp_path / "mission.mcap", tmp_path / "mission.rrd"
    _viewer_bag(bag)
    assert main(["view", str(bag), "--rerun", "-o", str(out)]) == 0
    views = {v["origin"]: v for v in recording_blueprint(out)}
    assert {o: v["kind"] for o, v in views.items()} == {"/cam0": "2D", "/ego": "2D", "/world": "3D", "/odom": "3D"}
    held = recording_summary(out)
    for cam in ("cam0", "ego"):  # each camera's view holds its image and its keypoints, and only those
        assert views[f"/{cam}"]["contents"] == ["$origin/**"]
        inside = {e for e in held if e.startswith(f"/{cam}/")}
        assert inside == {f"/{cam}/image", f"/{cam}/image/keypoints"}, sorted(held)
        assert held[f"/{cam}/image/keypoints"]["rows"] == held[f"/{cam}/image"]["rows"] > 20
    with BagReader(bag) as reader:
        first = next(deserialize(m.data, m.type_name) for m in reader.messages(["/human_pose"]))
    body = np.reshape(first.body_positions, (-1, 3))
    eye = views["/world"]["eye"]
    position, target = np.array(eye["position"]), np.array(eye["look_target"])
    assert eye["eye_up"] == (0.0, 0.0, 1.0)
    assert np.linalg.norm(target - body.mean(axis=0)) < 0.5  # looking at the person
    assert np.linalg.norm(position - target) > 3.0 and position[2] > body[:, 2].max()  # from back and above
    assert not np.all((body.min(axis=0) - 0.5 <= position) & (position <= body.max(axis=0) + 0.5))
    drawn = {e for e in held if e.startswith(("/world/", "/odom/"))}
    assert not any(e.startswith(("/world/body_pose/", "/world/pose_forecast/")) for e in drawn), sorted(drawn)
    assert {
        "/world/body_poses/1/joints",
        "/world/pose_forecasts/1/lines",
        "/world/human_pose/joints",
        "/odom/ego_pose/joints",
        "/odom/ego_pose_forecast/lines",
    } <= drawn, sorted(drawn)
    assert not any("ego" in e for e in drawn if e.startswith("/world/"))
    joints = ("/world/human_pose/joints", "/world/body_poses/1/joints", "/odom/ego_pose/joints")
    colours = {e: _first_colour(out, e, "Points3D:colors") for e in joints}
    assert len(set(colours.values())) == 3, colours
    lines = {
        e: _first_colour(out, e, "LineStrips3D:colors")
        for e in ("/world/pose_forecasts/1/lines", "/odom/ego_pose_forecast/lines")
    }
    assert len(set(lines.values())) == 2, lines


def test_a_frame_that_tf_places_is_drawn_in_the_world(tmp_path: Path) -> None:
    """With /tf_static world -> odom, ego_pose is drawn under world/odom (the transform logged there) in the
    world view, and no view of its own."""
    from rerun.chunk import RrdReader

    from physpose.viewer.rerun_log import recording_blueprint, recording_summary

    bag, out = tmp_path / "placed.mcap", tmp_path / "placed.rrd"
    _viewer_bag(bag, odom_in_world=True)
    assert main(["view", str(bag), "--rerun", "-o", str(out)]) == 0
    assert {v["origin"] for v in recording_blueprint(out)} == {"/cam0", "/ego", "/world"}
    held = recording_summary(out)
    assert "/world/odom/ego_pose/joints" in held and not any(e.startswith("/odom/") for e in held), sorted(held)
    tf = next(c for c in RrdReader(out).stream() if c.entity_path == "/world/odom" and c.is_static)
    batch = tf.to_record_batch()
    assert batch.column(batch.schema.names.index("Transform3D:translation"))[0].as_py() == [[-7.0, 0.0, 0.0]]


def test_the_viewer_says_nothing_about_opengl_accelerate(tmp_path: Path) -> None:
    """`physpose view` imports mujoco (its renderer), whose EGL backend loads PyOpenGL: PyOpenGL's INFO line
    "No OpenGL_accelerate module loaded" is no news to a viewer's user, whatever the logging level."""
    import subprocess
    import sys

    bag = tmp_path / "clock.mcap"
    with BagWriter(bag) as w:
        w.add_channel("/human_pose", "physpose_msgs/msg/HumanPose")
    code = (
        "import logging, sys; logging.basicConfig(level=logging.DEBUG); from physpose.cli.main import main; "
        f"main(['view', {str(bag)!r}, '-o', {str(tmp_path / 'x.png')!r}]); "
        "import OpenGL; print('opengl loaded')"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False)
    assert "opengl loaded" in run.stdout, run.stdout + run.stderr
    assert "OpenGL_accelerate" not in run.stdout + run.stderr
