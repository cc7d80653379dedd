"""The ego_pose node: bad input is skipped and counted, lockstep replays are deterministic and accurate."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from egohelpers import flows
from physpose.nodes.camera import ImageDecoder
from physpose.nodes.ego_pose import EgoPoseNode
from physpose.nodes.optical_flow import OpticalFlowNode

from physpose.bag import BagReader, Lockstep
from physpose.egopose.data import EgoSequence
from physpose.humanoid.metrics import mpjpe
from physpose.interfaces import deserialize, header, msg_class, ns_from_time, time_from_ns
from physpose.node import Context, NodeOptions
from physpose.policies import PolicyError
from physpose.testing import NodeRig

FLOW = "physpose_msgs/msg/OpticalFlow"
POSE = "physpose_msgs/msg/HumanPose"


def flow_msg(grid: np.ndarray, stamp: int, method: str = "dis_fast") -> object:
    gh, gw = grid.shape[:2]
    return msg_class(FLOW)(
        header=header(stamp, "ego_optical_frame"), previous_stamp=time_from_ns(stamp - 33_333_333),
        image_width=320, image_height=240, grid_width=gw, grid_height=gh, method=method,
        flow=np.ascontiguousarray(grid, dtype=np.float32).reshape(-1),
    )  # fmt: skip


def rig(**params: object) -> NodeRig:
    node = EgoPoseNode(NodeOptions(context=Context(), parameter_overrides={"background": False, "report_s": 0.0,
                                                                           **params}))  # fmt: skip
    return NodeRig(node, inputs={"/optical_flow": FLOW},
                   outputs={"/ego_pose": POSE, "/ego_pose_forecast": "physpose_msgs/msg/PoseForecast"})  # fmt: skip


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
        lockstep.add_node(ImageDecoder(lockstep.options(
            name="image_decoder", remappings=["image_raw/compressed:=/ego/image_raw/compressed", "image:=/ego/image"])))
        lockstep.add_node(OpticalFlowNode(lockstep.options(
            name="optical_flow", remappings=["image:=/ego/image", "optical_flow:=/ego/optical_flow"], report_s=0.0)))
        lockstep.add_node(EgoPoseNode(lockstep.options(
            name="ego_pose", remappings=["optical_flow:=/ego/optical_flow"], background=False, report_s=0.0)))
        result = lockstep.run()  # fmt: skip
    assert result.callback_errors == 0
    return result.outputs


def test_lockstep_replay_is_identical_twice_and_close_to_the_ground_truth(tmp_path: Path, walk_bag: Path) -> None:
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    counts = replay(walk_bag, a)
    assert replay(walk_bag, b) == counts
    assert a.read_bytes() == b.read_bytes()
    frames = 4 * 30  # 121 images, flow from the second one
    assert counts["/ego_pose"] == frames and counts["/ego_pose_forecast"] >= 2
    truth = {}
    with BagReader(walk_bag) as r:
        for m in r.messages(["/human_pose"]):
            msg = deserialize(m.data, POSE)
            truth[ns_from_time(msg.header.stamp)] = np.array(msg.body_positions).reshape(-1, 3)
    est, ref = [], []
    with BagReader(a) as r:
        for m in r.messages(["/ego_pose"]):
            msg = deserialize(m.data, POSE)
            est.append(np.array(msg.body_positions).reshape(-1, 3))
            ref.append(truth[ns_from_time(msg.header.stamp)])
            bound = 0.4 * 9.81 * 65.02 + 1e-3
            assert np.linalg.norm([msg.residual.force.x, msg.residual.force.y, msg.residual.force.z]) <= bound
    assert mpjpe(np.array(est), np.array(ref)) < 150.0
