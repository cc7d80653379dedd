"""Messages a subscription loses (dropped from its full queue, or undecodable) are logged, reported per
subscription on /node_status, and counted in lockstep replay summaries."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bushelpers import open_client

from physpose.bag import BagWriter
from physpose.bus import ZenohSettings
from physpose.bus.keys import data_key
from physpose.interfaces import image_from_array, msg_class, serialize, time_from_ns
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
from physpose.qos import LATEST, SENSOR_DATA, QoS
from physpose.replay import Lockstep
from physpose.testing import wait_for

String = msg_class("std_msgs/msg/String")
GARBAGE = b"\x00\x01\x00\x00\xff\xff\xff\x7f"  # a CDR header, then a string length far past the end


def statuses(got: list[Any], topic: str) -> list[dict[str, str]]:
    found = [dict(zip(m.keys, m.values, strict=True)) for m in got]
    return [f for f in found if f.get("topic") == topic]


def test_queue_drops_are_logged_and_reported(context: Context, caplog: pytest.LogCaptureFixture) -> None:
    slow = Node("slow", NodeOptions(context=context))
    monitor = Node("monitor", NodeOptions(context=context))
    reports: list[Any] = []
    monitor.create_subscription("physpose_msgs/msg/NodeStatus", "/node_status", reports.append, QoS(depth=100))
    got: list[Any] = []
    slow.create_subscription("std_msgs/msg/String", "/fast", got.append, QoS(depth=2))
    pub = Node("talker", NodeOptions(context=context)).create_publisher("std_msgs/msg/String", "/fast")
    ex = SingleThreadedExecutor()
    ex.add_node(slow)
    ex.add_node(monitor)
    ex.spin_until_idle()  # running: what the queue drops from now on is a loss
    for i in range(10):
        pub.publish(String(data=str(i)))
    with caplog.at_level(logging.WARNING):
        ex.spin_until_idle()
    assert [m.data for m in got] == ["8", "9"]
    found = statuses(reports, "/fast")
    assert found == [{"topic": "/fast", "dropped": "8", "decode_errors": "0", "depth": "2"}]
    assert reports[0].node == "/slow" and reports[0].level == 1
    assert "subscription /fast lost messages: 8 dropped (queue depth 2)" in caplog.text
    # throttled: more drops are reported again only when the count passes a multiple of 100
    for i in range(50):
        pub.publish(String(data=str(i)))
    ex.spin_until_idle()
    assert len(statuses(reports, "/fast")) == 1
    for i in range(60):
        pub.publish(String(data=str(i)))
    ex.spin_until_idle()
    assert [f["dropped"] for f in statuses(reports, "/fast")] == ["8", "114"]  # 8 + 48 + 58


def test_a_latest_only_queue_drops_without_a_warning(context: Context, caplog: pytest.LogCaptureFixture) -> None:
    """Depth 1 (a camera_info or /clock subscription) keeps the newest message by design: its drops are
    counted, not warned about or reported; a deeper queue's still are."""
    node = Node("slow", NodeOptions(context=context, parameter_overrides={"use_sim_time": True}))
    reports: list[Any] = []
    monitor = Node("monitor", NodeOptions(context=context))
    monitor.create_subscription("physpose_msgs/msg/NodeStatus", "/node_status", reports.append, QoS(depth=100))
    latest = node.create_subscription("std_msgs/msg/String", "/info", lambda m: None, SENSOR_DATA.with_depth(1))
    reliable = node.create_subscription("std_msgs/msg/String", "/latest", lambda m: None, LATEST)
    deep = node.create_subscription("std_msgs/msg/String", "/deep", lambda m: None, QoS(depth=2))
    talker = Node("talker", NodeOptions(context=context))
    pubs = [talker.create_publisher("std_msgs/msg/String", t) for t in ("/info", "/latest", "/deep")]
    clock = talker.create_publisher("rosgraph_msgs/msg/Clock", "/clock")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(monitor)
    ex.spin_until_idle()  # running (drops before the first check are a start-up's, not warned)
    for i in range(10):
        for pub in pubs:
            pub.publish(String(data=str(i)))
        clock.publish(msg_class("rosgraph_msgs/msg/Clock")(clock=time_from_ns((i + 1) * 10**9)))
    with caplog.at_level(logging.WARNING):
        ex.spin_until_idle()
    assert latest.dropped == 9 and reliable.dropped == 9 and deep.dropped == 8
    assert node.messages_lost[0] >= 26  # /clock's own drops count too
    assert "/deep lost messages" in caplog.text
    for topic in ("/info", "/latest", "/clock"):
        assert f"{topic} lost" not in caplog.text
        assert statuses(reports, topic) == []
    assert len(statuses(reports, "/deep")) == 1


def test_undecodable_local_payloads_are_reported(context: Context) -> None:
    node = Node("listener", NodeOptions(context=context))
    reports: list[Any] = []
    node.create_subscription("physpose_msgs/msg/NodeStatus", "/node_status", reports.append)
    got: list[Any] = []
    sub = node.create_subscription("std_msgs/msg/String", "/in", got.append)
    player = Node("player", NodeOptions(context=context)).create_publisher("std_msgs/msg/String", "/in")
    player.publish_serialized(GARBAGE)
    player.publish_serialized(bytes(serialize(String(data="good"))))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.spin_until_idle()
    assert [m.data for m in got] == ["good"] and sub.decode_errors == 1
    [found] = statuses(reports, "/in")
    assert found["decode_errors"] == "1" and found["dropped"] == "0"
    assert "undecodable" in reports[0].message and "std_msgs/msg/String" in reports[0].message


def test_undecodable_remote_payloads_are_reported(zenoh_endpoint: str) -> None:
    with Context(ZenohSettings(endpoint=zenoh_endpoint)) as ctx:
        node = Node("listener", NodeOptions(context=ctx))
        reports: list[Any] = []
        node.create_subscription("physpose_msgs/msg/NodeStatus", "/node_status", reports.append)
        got: list[Any] = []
        sub = node.create_subscription("std_msgs/msg/String", "/in", got.append)
        session = open_client(zenoh_endpoint)
        try:
            key = data_key(0, "/in", "std_msgs/msg/String")
            assert wait_for(lambda: bool(list(session.liveliness().get("@ros2_lv/0/**/MS/**", timeout=1.0))))
            for _ in range(3):
                session.put(key, GARBAGE)
            session.put(key, bytes(serialize(String(data="good"))))
            ex = SingleThreadedExecutor()
            ex.add_node(node)
            assert wait_for(lambda: len(got) == 1, spin=ex)
        finally:
            session.close()
    assert sub.decode_errors == 3
    assert [f["decode_errors"] for f in statuses(reports, "/in")] == ["1"]  # the first; the next at 100


def write_bag(path: Path, bad_at: set[int]) -> None:
    with BagWriter(path) as writer:
        writer.add_channel("/image", "sensor_msgs/msg/Image")
        for i in range(6):
            stamp = 1_000_000_000 + i * 33_333_333
            image = image_from_array(np.full((4, 6, 3), i, np.uint8), "rgb8", stamp, "cam")
            writer.write("/image", stamp, GARBAGE if i in bad_at else serialize(image))


def test_lockstep_counts_undecodable_inputs(tmp_path: Path) -> None:
    from physpose.nodes.demo import Relay

    bag = tmp_path / "in.mcap"
    write_bag(bag, {2, 4})
    with Lockstep(bag, output=tmp_path / "out.mcap", record=["/image_small"]) as replay:
        replay.add_node(Relay(replay.options(name="relay", scale=2)))
        result = replay.run()
    assert result.messages_in == 6 and result.outputs == {"/image_small": 4}
    assert (result.callback_errors, result.decode_errors, result.dropped) == (0, 2, 0)


def test_bag_play_lockstep_summary_names_undecodable_inputs(tmp_path: Path, processes: Any) -> None:
    bag = tmp_path / "in.mcap"
    write_bag(bag, {3})
    graph = tmp_path / "graph.launch.yaml"
    graph.write_text("launch:\n  - node: {exec: relay, name: relay}\n")
    result = processes.run("bag", "play", str(bag), "--lockstep", "--graph", str(graph), "-o", str(tmp_path / "o.mcap"))
    assert "0 callback errors, 1 undecodable messages, 0 dropped" in result.stdout, result.stdout + result.stderr
    assert result.returncode == 1


def test_a_sensor_streams_backlog_before_the_first_spin_is_counted_not_warned(
    context: Context, caplog: pytest.LogCaptureFixture
) -> None:
    """A live camera's frames that overflow a queue while its process is still building nodes (before the
    node's first check) are counted, not warned about; what it drops once running is warned as any loss (the
    first, then every 100th)."""
    node = Node("slow", NodeOptions(context=context))
    reports: list[Any] = []
    monitor = Node("monitor", NodeOptions(context=context))
    monitor.create_subscription("physpose_msgs/msg/NodeStatus", "/node_status", reports.append, QoS(depth=100))
    camera = node.create_subscription("std_msgs/msg/String", "/camera", lambda m: None, SENSOR_DATA.with_depth(3))
    talker = Node("talker", NodeOptions(context=context))
    pub = talker.create_publisher("std_msgs/msg/String", "/camera", SENSOR_DATA)
    for i in range(10):
        pub.publish(String(data=str(i)))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    ex.add_node(monitor)
    with caplog.at_level(logging.WARNING):
        ex.spin_until_idle()
        assert camera.dropped == 7 and node.messages_lost[0] == 7
        assert "/camera lost" not in caplog.text and statuses(reports, "/camera") == []
        for i in range(5):  # running now: a burst the callback cannot keep up with
            pub.publish(String(data=str(i)))
        ex.spin_until_idle()
    assert camera.dropped == 9
    assert "subscription /camera lost messages: 2 dropped (queue depth 3)" in caplog.text
    assert [f["dropped"] for f in statuses(reports, "/camera")] == ["2"]
