"""The body_pose node: bad frames are skipped and counted, several people go out in one HumanPoses, and a
lockstep replay of the demo bag's cam0 keypoints is deterministic and follows its ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import Sequence
from physpose.nodes.body_pose import BodyPoseNode

from physpose.bag import BagReader
from physpose.calibration import CalibrationError, camera_info_message
from physpose.calibration.ground import write_ground
from physpose.errors import ModelCardError
from physpose.humanoid.metrics import heading_centred, mpjpe
from physpose.interfaces import deserialize, header, msg_class, ns_from_time
from physpose.node import Context, NodeOptions
from physpose.replay import Lockstep
from physpose.resources import share_dir
from physpose.testing import NodeRig

KEYPOINTS = "physpose_msgs/msg/Keypoints2D"
POSES = "physpose_msgs/msg/HumanPoses"
POSE = "physpose_msgs/msg/HumanPose"
DEMO = share_dir() / "recordings" / "demo_walk.mcap"
DEMO_GROUND = share_dir() / "calibration" / "demo_cam0_ground.yaml"


def keypoints_msg(seq: Sequence, stamp: int, people: list[np.ndarray], ids: list[int]) -> Any:
    kp = np.stack(people) if people else np.zeros((0, len(seq.names), 3))
    return msg_class(KEYPOINTS)(
        header=header(stamp, "cam0_optical_frame"),
        keypoint_names=seq.names,
        num_people=len(people),
        keypoints=np.ascontiguousarray(kp, np.float32).reshape(-1),
        boxes=np.zeros(4 * len(people), np.float32),
        scores=np.ones(len(people), np.float32),
        track_ids=np.array(ids, np.int32),
        image_width=seq.calibration.width,
        image_height=seq.calibration.height,
    )


def info_msg(seq: Sequence) -> Any:
    c = seq.calibration
    return camera_info_message(c, c.width, c.height, seq.stamps[0], "cam0_optical_frame")


@pytest.fixture()
def ground_file(seq: Sequence, tmp_path: Path) -> Path:
    return write_ground(seq.ground, tmp_path / "ground.yaml", "cam0")


def rig(ground: Path, **params: object) -> NodeRig:
    node = BodyPoseNode(
        NodeOptions(context=Context(), parameter_overrides={"ground": str(ground), "report_s": 0.0, **params})
    )
    return NodeRig(
        node,
        inputs={"/keypoints": KEYPOINTS, "/camera_info": "sensor_msgs/msg/CameraInfo"},
        outputs={"/body_poses": POSES, "/body_pose": POSE},
    )


def test_bad_frames_are_skipped_and_counted_never_fatal(seq: Sequence, ground_file: Path) -> None:
    r = rig(ground_file)
    node = r.node
    assert isinstance(node, BodyPoseNode)
    r.send(keypoints_msg(seq, seq.stamps[0], [seq.keypoints[0]], [4]), "/keypoints")  # before any camera_info
    r.send(info_msg(seq), "/camera_info")
    r.send(keypoints_msg(seq, seq.stamps[1], [seq.keypoints[1]], [4]), "/keypoints")
    nan = seq.keypoints[2].copy()
    nan[:] = np.nan
    r.send(keypoints_msg(seq, seq.stamps[2], [nan], [4]), "/keypoints")  # a NaN frame: skipped
    part = seq.keypoints[3].copy()
    part[[0, 5]] = np.nan
    r.send(keypoints_msg(seq, seq.stamps[3], [part], [4]), "/keypoints")  # some NaN keypoints: left out
    bad = keypoints_msg(seq, seq.stamps[4], [seq.keypoints[4]], [4])
    bad.keypoints = bad.keypoints[:-3]
    r.send(bad, "/keypoints")
    r.send(keypoints_msg(seq, seq.stamps[5], [seq.keypoints[5]], [4]), "/keypoints")
    assert node.skipped == {"no_camera_info": 1, "non_finite_keypoints": 1, "bad_keypoints": 1}
    assert node.callback_errors == 0
    out = r.received["/body_poses"]
    assert len(out) == 3 and [list(m.ids) for m in out] == [[4], [4], [4]]
    assert [ns_from_time(m.header.stamp) for m in out] == [seq.stamps[i] for i in (1, 3, 5)]
    pose = out[-1].poses[0]
    assert pose.header.frame_id == "ground" and len(pose.qpos) == 35 and np.all(np.isfinite(pose.qpos))
    assert len(r.received["/body_pose"]) == 3
    # nobody in the frame: an empty HumanPoses, at the camera's rate
    r.send(keypoints_msg(seq, seq.stamps[6], [], []), "/keypoints")
    assert len(out) == 4 and list(out[-1].ids) == [] and len(r.received["/body_pose"]) == 3


def test_two_people_go_out_in_one_message(seq: Sequence, ground_file: Path) -> None:
    r = rig(ground_file, publish_first=False)
    r.send(info_msg(seq), "/camera_info")
    for t in range(5):
        shifted = seq.keypoints[t] - [60.0, 0.0, 0.0]
        r.send(keypoints_msg(seq, seq.stamps[t], [shifted, seq.keypoints[t]], [9, 2]), "/keypoints")
    last = r.received["/body_poses"][-1]
    assert list(last.ids) == [2, 9] and len(last.poses) == 2
    a, b = (np.asarray(p.body_positions).reshape(-1, 3) for p in last.poses)
    assert np.linalg.norm(a[0, :2] - b[0, :2]) > 0.3 and r.received["/body_pose"] == []
    assert r.node.diagnostic_values()["bodies per frame"] == 2.0


def test_only_the_nearest_get_a_body(seq: Sequence, ground_file: Path) -> None:
    """max_people 1 of two people: the one taller in the picture (nearer) gets the body, not the lower id."""
    r = rig(ground_file, publish_first=False, max_people=1)
    r.send(info_msg(seq), "/camera_info")
    for t in range(3):
        far = seq.keypoints[t].copy()
        foot = np.nanmax(far[:, 1])
        far[:, 1] = foot + 0.7 * (far[:, 1] - foot)
        far[:, 0] -= 60.0
        r.send(keypoints_msg(seq, seq.stamps[t], [far, seq.keypoints[t]], [2, 9]), "/keypoints")
    assert all(list(m.ids) == [9] for m in r.received["/body_poses"]) and len(r.received["/body_poses"]) == 3


def test_an_uncalibrated_camera_info_is_skipped_and_a_bad_ground_is_one_error(seq: Sequence, ground_file: Path) -> None:
    r = rig(ground_file)
    node = r.node
    assert isinstance(node, BodyPoseNode)
    info = info_msg(seq)
    info.k = np.zeros(9)
    r.send(info, "/camera_info")
    r.send(keypoints_msg(seq, seq.stamps[1], [seq.keypoints[1]], [0]), "/keypoints")
    assert node.skipped == {"no_camera_info": 1} and node.callback_errors == 0
    with pytest.raises(ValueError, match="needs ground"):
        BodyPoseNode(NodeOptions(context=Context()))
    with pytest.raises(CalibrationError, match=r"nowhere\.yaml"):
        BodyPoseNode(NodeOptions(context=Context(), parameter_overrides={"ground": "/nowhere.yaml"}))
    with pytest.raises(ModelCardError, match=r"no_tracker"):  # a missing tracker fails at start, naming it
        BodyPoseNode(
            NodeOptions(context=Context(), parameter_overrides={"ground": str(ground_file), "tracker": "/no_tracker"})
        )


def replay(out: Path, **params: object) -> dict[str, int]:
    topics = ("/cam0/keypoints", "/cam0/camera_info", "/clock")
    with Lockstep(DEMO, output=out, record=["/body_poses", "/body_pose"], topics=topics) as lockstep:
        lockstep.add_node(
            BodyPoseNode(
                lockstep.options(
                    name="body_pose",
                    remappings=["keypoints:=/cam0/keypoints", "camera_info:=/cam0/camera_info"],
                    ground=str(DEMO_GROUND),
                    report_s=0.0,
                    **params,
                )
            )
        )
        result = lockstep.run()
    assert result.callback_errors == 0
    return result.outputs


def poses(bag: Path, topic: str, kind: str = POSE) -> dict[int, Any]:
    with BagReader(bag) as r:
        return {ns_from_time(m.header.stamp): m for m in (deserialize(x.data, kind) for x in r.messages([topic]))}


def test_lockstep_replay_of_the_demo_bag_is_identical_twice_and_follows_the_walk(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()  # the same file name: the rosbag2 metadata record names the file
    a, b = tmp_path / "a" / "out.mcap", tmp_path / "b" / "out.mcap"
    counts = replay(a)
    assert replay(b) == counts
    assert a.read_bytes() == b.read_bytes()
    assert counts == {"/body_poses": 601, "/body_pose": 601}
    truth, est = poses(DEMO, "/human_pose"), poses(a, "/body_pose")
    stamps = sorted(est)
    mine = np.stack([np.array(est[t].body_positions).reshape(-1, 3) for t in stamps])
    theirs = np.stack([np.array(truth[t].body_positions).reshape(-1, 3) for t in stamps])
    quats = np.stack([np.array(est[t].qpos)[3:7] for t in stamps])
    true_quats = np.stack([np.array(truth[t].qpos)[3:7] for t in stamps])
    world = 1000 * np.linalg.norm(mine - theirs, axis=-1).mean()
    pose = mpjpe(heading_centred(mine, quats), heading_centred(theirs, true_quats))
    print(
        f"\n[simpoe] demo bag cam0, exact keypoints: world MPJPE {world:.0f} mm, in the heading frame {pose:.0f} mm, "
        f"resets {est[stamps[-1]].resets}"
    )
    # in the bag's world frame (the ground YAML is the generator's floor): where the body is, not only its pose.
    # Measured 282 / 111 mm (KinPose alone: 171 / 70 mm; the person is 81-133 px tall, and depth is what a
    # monocular fit gets least); a wrong ground plane or frame would be metres off
    assert world < 350 and pose < 150
    many = poses(a, "/body_poses", POSES)
    assert all(list(m.ids) == [0] for m in many.values())
