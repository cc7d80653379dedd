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
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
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
    f = msg_class("physpose_msgs/msg/PoseForecast")(
        header=header(stamp, "ground"),
        body_names=list(BODY_NAMES),
        num_samples=k,
        num_steps=t,
        dt=1 / 30,
        positions=pos.reshape(-1),
        weights=weights,
    )
    return msg_class("physpose_msgs/msg/PoseForecasts")(
        header=header(stamp, "ground"), ids=np.array([4], np.uint32), forecasts=[f]
    )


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


def test_the_scene_draws_nothing_while_nobody_watches() -> None:
    """Drawing costs a fifth of a core at 10 Hz with three people: with no subscriber to either output the
    poses are counted and left undrawn; the first subscriber gets the next pose drawn."""
    ctx = Context()
    try:
        node = Scene(NodeOptions(context=ctx))
        rig = NodeRig(node, {"/body_poses": "physpose_msgs/msg/HumanPoses"}, {})
        for i in range(3):
            rig.send(_poses(i * 33_333_333, [1]))
        assert node.unwatched == 3 and node.updates == 0
        got: list[Any] = []
        rig.peer.create_subscription(msg_class("foxglove_msgs/msg/SceneUpdate"), "/scene", got.append)
        rig.send(_poses(4 * 33_333_333, [1]))
        rig.spin_until(lambda: bool(got))
        assert node.updates == 1 and node.unwatched == 3 and got[0].entities[0].id == "ground"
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
        rig = NodeRig(
            scene, {"/body_poses": "physpose_msgs/msg/HumanPoses"}, {"/scene": "foxglove_msgs/msg/SceneUpdate"}
        )
        rig.executor.add_node(bridge)
        rig.spin_until(lambda: "/scene" in bridge.channels, timeout=20.0)
        with connect(
            f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=20
        ) as ws:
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


def test_the_scene_keeps_its_rate_when_poses_come_slower_than_twice_it() -> None:
    """max_hz 10 on poses at 12 Hz (body_pose on a loaded machine) is 10 updates a second, not every second
    pose (6 Hz: what a 'one period since the last update' rule gives); at 30 Hz still every third."""
    ctx = Context()
    try:
        for rate, expected in ((12, 10), (15, 10), (30, 10), (8, 8)):
            node = Scene(NodeOptions(context=ctx, parameter_overrides={"max_hz": 10.0}))
            rig = NodeRig(
                node, {"/body_poses": "physpose_msgs/msg/HumanPoses"}, {"/scene": "foxglove_msgs/msg/SceneUpdate"}
            )
            for i in range(3 * rate):  # three seconds of poses
                rig.send(_poses(round(i * 1e9 / rate), [1]))
            assert abs(len(rig.received["/scene"]) - 3 * expected) <= 1, (rate, len(rig.received["/scene"]))
            node.destroy_node()
    finally:
        ctx.close()


def _handshake(port: int, protocols: str) -> bytes:
    import socket

    with socket.create_connection(("127.0.0.1", port), timeout=20) as sock:
        sock.sendall(
            (
                f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                f"Sec-WebSocket-Protocol: {protocols}\r\n\r\n"
            ).encode()
        )
        reply = b""
        while b"\r\n\r\n" not in reply:
            chunk = sock.recv(4096)
            if not chunk:
                break
            reply += chunk
        return reply


def test_old_and_new_foxglove_clients_connect(tcp_port: int) -> None:
    """Foxglove's two subprotocols are answered (Lichtblick and older Foxglove ask for foxglove.websocket.v1
    only); a client offering neither gets a 400 that says what to ask for."""
    from physpose.nodes.foxglove_bridge import FoxgloveBridge
    from websockets.sync.client import connect

    ctx = Context()
    try:
        bridge = FoxgloveBridge(NodeOptions(context=ctx, parameter_overrides={"port": tcp_port}))
        try:
            for protocol in ("foxglove.websocket.v1", "foxglove.sdk.v1"):
                reply = _handshake(tcp_port, protocol).decode(errors="replace")
                assert f"Sec-WebSocket-Protocol: {protocol}" in reply
                with connect(
                    f"ws://127.0.0.1:{tcp_port}",
                    subprotocols=[protocol],
                    open_timeout=20,  # type: ignore[list-item]
                    close_timeout=2,
                ) as ws:
                    assert ws.subprotocol == protocol
                    assert json.loads(ws.recv(timeout=20))["op"] == "serverInfo"
            refused = _handshake(tcp_port, "chat").decode(errors="replace")
            assert refused.startswith("HTTP/1.1 400") and "foxglove.websocket.v1" in refused
        finally:
            bridge.destroy_node()
    finally:
        ctx.close()


def test_a_subscription_right_after_an_advertisement_receives_data_and_frames_are_placed(tcp_port: int) -> None:
    """A client connected while topics come up subscribes to each channel as soon as it is advertised: every
    subscription holds (no "Unknown channel ID") and gets the topic's messages; /tf_static places ground in
    world and, given a line for it, odom."""
    from physpose.nodes.foxglove_bridge import FoxgloveBridge
    from websockets.sync.client import connect

    from physpose.interfaces import deserialize

    ctx = Context()
    topics = [f"/topic{i}" for i in range(12)]
    try:
        lines = ["world ground 0 0 0 0", "world odom 1.5 -2 0 90"]
        bridge = FoxgloveBridge(
            NodeOptions(
                context=ctx, parameter_overrides={"port": tcp_port, "discovery_s": 0.05, "static_transforms": lines}
            )
        )
        source = Node("source", NodeOptions(context=ctx))
        string = msg_class("std_msgs/msg/String")
        executor = SingleThreadedExecutor()
        executor.add_node(bridge)
        spinning = threading.Thread(target=executor.spin, daemon=True)
        spinning.start()
        with connect(
            f"ws://127.0.0.1:{tcp_port}",
            subprotocols=["foxglove.websocket.v1"],  # type: ignore[list-item]
            open_timeout=20,
            close_timeout=2,
        ) as ws:
            pubs = []
            for topic in topics:  # each comes up while the client is connected, the bridge finds it on its own
                pubs.append((topic, source.create_publisher("std_msgs/msg/String", topic)))
            subscribed: dict[int, str] = {}
            got: dict[str, bytes] = {}
            statuses: list[Any] = []
            deadline = time.monotonic() + 60
            sent_at = 0.0
            while (len(got) < len(topics) + 1) and time.monotonic() < deadline:
                if time.monotonic() - sent_at > 0.05:  # each topic at 20 Hz
                    sent_at = time.monotonic()
                    for topic, pub in pubs:
                        pub.publish(string(data=topic))
                try:
                    frame = ws.recv(timeout=0.05)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "advertise":
                        for channel in msg["channels"]:  # subscribed at once
                            sub = len(subscribed) + 1
                            subscribed[sub] = channel["topic"]
                            request = {"op": "subscribe", "subscriptions": [{"id": sub, "channelId": channel["id"]}]}
                            ws.send(json.dumps(request))
                    elif msg["op"] == "status":
                        statuses.append(msg)
                elif frame[0] == 1:
                    sub = struct.unpack_from("<I", frame, 1)[0]
                    got.setdefault(subscribed[sub], frame[13:])
        executor.shutdown()
        spinning.join(timeout=10)
        bridge.destroy_node()
    finally:
        ctx.close()
    assert not statuses, statuses
    assert set(got) >= {*topics, "/tf_static"}, (sorted(got), sorted(subscribed.values()))
    assert all(deserialize(got[t], "std_msgs/msg/String").data == t for t in topics)
    tf = deserialize(got["/tf_static"], "tf2_msgs/msg/TFMessage")
    placed = {(t.header.frame_id, t.child_frame_id): t.transform for t in tf.transforms}
    assert set(placed) == {("world", "ground"), ("world", "odom")}
    odom = placed[("world", "odom")]
    assert (odom.translation.x, odom.translation.y) == (1.5, -2.0)
    assert abs(odom.rotation.z - np.sin(np.pi / 4)) < 1e-9
