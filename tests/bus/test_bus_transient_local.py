"""Transient local (latched) topics over Zenoh, as rmw_zenoh does them: zenoh-ext AdvancedPublisher with a
cache of `depth` samples, and AdvancedSubscriber with history and late-publisher detection.

Checked both ways against rmw_zenoh's conventions: a zenoh-ext AdvancedSubscriber / AdvancedPublisher
declared exactly as rmw_zenoh declares them, and the independent SDK (its subscriber queries the
`<key>/@adv/pub/<zid>/**` cache the way rmw_zenoh's does; its publisher has no cache).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh
import zenoh.ext
from bushelpers import open_peer
from rosbags.typesys import Stores, get_typestore

from physpose.bus import BusError, ZenohSettings
from physpose.bus.keys import attachment, data_key, parse_attachment
from physpose.interfaces import deserialize, msg_class, serialize
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
from physpose.qos import Durability, QoS, Reliability
from physpose.testing import wait_for

String = msg_class("std_msgs/msg/String")
LATCHED = QoS(depth=5, durability=Durability.TRANSIENT_LOCAL)


@pytest.fixture
def pair(zenoh_endpoint: str) -> Iterator[tuple[Context, Context]]:
    first = Context(ZenohSettings(endpoint=zenoh_endpoint))
    second = Context(ZenohSettings(endpoint=zenoh_endpoint))
    try:
        assert (first.bus.role, second.bus.role) == ("router", "client")
        yield first, second
    finally:
        second.close()
        first.close()


def spin_collect(node: Node, got: list[Any], count: int) -> None:
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    assert wait_for(lambda: len(got) >= count, spin=ex), [m.data for m in got]
    ex.spin_for(0.5)  # nothing more must come (a duplicate, or an older sample)


def test_a_late_joiner_gets_the_last_depth_messages_in_order(pair: tuple[Context, Context]) -> None:
    a, b = pair
    talker = Node("latched", NodeOptions(context=a))
    pub = talker.create_publisher("std_msgs/msg/String", "/map", LATCHED)
    for i in range(8):
        pub.publish(String(data=f"m{i}"))
    remote: list[Any] = []
    late = Node("late", NodeOptions(context=b))
    late.create_subscription("std_msgs/msg/String", "/map", remote.append, LATCHED)
    spin_collect(late, remote, 5)
    assert [m.data for m in remote] == ["m3", "m4", "m5", "m6", "m7"]
    # a late subscription of the publisher's own process gets the in-process cache, not a second copy
    local: list[Any] = []
    talker.create_subscription("std_msgs/msg/String", "/map", local.append, LATCHED)
    spin_collect(talker, local, 5)
    assert [m.data for m in local] == ["m3", "m4", "m5", "m6", "m7"]


def test_an_rmw_zenoh_late_subscriber_gets_the_cache(zenoh_endpoint: str) -> None:
    """physpose publisher → a late AdvancedSubscriber declared as rmw_zenoh declares a transient-local one."""
    with Context(ZenohSettings(endpoint=zenoh_endpoint)) as ctx:
        pub = Node("latched", NodeOptions(context=ctx)).create_publisher(
            "std_msgs/msg/String", "/map", QoS(depth=3, durability=Durability.TRANSIENT_LOCAL)
        )
        for i in range(4):
            pub.publish(String(data=f"m{i}"))
        peer = open_peer(zenoh_endpoint)
        got: list[tuple[str, bytes, bytes]] = []
        try:
            sub = zenoh.ext.declare_advanced_subscriber(
                peer,
                data_key(0, "/map", "std_msgs/msg/String"),
                lambda s: got.append((str(s.key_expr), s.payload.to_bytes(), s.attachment.to_bytes())),
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=3),
                recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True),
                subscriber_detection=True,
            )
            assert wait_for(lambda: len(got) >= 3), got
            pub.publish(String(data="live"))
            assert wait_for(lambda: len(got) >= 4), got
            sub.undeclare()
        finally:
            peer.close()
    assert [deserialize(p, "std_msgs/msg/String").data for _, p, _ in got] == ["m1", "m2", "m3", "live"]
    assert {k for k, _, _ in got} == {data_key(0, "/map", "std_msgs/msg/String")}
    parsed = [parse_attachment(a) for _, _, a in got]
    assert all(p is not None for p in parsed)
    assert [p[0] for p in parsed if p] == [2, 3, 4, 5]  # the publisher's sequence numbers


def test_a_physpose_late_subscriber_gets_an_rmw_zenoh_publishers_cache(
    pair: tuple[Context, Context], zenoh_endpoint: str
) -> None:
    """An AdvancedPublisher declared as rmw_zenoh declares a reliable transient-local one → physpose late joiner."""
    _, b = pair
    peer = open_peer(zenoh_endpoint)
    try:
        key = data_key(0, "/robot_description", "std_msgs/msg/String")
        apub = zenoh.ext.declare_advanced_publisher(
            peer,
            key,
            encoding=zenoh.Encoding.APPLICATION_CDR,
            reliability=zenoh.Reliability.RELIABLE,
            congestion_control=zenoh.CongestionControl.DROP,
            cache=zenoh.ext.CacheConfig(4),
            publisher_detection=True,
            sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=0.5),
        )
        gid = bytes(range(16))
        for i in range(6):
            apub.put(bytes(serialize(String(data=f"urdf{i}"))), attachment=attachment(i + 1, 1000 + i, gid))
        late = Node("late", NodeOptions(context=b))
        got: list[Any] = []
        raw: list[Any] = []
        qos = QoS(depth=4, durability=Durability.TRANSIENT_LOCAL)
        late.create_subscription("std_msgs/msg/String", "/robot_description", got.append, qos)
        late.create_subscription("std_msgs/msg/String", "/robot_description", raw.append, qos, raw=True)
        spin_collect(late, got, 4)
        assert [m.data for m in got] == ["urdf2", "urdf3", "urdf4", "urdf5"]
        assert [(m.sequence, m.source_timestamp_ns) for m in raw] == [(3, 1002), (4, 1003), (5, 1004), (6, 1005)]
        apub.undeclare()
    finally:
        peer.close()


def test_the_independent_sdk_late_subscriber_gets_a_latched_message(sdk: Any, zenoh_endpoint: str) -> None:
    port = int(zenoh_endpoint.rsplit(":", 1)[1])
    type_hash = get_typestore(Stores.ROS2_JAZZY).hash_rihs01("std_msgs/msg/String")
    with Context(ZenohSettings(endpoint=zenoh_endpoint)) as ctx:
        pub = Node("latched", NodeOptions(context=ctx)).create_publisher(
            "std_msgs/msg/String", "/map", QoS(depth=1, durability=Durability.TRANSIENT_LOCAL)
        )
        pub.publish(String(data="old"))
        pub.publish(String(data="the map"))
        got: list[Any] = []
        sub = sdk.ROS2Subscriber(
            "/map",
            "std_msgs/msg/String",
            lambda m: got.append(m.data),
            router_port=port,
            type_hash=type_hash,
            qos=sdk.qos.QosProfile(durability=sdk.qos.QosDurability.TRANSIENT_LOCAL, history_depth=1),
        )
        try:
            assert wait_for(lambda: len(got) >= 1), got
            assert got == ["the map"]
        finally:
            sub.close()


def test_a_config_without_timestamping_is_one_clear_error(tmp_path: Path, zenoh_endpoint: str) -> None:
    """zenoh-ext orders a best-effort publisher's cache by timestamps (a reliable one's by sequence numbers)."""
    config = tmp_path / "zenoh.json5"
    settings = {
        "mode": "router",
        "listen": {"endpoints": [zenoh_endpoint]},
        "scouting": {"multicast": {"enabled": False}},
        "timestamping": {"enabled": False},
    }
    config.write_text(json.dumps(settings))
    with Context(ZenohSettings(config_file=config)) as ctx:
        node = Node("latched", NodeOptions(context=ctx))
        with pytest.raises(BusError) as err:
            node.create_publisher(
                "std_msgs/msg/String",
                "/map",
                QoS(depth=5, reliability=Reliability.BEST_EFFORT, durability=Durability.TRANSIENT_LOCAL),
            )
        assert str(err.value).startswith("publisher on /map: cannot declare its transient-local cache: ")
        assert "timestamping" in str(err.value) and "\n" not in str(err.value) and ".rs:" not in str(err.value)
        node.create_publisher("std_msgs/msg/String", "/reliable_map", LATCHED)
        node.create_publisher("std_msgs/msg/String", "/chatter")
