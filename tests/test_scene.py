"""The 3D scene for Foxglove and RViz (nodes/scene.py) and the live Foxglove WebSocket server
(nodes/foxglove_bridge.py), read back by a WebSocket client speaking Foxglove's protocol."""

from __future__ import annotations

import json
import struct
import threading
import time
from typing import Any

import numpy as np
import pytest
from physpose.nodes.scene import Scene

from physpose.humanoid.model import BODY_NAMES, Humanoid
from physpose.interfaces import human_pose, human_poses, msg_class, serialize
from physpose.interfaces.convert import header
from physpose.node import Context, NodeOptions
from physpose.testing import NodeRig
from physpose.viewer.skeleton import bones


def _poses(stamp: int, ids: list[int]) -> Any:
    h = Humanoid()
    poses = []
    for i in ids:
        pos = np.array([[0.1 * b, float(i), 1.0 + 0.01 * b] for b in range(len(BODY_NAMES))])
        q = np.zeros(h.nq)
        q[3] = 1.0
        poses.append(human_pose(stamp, "ground", list(h.hinge_names), q, np.zeros(h.nv), list(BODY_NAMES), pos))
    return human_poses(stamp, "ground", ids, poses)


def _forecasts(stamp: int) -> Any:
    k, t, b = 3, 60, len(BODY_NAMES)
    pos = np.random.default_rng(0).normal(size=(k, t, b, 3)).astype(np.float32)
    weights = np.full(k, 1 / 3, np.float32)
    f = msg_class("physpose_msgs/msg/PoseForecast")(header=header(stamp, "ground"), body_names=list(BODY_NAMES),
                                                    num_samples=k, num_steps=t, dt=1 / 30,
                                                    positions=pos.reshape(-1), weights=weights)  # fmt: skip
    return msg_class("physpose_msgs/msg/PoseForecasts")(header=header(stamp, "ground"), ids=np.array([4], np.uint32),
                                                        forecasts=[f])  # fmt: skip


def test_the_scene_draws_every_body_its_forecasts_and_the_ground() -> None:
    ctx = Context()
    try:
        node = Scene(NodeOptions(context=ctx))
        ins = {"/body_poses": "physpose_msgs/msg/HumanPoses", "/pose_forecasts": "physpose_msgs/msg/PoseForecasts"}
        outs = {"/scene": "foxglove_msgs/msg/SceneUpdate", "/markers": "visualization_msgs/msg/MarkerArray"}
        rig = NodeRig(node, ins, outs)
        rig.send(_forecasts(1_000_000_000), "/pose_forecasts")
        rig.send(_poses(1_000_000_000, [4, 7]), "/body_poses")
        (scene,) = rig.received["/scene"]
        ids = [e.id for e in scene.entities]
        assert ids[0] == "ground" and "body/4/bones" in ids and "body/7/joints" in ids
        assert len([i for i in ids if i.startswith("forecast/4/")]) == 3 * 3  # 3 samples at 3 instants
        joints = next(e for e in scene.entities if e.id == "body/7/joints")
        assert [(s.pose.position.x, s.pose.position.y) for s in joints.spheres][:2] == [(0.0, 7.0), (0.1, 7.0)]
        bones_entity = next(e for e in scene.entities if e.id == "body/4/bones")
        assert len(bones_entity.lines[0].points) == 2 * len(bones(BODY_NAMES)) == 28
        (array,) = rig.received["/markers"]
        assert len(array.markers) == len(scene.entities) and array.markers[0].type == array.markers[0].CUBE
        serialize(scene), serialize(array)  # both encode as ROS 2 messages
    finally:
        ctx.close()


def test_the_scene_keeps_to_max_hz_by_the_poses_stamps() -> None:
    ctx = Context()
    try:
        node = Scene(NodeOptions(context=ctx, parameter_overrides={"max_hz": 10.0}))
        ins, outs = {"/body_poses": "physpose_msgs/msg/HumanPoses"}, {"/scene": "foxglove_msgs/msg/SceneUpdate"}
        rig = NodeRig(node, ins, outs)
        period = 1_000_000_000 // 30
        for i in range(30):  # one second of poses at 30 Hz
            rig.send(_poses(i * period, [1]))
        assert len(rig.received["/scene"]) == 10  # every third
        rig.send(_poses(0, [1]))  # a bag that starts over: stamps going back are drawn at once
        assert len(rig.received["/scene"]) == 11
    finally:
        ctx.close()


def test_foxglove_clients_receive_the_bus_topics_as_cdr(tcp_port: int) -> None:
    pytest.importorskip("foxglove")
    from physpose.nodes.foxglove_bridge import FoxgloveBridge
    from websockets.sync.client import connect

    ctx = Context()
    port = tcp_port
    try:
        scene = Scene(NodeOptions(context=ctx))
        bridge = FoxgloveBridge(NodeOptions(context=ctx, parameter_overrides={"port": port, "discovery_s": 0.1}))
        rig = NodeRig(scene, {"/body_poses": "physpose_msgs/msg/HumanPoses"},
                      {"/scene": "foxglove_msgs/msg/SceneUpdate"})  # fmt: skip
        rig.executor.add_node(bridge)
        rig.spin_until(lambda: "/scene" in bridge.channels, timeout=20.0)
        with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                     open_timeout=20) as ws:  # fmt: skip
            channels: dict[str, Any] = {}
            deadline = time.monotonic() + 20
            while "/scene" not in channels and time.monotonic() < deadline:
                msg = json.loads(ws.recv(timeout=20))
                if msg.get("op") == "advertise":
                    channels |= {c["topic"]: c for c in msg["channels"]}
            channel = channels["/scene"]
            assert channel["encoding"] == "cdr" and channel["schemaName"] == "foxglove_msgs/msg/SceneUpdate"
            assert channel["schemaEncoding"] == "ros2msg" and "SceneEntity" in channel["schema"]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": channel["id"]}]}))
            stop = threading.Event()
            got: list[bytes] = []

            def receive() -> None:
                while not stop.is_set() and not got:
                    try:
                        frame = ws.recv(timeout=0.2)
                    except TimeoutError:
                        continue
                    if isinstance(frame, bytes) and frame[0] == 1 and struct.unpack_from("<I", frame, 1)[0] == 1:
                        got.append(frame[13:])  # opcode, subscription id, log time, then the message

            reader = threading.Thread(target=receive, daemon=True)
            reader.start()
            stamp = 2_000_000_000
            while not got and time.monotonic() < deadline + 20:  # the subscription takes effect asynchronously
                rig.send(_poses(stamp, [3]), "/body_poses")
                stamp += 33_333_333
                reader.join(0.1)
            stop.set()
            assert got, "no message data reached the client"
            sent = {serialize(m) for m in rig.received["/scene"]}
            assert got[0] in sent
    finally:
        ctx.close()
