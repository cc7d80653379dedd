"""The Node API driven in-process: no processes, no network."""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from physpose.bus import BusError, SerializedMessage
from physpose.interfaces import deserialize, image_from_array, msg_class, serialize, time_from_ns
from physpose.node import Context, Node, NodeOptions, ParameterError, SingleThreadedExecutor, param
from physpose.qos import LATEST, TRANSIENT_LOCAL, QoS

String = msg_class("std_msgs/msg/String")


def make(context: Context, name: str = "n", **kwargs: Any) -> Node:
    return Node(name, NodeOptions(context=context, **kwargs))


def test_in_process_delivery_is_the_same_object(context: Context) -> None:
    a, b = make(context, "a"), make(context, "b")
    got: list[Any] = []
    b.create_subscription("sensor_msgs/msg/Image", "/image", got.append)
    pub = a.create_publisher("sensor_msgs/msg/Image", "/image")
    image = image_from_array(np.zeros((480, 640, 3), np.uint8), "rgb8", 1)
    pub.publish(image)
    executor = SingleThreadedExecutor()
    executor.add_node(b)
    executor.spin_until_idle()
    assert got == [image] and got[0] is image


def test_publishing_the_wrong_type_is_refused(context: Context) -> None:
    pub = make(context).create_publisher("std_msgs/msg/String", "x")
    with pytest.raises(BusError, match="publisher on /x sends std_msgs/msg/String"):
        pub.publish(msg_class("std_msgs/msg/Int32")(data=1))


def test_subscription_of_another_type_counts_an_error(context: Context, caplog: pytest.LogCaptureFixture) -> None:
    node = make(context)
    wrong = node.create_subscription("std_msgs/msg/Int32", "x", lambda m: None)
    right: list[Any] = []
    node.create_subscription("std_msgs/msg/String", "x", right.append)
    pub = node.create_publisher("std_msgs/msg/String", "x")
    with caplog.at_level(logging.ERROR):
        pub.publish(String(data="a"))
        pub.publish(String(data="b"))
    assert wrong.errors == 2 and len(wrong.queue) == 0
    assert (
        "topic /x: a local publisher sends std_msgs/msg/String but this subscription expects std_msgs/msg/Int32"
        in caplog.text
    )
    assert caplog.text.count("this subscription expects") == 1  # logged once, counted always
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.spin_until_idle()
    assert [m.data for m in right] == ["a", "b"]


def test_slow_subscriber_drops_oldest_and_never_blocks(context: Context) -> None:
    node = make(context)
    got: list[Any] = []
    sub = node.create_subscription("std_msgs/msg/String", "x", got.append, QoS(depth=5))
    latest = node.create_subscription("std_msgs/msg/String", "x", lambda m: None, LATEST)
    pub = node.create_publisher("std_msgs/msg/String", "x")
    start = time.perf_counter()
    for i in range(1000):
        pub.publish(String(data=str(i)))
    assert time.perf_counter() - start < 1.0
    assert (sub.queue.received, sub.dropped, len(sub.queue)) == (1000, 995, 5)
    assert latest.dropped == 999 and latest.take().data == "999"
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.spin_until_idle()
    assert [m.data for m in got] == ["995", "996", "997", "998", "999"]


def test_raw_subscriptions_and_serialized_publishing(context: Context) -> None:
    node = make(context)
    raw: list[SerializedMessage] = []
    typed: list[Any] = []
    node.create_subscription("std_msgs/msg/String", "x", raw.append, raw=True)
    node.create_subscription("std_msgs/msg/String", "x", typed.append)
    pub = node.create_publisher("std_msgs/msg/String", "x")
    pub.publish(String(data="obj"))
    pub.publish_serialized(serialize(String(data="bytes")))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.spin_until_idle()
    assert [deserialize(m.data, m.type_name).data for m in raw] == ["obj", "bytes"]
    assert [m.sequence for m in raw] == [1, 2]
    assert [m.data for m in typed] == ["obj", "bytes"]


def test_malformed_serialized_message_is_counted_not_raised(context: Context) -> None:
    node = make(context)
    sub = node.create_subscription("sensor_msgs/msg/Image", "img", lambda m: None)
    node.create_publisher("sensor_msgs/msg/Image", "img").publish_serialized(b"\x00\x01\x00\x00\x01")
    assert sub.errors == 1


def test_transient_local_reaches_late_subscribers(context: Context) -> None:
    node = make(context)
    pub = node.create_publisher("std_msgs/msg/String", "/config", TRANSIENT_LOCAL)
    pub.publish(String(data="v1"))
    pub.publish(String(data="v2"))
    got: list[Any] = []
    node.create_subscription("std_msgs/msg/String", "/config", got.append, TRANSIENT_LOCAL)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.spin_until_idle()
    assert [m.data for m in got] == ["v2"]


def test_remapping_and_namespaces_apply_to_topics(context: Context) -> None:
    node = make(context, "cam", namespace="/robot", remappings=["image:=/camera/rgb", "__node:=front"])
    assert node.fully_qualified_name == "/robot/front"
    assert node.create_publisher("sensor_msgs/msg/Image", "image").topic == "/camera/rgb"
    assert node.create_publisher("std_msgs/msg/String", "~/status").topic == "/robot/front/status"
    assert node.get_logger().name == "physpose.robot.front"


def test_callback_errors_are_contained_and_reported(context: Context) -> None:
    broken, healthy = make(context, "broken"), make(context, "healthy")
    statuses: list[Any] = []
    healthy.create_subscription("physpose_msgs/msg/NodeStatus", "/node_status", statuses.append)
    got: list[Any] = []

    def explode(msg: Any) -> None:
        raise RuntimeError("boom")

    broken.create_subscription("std_msgs/msg/String", "/x", explode)
    healthy.create_subscription("std_msgs/msg/String", "/x", got.append)
    pub = healthy.create_publisher("std_msgs/msg/String", "/x")
    executor = SingleThreadedExecutor()
    for n in (broken, healthy):
        executor.add_node(n)
    for i in range(3):
        pub.publish(String(data=str(i)))
        executor.spin_until_idle()
    assert len(got) == 3 and broken.callback_errors == 3
    assert statuses[-1].node == "/broken" and statuses[-1].level == 2 and "boom" in statuses[-1].message


@dataclass
class DemoParams:
    gain: float = param(1.5, "a gain")
    count: int = param(3, "a count")
    label: str = param("x", "a label")
    enabled: bool = param(True, "a switch")
    weights: list = param([1.0, 2.0], "some weights")  # type: ignore[type-arg]


class Demo(Node):
    Params = DemoParams
    params: DemoParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("demo", options)


def test_typed_parameters(context: Context) -> None:
    node = Demo(NodeOptions(context=context, parameter_overrides={"gain": 2, "weights": [3, 4], "label": 7}))
    assert node.params == DemoParams(gain=2.0, count=3, label="7", enabled=True, weights=[3.0, 4.0])
    assert isinstance(node.params.gain, float)
    assert node.get_parameter("count") == 3
    assert node.parameters["gain"].description == "a gain"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"count": 2.5}, "count expects int"),
        ({"enabled": "yes"}, "enabled expects bool"),
        ({"gain": True}, "gain expects float"),
        ({"weights": 3}, "weights expects a list"),
        ({"weights": ["a"]}, r"weights\[0\] expects float"),
    ],
)
def test_parameter_type_errors_name_node_and_parameter(
    context: Context, override: dict[str, Any], message: str
) -> None:
    with pytest.raises(ParameterError, match=f"node /demo: parameter {message}"):
        Demo(NodeOptions(context=context, parameter_overrides=override))


def test_unknown_parameter_override_is_refused(context: Context) -> None:
    node = Demo(NodeOptions(context=context, parameter_overrides={"gian": 2.0}))
    with pytest.raises(ParameterError, match="has no parameter gian"):
        node.check_overrides()


def test_params_file_with_wildcards(tmp_path: Path) -> None:
    from physpose.node.parameters import load_params_file

    path = tmp_path / "p.yaml"
    path.write_text(
        "/**:\n  ros__parameters:\n    use_sim_time: true\n"
        "/robot/demo:\n  ros__parameters:\n    gain: 4.0\n    nested: {a: 1}\n"
        "other:\n  ros__parameters:\n    gain: 9.0\n"
    )
    assert load_params_file(path, ["/robot/demo", "demo"]) == {
        "use_sim_time": True,
        "gain": 4.0,
        "nested.a": 1,
    }
    path.write_text("demo:\n  gain: 1\n")
    with pytest.raises(ParameterError, match="needs a 'ros__parameters' mapping"):
        load_params_file(path, ["demo"])
    with pytest.raises(ParameterError, match="cannot read parameters file"):
        load_params_file(tmp_path / "missing.yaml", ["demo"])


def test_sim_time_follows_clock_and_drives_timers(context: Context) -> None:
    node = make(context, "timed", parameter_overrides={"use_sim_time": True})
    ticks: list[int] = []
    node.create_timer(0.1, lambda: ticks.append(node.now_ns()))
    clock_pub = make(context, "clock").create_publisher("rosgraph_msgs/msg/Clock", "/clock")
    Clock = msg_class("rosgraph_msgs/msg/Clock")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.spin_until_idle()
    assert node.now_ns() == 0 and ticks == []
    for ms in (50, 100, 150, 250, 260):
        clock_pub.publish(Clock(clock=time_from_ns(ms * 1_000_000)))
        executor.spin_until_idle()
    assert ticks == [100_000_000, 250_000_000]  # 200 ms was skipped over, not fired late twice


def test_wall_timer_rate(context: Context) -> None:
    node = make(context)
    ticks: list[float] = []
    node.create_timer(0.02, lambda: ticks.append(time.monotonic()))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.spin_for(0.5)
    assert 20 <= len(ticks) <= 26


def test_the_node_registry_sees_a_package_installed_after_its_first_scan(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from physpose.node import available_nodes, load_node_class

    before = available_nodes()
    assert ("physpose", "talker") in before
    assert available_nodes() == before  # the second scan is the cached one
    site = tmp_path / "site"
    site.mkdir()
    monkeypatch.syspath_prepend(str(site))
    assert ("extra_nodes", "my_talker") not in available_nodes()
    info = site / "extra_nodes-1.0.dist-info"  # what pip writes on installing a package of nodes
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: extra_nodes\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[physpose.nodes]\nmy_talker = physpose.nodes.demo:Talker\n")
    os.utime(site, ns=(1, 1))  # the folder's mtime changes with the install, however coarse the clock
    found = available_nodes()
    assert ("extra_nodes", "my_talker") in found and set(before) <= set(found)
    assert load_node_class("extra_nodes", "my_talker").__name__ == "Talker"
