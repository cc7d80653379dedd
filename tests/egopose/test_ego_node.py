"""The ego_pose node: bad input is skipped and counted, lockstep replays are deterministic and accurate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from egohelpers import flows
from physpose.nodes.camera import ImageDecoder
from physpose.nodes.ego_pose import EgoPoseNode
from physpose.nodes.optical_flow import OpticalFlowNode

from physpose.bag import BagReader
from physpose.egopose.sequences import EgoSequence
from physpose.humanoid.metrics import heading_centred, mpjpe
from physpose.interfaces import deserialize, header, msg_class, ns_from_time, time_from_ns
from physpose.node import Context, NodeOptions
from physpose.policies import PolicyError
from physpose.replay import Lockstep
from physpose.resources import share_dir
from physpose.testing import NodeRig, wait_for

FLOW = "physpose_msgs/msg/OpticalFlow"
POSE = "physpose_msgs/msg/HumanPose"


def flow_msg(grid: np.ndarray, stamp: int, method: str = "dis_fast") -> object:
    gh, gw = grid.shape[:2]
    return msg_class(FLOW)(
        header=header(stamp, "ego_optical_frame"),
        previous_stamp=time_from_ns(stamp - 33_333_333),
        image_width=320,
        image_height=240,
        grid_width=gw,
        grid_height=gh,
        method=method,
        flow=np.ascontiguousarray(grid, dtype=np.float32).reshape(-1),
    )


def rig(**params: object) -> NodeRig:
    node = EgoPoseNode(
        NodeOptions(context=Context(), parameter_overrides={"background": False, "report_s": 0.0, **params})
    )
    return NodeRig(
        node,
        inputs={"/optical_flow": FLOW},
        outputs={"/ego_pose": POSE, "/ego_pose_forecast": "physpose_msgs/msg/PoseForecast"},
    )


def test_bad_frames_are_skipped_and_counted_never_fatal(walk: EgoSequence) -> None:
    r = rig()
    frames = flows(walk)
    r.send(flow_msg(frames[0][0], frames[0][1]))
    nan = frames[1][0].copy()
    nan[3, 4, 0] = np.nan
    r.send(flow_msg(nan, frames[1][1]))
    r.send(flow_msg(np.zeros((12, 16, 2)), frames[2][1]))  # another grid than the model's
    r.send(flow_msg(frames[3][0], frames[3][1], method="farneback"))
    r.send(flow_msg(frames[4][0], frames[4][1]))
    node = r.node
    assert isinstance(node, EgoPoseNode)
    assert node.skipped == {"non_finite_flow": 1, "flow_settings": 2}
    assert len(r.received["/ego_pose"]) == 2 and node.callback_errors == 0
    pose = r.received["/ego_pose"][-1]
    assert pose.header.frame_id == "odom" and len(pose.qpos) == 35 and np.isfinite(pose.value)


def test_a_gap_starts_over_from_the_regressor(walk: EgoSequence) -> None:
    r = rig(forecast=False)
    frames = flows(walk)
    for grid, stamp in frames[:10]:
        r.send(flow_msg(grid, stamp))
    node = r.node
    assert isinstance(node, EgoPoseNode)
    r.send(flow_msg(frames[10][0], frames[10][1] + 2_000_000_000))
    assert node.estimator.frames == 11 and node.estimator.stream_frames == 1  # the encoder started over


def test_a_missing_model_folder_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(PolicyError, match="no EgoPose model card"):
        EgoPoseNode(NodeOptions(context=Context(), parameter_overrides={"models": str(tmp_path)}))


def replay(bag: Path, out: Path) -> dict[str, int]:
    topics = ("/ego/image_raw/compressed", "/clock")
    with Lockstep(bag, output=out, record=["/ego_pose", "/ego_pose_forecast"], topics=topics) as lockstep:
        lockstep.add_node(
            ImageDecoder(
                lockstep.options(
                    name="image_decoder",
                    remappings=["image_raw/compressed:=/ego/image_raw/compressed", "image:=/ego/image"],
                )
            )
        )
        lockstep.add_node(
            OpticalFlowNode(
                lockstep.options(
                    name="optical_flow",
                    remappings=["image:=/ego/image", "optical_flow:=/ego/optical_flow"],
                    report_s=0.0,
                )
            )
        )
        lockstep.add_node(
            EgoPoseNode(
                lockstep.options(
                    name="ego_pose", remappings=["optical_flow:=/ego/optical_flow"], background=False, report_s=0.0
                )
            )
        )
        result = lockstep.run()
    assert result.callback_errors == 0
    return result.outputs


DEMO = share_dir() / "recordings" / "demo_walk.mcap"


def poses(bag: Path, topic: str) -> dict[int, object]:
    with BagReader(bag) as r:
        return {ns_from_time(m.header.stamp): m for m in (deserialize(x.data, POSE) for x in r.messages([topic]))}


def _mean_pose_error(truth: np.ndarray, true_quats: np.ndarray) -> float:
    """MPJPE (heading frames) of the training set's mean pose held at every frame (eval ego's baseline)."""
    from physpose.egopose.models import EgoModels
    from physpose.evaluation.ego import baseline_poses
    from physpose.humanoid.kinematics import body_positions
    from physpose.humanoid.model import Humanoid

    q = baseline_poses(EgoModels())["mean pose (training set)"]
    held = np.repeat(body_positions(Humanoid(), q[None]), len(truth), axis=0)
    return mpjpe(heading_centred(held, np.repeat(q[None, 3:7], len(truth), axis=0)), heading_centred(truth, true_quats))


def test_lockstep_replay_of_the_demo_bag_is_identical_twice_and_follows_the_walk(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()  # the same file name: the rosbag2 metadata record names the file
    a, b = tmp_path / "a" / "out.mcap", tmp_path / "b" / "out.mcap"
    counts = replay(DEMO, a)
    assert replay(DEMO, b) == counts
    assert a.read_bytes() == b.read_bytes()
    # 601 images, flow from the second; a forecast every 0.3 s once 1 s has been estimated since a start or reset
    assert counts["/ego_pose"] == 600 and counts["/ego_pose_forecast"] >= 30
    truth, est = poses(DEMO, "/human_pose"), poses(a, "/ego_pose")
    stamps = sorted(est)
    mine = np.stack([np.array(est[t].body_positions).reshape(-1, 3) for t in stamps])
    theirs = np.stack([np.array(truth[t].body_positions).reshape(-1, 3) for t in stamps])
    quats = np.stack([np.array(est[t].qpos)[3:7] for t in stamps])
    true_quats = np.stack([np.array(truth[t].qpos)[3:7] for t in stamps])
    # the pose in its own heading frame is closer to the truth than the training set's mean pose held still
    # on the same frames (tracked, the default: 72.6 mm against 85.7 measured; issue 25 asks for 0.8x, not reached here)
    error = mpjpe(heading_centred(mine, quats), heading_centred(theirs, true_quats))
    assert error < _mean_pose_error(theirs, true_quats), error
    assert mine[:, 2, 2].min() > 0.9  # the head never came down: every fall was caught before
    bound = 0.4 * 9.81 * 65.02 + 1e-3
    for t in stamps:
        f = est[t].residual.force
        assert np.linalg.norm([f.x, f.y, f.z]) <= bound  # the residual bound, every step

    # the body walks as far as the wearer (the path, not the net displacement: the demo walk comes back on
    # itself, 12.7 m walked for 3.4 m net; measured 11.4 m tracked, 12.7 with the policy)
    def path(poses: dict[int, object]) -> float:
        xy = np.stack([np.array(poses[t].qpos)[:2] for t in stamps[30:]])  # type: ignore[attr-defined]
        return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())

    assert 0.7 * path(truth) < path(est) < 1.3 * path(truth), (path(est), path(truth))


def test_input_image_computes_the_flow_itself_like_the_flow_node(walk_bag: Path) -> None:
    """The same frames through `input: image` and through optical_flow + ego_pose give the same poses."""
    from physpose.interfaces import decompress, image_from_array

    images = []
    with BagReader(walk_bag) as r:
        for m in r.messages(["/ego/image_raw/compressed"]):
            msg = deserialize(m.data, "sensor_msgs/msg/CompressedImage")
            image, encoding = decompress(msg)
            images.append(image_from_array(image, encoding, ns_from_time(msg.header.stamp), msg.header.frame_id))
    context = Context()
    params = {"background": False, "report_s": 0.0, "forecast": False}
    direct = NodeRig(
        EgoPoseNode(NodeOptions(context=context, parameter_overrides={**params, "input": "image"})),
        inputs={"/image": "sensor_msgs/msg/Image"},
        outputs={"/ego_pose": POSE},
    )
    for image in images[:20]:
        direct.send(image)
    context2 = Context()
    flow = OpticalFlowNode(NodeOptions(context=context2, parameter_overrides={"report_s": 0.0}))
    ego = EgoPoseNode(NodeOptions(context=context2, parameter_overrides=params))
    chained = NodeRig(ego, inputs={"/image": "sensor_msgs/msg/Image"}, outputs={"/ego_pose": POSE})
    chained.executor.add_node(flow)
    for image in images[:20]:
        chained.send(image)
    a, b = direct.received["/ego_pose"], chained.received["/ego_pose"]
    assert len(a) == len(b) == 19
    np.testing.assert_allclose(np.array(a[-1].qpos), np.array(b[-1].qpos), atol=1e-9)


def test_forecasts_from_the_forecast_process_equal_those_made_in_the_callback(walk: EgoSequence) -> None:
    """The default forecasts in a spawned process of its own; the same stream forecast in the callback
    (background: false) gives the same forecasts, and the estimates do not depend on where it ran."""

    frames = flows(walk)[:45]
    inline = rig()
    for grid, stamp in frames:
        inline.send(flow_msg(grid, stamp))
    spawned = rig(background=True, forecast_process=True)
    node = spawned.node
    assert isinstance(node, EgoPoseNode)
    try:
        for grid, stamp in frames:
            spawned.send(flow_msg(grid, stamp))
            # the process starts and loads the models on a loaded machine
            answered = wait_for(lambda: node._pending is None or node._pending.done(), 120.0)
            assert answered, "forecast process never answered"
        node._maybe_forecast(frames[-1][1])  # collects the last one
    finally:
        node.destroy_node()
    ours, theirs = inline.received["/ego_pose_forecast"], spawned.received["/ego_pose_forecast"]
    assert len(ours) == 2 and [f.header.stamp for f in theirs] == [f.header.stamp for f in ours]
    for a, b in zip(ours, theirs, strict=True):
        assert np.array_equal(a.positions, b.positions)
    qpos = [np.asarray(p.qpos) for p in inline.received["/ego_pose"]]
    assert all(np.array_equal(a, np.asarray(b.qpos)) for a, b in zip(qpos, spawned.received["/ego_pose"], strict=True))
