"""The Zenoh transport with real sessions on loopback: in one process and between processes."""

from __future__ import annotations

import functools
import json
import signal
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import zenoh

from physpose.bus import ZenohSettings
from physpose.bus.keys import data_key, parse_attachment
from physpose.interfaces import array_from_image, msg_class, serialize
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
from physpose.qos import TRANSIENT_LOCAL, QoS
from physpose.testing import wait_for

String = msg_class("std_msgs/msg/String")


@pytest.fixture
def pair(zenoh_endpoint: str) -> Iterator[tuple[Context, Context]]:
    """Two contexts joined over Zenoh: the first hosts the rendezvous, the second is a client."""
    first = Context(ZenohSettings(endpoint=zenoh_endpoint))
    second = Context(ZenohSettings(endpoint=zenoh_endpoint))
    try:
        assert (first.bus.role, second.bus.role) == ("router", "client")
        yield first, second
    finally:
        second.close()
        first.close()


def raw_session(endpoint: str) -> Any:
    cfg = {
        "mode": "client",
        "connect": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))


def _has(items: list[Any], n: int) -> bool:
    return len(items) == n


def test_remote_delivery_without_local_duplicates(pair: tuple[Context, Context]) -> None:
    a, b = pair
    talker, listener = Node("talker", NodeOptions(context=a)), Node("listener", NodeOptions(context=b))
    remote: list[Any] = []
    local: list[Any] = []
    listener.create_subscription("std_msgs/msg/String", "/chatter", remote.append, QoS(depth=50))
    talker.create_subscription("std_msgs/msg/String", "/chatter", local.append, QoS(depth=50))
    pub = talker.create_publisher("std_msgs/msg/String", "/chatter")
    assert wait_for(lambda: pub.subscription_count == 2)
    ex = SingleThreadedExecutor()
    ex.add_node(listener)
    ex.add_node(talker)
    for i in range(20):  # paced: publishers DROP under congestion (as rmw_zenoh's keep-last ones do)
        pub.publish(String(data=str(i)))
        assert wait_for(functools.partial(_has, remote, i + 1), spin=ex), f"message {i} never arrived"
    ex.spin_until_idle()
    assert [m.data for m in remote] == [str(i) for i in range(20)]
    assert len(local) == 20  # the in-process copy only, not a second one back through Zenoh


def test_samples_follow_rmw_zenoh_conventions(pair: tuple[Context, Context], zenoh_endpoint: str) -> None:
    a, _ = pair
    talker = Node("talker", NodeOptions(context=a, namespace="/robot"))
    pub = talker.create_publisher("std_msgs/msg/String", "chatter")
    session = raw_session(zenoh_endpoint)
    try:
        seen: list[Any] = []
        sub = session.declare_subscriber(
            "0/robot/chatter/**",
            lambda s: seen.append((str(s.key_expr), s.payload.to_bytes(), s.attachment.to_bytes(), str(s.encoding))),
        )
        assert wait_for(lambda: pub.subscription_count == 1)
        pub.publish(String(data="hi"))
        pub.publish(String(data="there"))
        assert wait_for(lambda: len(seen) == 2)
        key, payload, attachment, encoding = seen[0]
        assert (
            key
            == data_key(0, "/robot/chatter", "std_msgs/msg/String")
            == (
                "0/robot/chatter/std_msgs::msg::dds_::String_/"
                "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
            )
        )
        assert payload == bytes(serialize(String(data="hi")))
        assert encoding.startswith("application/cdr")
        assert len(attachment) == 33
        seq1, stamp1, gid1 = parse_attachment(attachment)  # type: ignore[misc]
        seq2, stamp2, gid2 = parse_attachment(seen[1][2])  # type: ignore[misc]
        assert (seq1, seq2) == (1, 2) and gid1 == gid2 and 0 < stamp2 - stamp1 < 1e9
        tokens = [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**", timeout=2.0) if r.ok]
        zid = a.bus.zid
        assert any(t.startswith(f"@ros2_lv/0/{zid}/") and t.endswith("/NN/%/%robot/talker") for t in tokens)
        assert any(
            "/MP/%/%robot/talker/%robot%chatter/std_msgs::msg::dds_::String_/RIHS01_" in t
            and t.endswith("/::,10:,:,:,,")
            for t in tokens
        )
        sub.undeclare()
    finally:
        session.close()


def test_foreign_garbage_and_wrong_types_are_counted(pair: tuple[Context, Context], zenoh_endpoint: str) -> None:
    _, b = pair
    listener = Node("listener", NodeOptions(context=b))
    good: list[Any] = []
    sub = listener.create_subscription("sensor_msgs/msg/Image", "/image", good.append)
    session = raw_session(zenoh_endpoint)
    try:
        key = data_key(0, "/image", "sensor_msgs/msg/Image")
        image_pub = session.declare_publisher(key)
        string_pub = session.declare_publisher(data_key(0, "/image", "std_msgs/msg/String"))
        # the raw session knows the subscription once both publishers match it
        assert wait_for(lambda: image_pub.matching_status.matching and string_pub.matching_status.matching, 30)
        image_pub.put(b"\x00\x01\x00\x00garbage")  # malformed CDR
        string_pub.put(bytes(serialize(String(data="x"))))  # wrong type
        image = msg_class("sensor_msgs/msg/Image")(
            header=msg_class("std_msgs/msg/Header")(
                stamp=msg_class("builtin_interfaces/msg/Time")(sec=1, nanosec=0), frame_id="c"
            ),
            height=1,
            width=2,
            encoding="mono8",
            is_bigendian=0,
            step=2,
            data=np.array([7, 8], np.uint8),
        )
        image_pub.put(bytes(serialize(image)))
        ex = SingleThreadedExecutor()
        ex.add_node(listener)
        assert wait_for(lambda: len(good) == 1, spin=ex)
        assert sub.errors == 2
        assert array_from_image(good[0]).tolist() == [[7, 8]]
    finally:
        session.close()


def test_transient_local_over_zenoh(pair: tuple[Context, Context]) -> None:
    a, b = pair
    pub = Node("latched", NodeOptions(context=a)).create_publisher("std_msgs/msg/String", "/map", TRANSIENT_LOCAL)
    pub.publish(String(data="the map"))
    late = Node("late", NodeOptions(context=b))
    got: list[Any] = []
    late.create_subscription("std_msgs/msg/String", "/map", got.append, TRANSIENT_LOCAL)
    ex = SingleThreadedExecutor()
    ex.add_node(late)
    assert wait_for(lambda: len(got) == 1, spin=ex)
    assert got[0].data == "the map"


def test_graph_lists_remote_nodes_and_topics(pair: tuple[Context, Context]) -> None:
    a, b = pair
    Node("cam", NodeOptions(context=a, namespace="/robot")).create_publisher("sensor_msgs/msg/Image", "image")
    assert wait_for(lambda: "/robot/cam" in b.bus.node_names(timeout_s=0.5), 30)
    assert wait_for(lambda: any(not e.local for e in b.bus.endpoints()), 30)
    pubs = [e for e in b.bus.endpoints() if e.kind == "publisher" and not e.local]
    assert [(e.topic, e.type_name, e.node) for e in pubs] == [("/robot/image", "sensor_msgs/msg/Image", "/robot/cam")]


def test_images_at_30_hz_between_processes_all_arrive(processes: Any, zenoh_endpoint: str) -> None:
    """A talker process publishes 640x480 rgb8 at 30 Hz; this process must receive every frame."""
    with Context(ZenohSettings(endpoint=zenoh_endpoint)) as ctx:
        node = Node("receiver", NodeOptions(context=ctx))
        counts: list[int] = []
        node.create_subscription(
            "sensor_msgs/msg/Image", "/cam/image", lambda m: counts.append(int(array_from_image(m)[0, 0, 2]))
        )
        talker = processes.start(
            "run",
            "talker",
            "-p",
            "width:=640",
            "-p",
            "height:=480",
            "-p",
            "rate_hz:=30.0",
            "-r",
            "image:=/cam/image",
        )
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        assert wait_for(lambda: len(counts) >= 90, timeout=30, spin=ex), talker.stdout
        talker.send_signal(signal.SIGINT)
        assert talker.wait(timeout=10) == 0
        ex.spin_until_idle()
    steps = np.diff(counts) % 256
    assert np.all(steps == 1), f"gaps in the frame sequence: {counts}"


def test_cli_against_a_running_node(processes: Any, zenoh_endpoint: str) -> None:
    talker = processes.start("run", "talker", "-p", "rate_hz:=20.0", "--namespace", "/robot")
    deadline = time.monotonic() + 60  # the talker's start, on a loaded machine
    while "/robot/talker" not in (nodes := processes.run("node", "list")).stdout.split():
        assert talker.poll() is None and time.monotonic() < deadline, nodes.stdout + nodes.stderr
    assert nodes.returncode == 0
    topics = processes.run("topic", "list", "-t")
    assert "/robot/image [sensor_msgs/msg/Image]" in topics.stdout
    echo = processes.run("topic", "echo", "/robot/image", "--once")
    assert echo.returncode == 0, echo.stderr
    assert "encoding: rgb8" in echo.stdout and "frame_id: camera" in echo.stdout and "<uint8[230400]" in echo.stdout
    hz = processes.run("topic", "hz", "/robot/image", "--duration", "2.5")
    assert hz.returncode == 0, hz.stderr
    rates = [float(line.split(":")[1]) for line in hz.stdout.splitlines() if line.startswith("average rate")]
    assert rates and 12.0 < rates[-1] < 26.0, hz.stdout  # 20 Hz, with room for a loaded machine
    assert "std dev:" in hz.stdout and "window:" in hz.stdout
    talker.send_signal(signal.SIGTERM)
    assert talker.wait(timeout=10) == 0


def test_topic_pub_reaches_a_subscriber(processes: Any, zenoh_endpoint: str) -> None:
    with Context(ZenohSettings(endpoint=zenoh_endpoint)) as ctx:
        node = Node("sink", NodeOptions(context=ctx))
        got: list[Any] = []
        node.create_subscription("std_msgs/msg/String", "/say", got.append)
        result = processes.run("topic", "pub", "/say", "std_msgs/msg/String", "{data: hello}", "--once")
        assert result.returncode == 0, result.stderr
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        assert wait_for(lambda: len(got) == 1, spin=ex)
        assert got[0].data == "hello"


def test_large_payloads_between_processes_travel_in_shared_memory(processes: Any, zenoh_endpoint: str) -> None:
    """Zenoh 1.x moves payloads above 3 KB between processes of one machine through shared memory."""
    with Context(ZenohSettings(endpoint=zenoh_endpoint)):  # host the rendezvous, as a launch does
        talker = processes.start("run", "talker", "-r", "image:=/cam/image", "-p", "rate_hz:=20.0")
        session = raw_session(zenoh_endpoint)
        try:
            kinds: list[bool] = []
            sub = session.declare_subscriber("0/cam/image/**", lambda s: kinds.append(s.payload.as_shm() is not None))
            assert wait_for(lambda: len(kinds) >= 10, timeout=20), talker.stdout
            sub.undeclare()
            assert all(kinds[2:]), kinds  # the first samples may precede the shared-memory handshake
        finally:
            session.close()
        talker.send_signal(signal.SIGINT)
        assert talker.wait(timeout=10) == 0


def test_graph_listeners_hear_remote_and_local_changes(pair: tuple[Context, Context]) -> None:
    import threading

    a, b = pair
    changed = threading.Event()
    calls: list[None] = []
    remove = b.bus.add_graph_listener(lambda: (calls.append(None), changed.set()))
    probes = Node("probes", NodeOptions(context=a))
    probe_topics = iter(range(1000))

    def heard_a_probe() -> bool:  # b's liveliness subscriber reaches the router some time after it is declared
        probes.create_publisher("std_msgs/msg/String", f"probe_{next(probe_topics)}")
        return changed.wait(0.1)

    assert wait_for(heard_a_probe, 10.0), "b never heard a remote publisher appear"
    before = len(calls)
    Node("cam", NodeOptions(context=a)).create_publisher("sensor_msgs/msg/Image", "image")

    def heard_the_camera() -> bool:
        return len(calls) > before and "/image" in b.bus.publishers(timeout_s=0.2)

    assert wait_for(heard_the_camera, 5.0), "no notification for a remote publisher"
    changed.clear()
    Node("local", NodeOptions(context=b)).create_subscription("std_msgs/msg/String", "x", lambda m: None)
    assert changed.wait(1.0), "no notification for a local subscription"
    remove()  # no sleep needed: a removed listener is never called, however late a notification comes
    changed.clear()
    Node("later", NodeOptions(context=a)).create_publisher("std_msgs/msg/String", "y")
    assert not changed.wait(1.0), "a removed listener was still called"
