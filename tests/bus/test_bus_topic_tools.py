"""`physpose topic pub/echo` as two separate processes with nothing else running, QoS options of the
topic tools, and field values checked before anything is sent."""

from __future__ import annotations

import subprocess
from typing import Any

import pytest
import yaml

from physpose.bus import ZenohSettings
from physpose.interfaces import InterfaceError, message_from_dict, msg_class
from physpose.node import Context, Node, NodeOptions
from physpose.qos import Durability, QoS, Reliability, subscription_qos_for

String = msg_class("std_msgs/msg/String")


def printed(stdout: str) -> list[Any]:
    """The `data` fields of the messages `topic echo` printed (YAML documents)."""
    return [doc["data"] for doc in yaml.safe_load_all(stdout) if doc]


def finish(proc: subprocess.Popen[str], timeout: float = 60.0) -> tuple[int, str]:
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        pytest.fail(f"{proc.args} still running after {timeout} s; it printed:\n{out}")
    return proc.returncode, out


def test_pub_then_echo_in_two_processes_with_no_rendezvous_running(processes: Any) -> None:
    pub = processes.start("topic", "pub", "/say", "std_msgs/msg/String", "{data: hello}", "-r", "5")
    echo = processes.run("topic", "echo", "/say", "--once", "--wait", "20", timeout=60)
    assert echo.returncode == 0, echo.stderr
    assert printed(echo.stdout) == ["hello"]
    assert pub.poll() is None, pub.stdout.read() if pub.stdout else ""


def test_echo_then_pub_in_two_processes_with_no_rendezvous_running(processes: Any) -> None:
    echo = processes.start("topic", "echo", "/say", "std_msgs/msg/String", "--once")
    # the publisher waits (-w) until the echo's subscription matches, then sends one message
    pub = processes.run("topic", "pub", "/say", "std_msgs/msg/String", "{data: hi}", "--once", "-w", "30", timeout=60)
    code, out = finish(echo)
    assert code == 0, out
    assert printed(out) == ["hi"]
    assert pub.returncode == 0, pub.stderr


def test_echo_picks_up_a_latched_topic(zenoh_endpoint: str, processes: Any) -> None:
    with Context(ZenohSettings(endpoint=zenoh_endpoint)) as ctx:
        pub = Node("map_server", NodeOptions(context=ctx)).create_publisher(
            "std_msgs/msg/String", "/latched", QoS(depth=3, durability=Durability.TRANSIENT_LOCAL)
        )
        for text in ("a", "b", "c"):
            pub.publish(String(data=text))
        asked = processes.run(
            "topic", "echo", "/latched", "--qos-durability", "transient_local", "--qos-depth", "3", "-n", "3"
        )
        assert asked.returncode == 0, asked.stderr
        assert printed(asked.stdout) == ["a", "b", "c"]
        # left open, the QoS follows the publishers' (as ros2 topic echo): transient local here
        adapted = processes.run("topic", "echo", "/latched", "-n", "3")
        assert adapted.returncode == 0, adapted.stderr
        assert adapted.stdout == asked.stdout


def test_a_transient_local_pub_serves_a_later_echo(processes: Any) -> None:
    pub = processes.start(
        "topic",
        "pub",
        "/kept",
        "std_msgs/msg/String",
        "{data: kept}",
        "-t",
        "1",
        "-w",
        "0",
        "--qos-durability",
        "transient_local",
        "--keep-alive",
        "60",
    )
    assert pub.stdout is not None
    line = pub.stdout.readline()
    assert line.startswith("publishing #1"), line
    echo = processes.run("topic", "echo", "/kept", "--qos-durability", "transient_local", "--once")
    assert echo.returncode == 0, echo.stderr
    assert printed(echo.stdout) == ["kept"]


@pytest.mark.parametrize("subscriber", [False, True])
def test_out_of_range_values_are_one_error_line(subscriber: bool, zenoh_endpoint: str, processes: Any) -> None:
    with Context(ZenohSettings(endpoint=zenoh_endpoint)) as ctx:
        if subscriber:
            Node("sink", NodeOptions(context=ctx)).create_subscription("std_msgs/msg/UInt8", "/x", lambda m: None)
        result = processes.run("topic", "pub", "/x", "std_msgs/msg/UInt8", "{data: 300}", "--once")
    assert result.returncode == 2, result.stdout + result.stderr
    assert result.stderr.splitlines() == ["physpose topic: error: data must be an integer in [0, 255] (uint8), not 300"]
    assert result.stdout == ""  # nothing was published


def test_bad_qos_options_are_one_error_line(processes: Any) -> None:
    result = processes.run("topic", "echo", "/x", "std_msgs/msg/String", "--qos-depth", "0")
    assert (
        result.returncode == 2
        and result.stderr.strip() == "physpose topic: error: --qos-depth must be at least 1, not 0"
    )
    result = processes.run("topic", "pub", "/x", "std_msgs/msg/String", "--qos-durability", "latched")
    assert result.returncode == 2 and "invalid choice: 'latched'" in result.stderr


@pytest.mark.parametrize(
    ("msg_type", "values", "message"),
    [
        ("std_msgs/msg/Int8", {"data": -129}, "data must be an integer in [-128, 127] (int8), not -129"),
        ("std_msgs/msg/UInt64", {"data": -1}, "data must be an integer in [0, 18446744073709551615] (uint64)"),
        ("std_msgs/msg/Int64", {"data": 2**63}, "(int64), not 9223372036854775808"),
        ("std_msgs/msg/Float32", {"data": 1e39}, "data is out of the range of a float32"),
        ("std_msgs/msg/UInt8MultiArray", {"data": [1, 256]}, "data[1] must be an integer in [0, 255] (uint8)"),
        ("std_msgs/msg/Char", {"data": 256}, "data must be an integer in [0, 255] (char)"),
        (
            "sensor_msgs/msg/Image",
            {"header": {"stamp": {"sec": 2**31}}},
            "header.stamp.sec must be an integer in [-2147483648, 2147483647] (int32)",
        ),
    ],
)
def test_message_from_dict_checks_ranges(msg_type: str, values: dict[str, Any], message: str) -> None:
    with pytest.raises(InterfaceError) as err:
        message_from_dict(msg_type, values)
    assert message in str(err.value)


def test_message_from_dict_keeps_values_at_the_limits() -> None:
    assert message_from_dict("std_msgs/msg/UInt8", {"data": 255}).data == 255
    assert message_from_dict("std_msgs/msg/Int64", {"data": -(2**63)}).data == -(2**63)
    assert message_from_dict("std_msgs/msg/Float32", {"data": float("inf")}).data == float("inf")
    assert message_from_dict("std_msgs/msg/UInt8MultiArray", {"data": [0, 255]}).data.tolist() == [0, 255]


def test_subscription_qos_for_what_publishers_offer() -> None:
    latched = QoS(depth=3, durability=Durability.TRANSIENT_LOCAL)
    lossy = QoS(depth=5, reliability=Reliability.BEST_EFFORT)
    assert subscription_qos_for([]) == QoS()
    assert subscription_qos_for([latched]) == QoS(depth=10, durability=Durability.TRANSIENT_LOCAL)
    assert subscription_qos_for([latched.with_depth(50)]).depth == 50
    assert subscription_qos_for([latched, lossy]) == QoS(depth=10, reliability=Reliability.BEST_EFFORT)
