"""`--duration` counts from when every node is up, so a slow start on a loaded machine does not eat it."""

from __future__ import annotations

import threading
import time
from pathlib import Path

from conftest import write

from physpose.bus import ZenohSettings
from physpose.launch import parse_launch_file
from physpose.launch.runner import wait_until_up
from physpose.node import Context, Node, NodeOptions


def test_wait_until_up_returns_only_once_every_node_is_on_the_bus(tmp_path: Path, zenoh_endpoint: str) -> None:
    launch = write(
        tmp_path,
        "two.launch.yaml",
        """
        launch:
          - node: {pkg: physpose, exec: talker, name: first, namespace: /a}
          - node: {pkg: physpose, exec: listener, name: second}
        """,
    )
    description = parse_launch_file(launch)
    host = Context(ZenohSettings(endpoint=zenoh_endpoint))  # the launch's own session, hosting the rendezvous
    other = Context(ZenohSettings(endpoint=zenoh_endpoint))  # "the children"
    done = threading.Event()
    result: list[tuple[bool, float]] = []
    started = time.monotonic()
    waiter = threading.Thread(
        target=lambda: result.append((wait_until_up(host, description, 120.0, done), time.monotonic()))
    )
    try:
        waiter.start()
        first = Node("first", NodeOptions(context=other, namespace="/a"))
        time.sleep(0.5)  # a start that takes a while: the first node only (the test's own pace, not a sync)
        assert not result, "returned with a node missing"
        joined = time.monotonic()
        second = Node("second", NodeOptions(context=other))
        waiter.join(timeout=60)
        assert result and result[0][0] and result[0][1] >= joined > started
        first.destroy_node()
        second.destroy_node()
        # stopped while waiting: False, promptly
        done.set()
        assert wait_until_up(host, parse_launch_file(launch), 120.0, done) is False
    finally:
        done.set()
        other.close()
        host.close()
