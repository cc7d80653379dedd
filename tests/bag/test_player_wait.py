"""The player's start: it waits for its topics' subscribers and for the inputs of nodes in other processes
(wait_subscribed), over real Zenoh sessions, so that a process slow to start does not miss the bag."""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from bagsamples import samples, write_samples
from physpose.nodes.bag_nodes import Player

from physpose.bus import ZenohSettings
from physpose.node import Context, Node, NodeOptions, ParameterError
from physpose.qos import QoS
from physpose.testing import wait_for


@pytest.fixture
def pair(zenoh_endpoint: str) -> Iterator[tuple[Context, Context]]:
    """Two contexts joined over Zenoh, as two processes of a launch are: the first hosts the rendezvous."""
    first = Context(ZenohSettings(endpoint=zenoh_endpoint))
    second = Context(ZenohSettings(endpoint=zenoh_endpoint))
    try:
        yield first, second
    finally:
        second.close()
        first.close()


def _bag(tmp_path: Path) -> str:
    write_samples(tmp_path / "b.mcap", [s for s in samples(10) if s.topic == "/chatter"])
    return str(tmp_path / "b.mcap")


def test_count_subscribers_sees_this_process_and_the_others(pair: tuple[Context, Context]) -> None:
    a, b = pair
    here, there = Node("here", NodeOptions(context=a)), Node("there", NodeOptions(context=b))
    assert here.count_subscribers("/input") == 0
    here.create_subscription("std_msgs/msg/String", "/input", lambda m: None)
    assert here.count_subscribers("input") == 1  # a relative name, expanded as a subscription's would be
    there.create_subscription("std_msgs/msg/String", "/input", lambda m: None)
    assert wait_for(lambda: here.count_subscribers("/input") == 2)
    assert wait_for(lambda: there.count_subscribers("/input") == 2)


def test_the_player_waits_for_a_late_process_input(tmp_path: Path, pair: tuple[Context, Context]) -> None:
    a, b = pair
    got: list[Any] = []
    sink = Node("sink", NodeOptions(context=a))  # the played topic's subscriber is there from the start
    sink.create_subscription("std_msgs/msg/String", "/chatter", got.append, QoS(depth=100), raw=True)
    player = Player(
        NodeOptions(
            context=a,
            parameter_overrides={
                "bag": [_bag(tmp_path)],
                "topics": ["/chatter"],
                "rate": 20.0,
                "wait_matching": 120.0,
                "wait_subscribed": ["/late_input", ""],  # an empty entry (a launch file's conditional) is skipped
            },
        )
    )
    try:
        time.sleep(1.5)  # the window in which a player that did not wait would have played its 10 messages
        assert player.published == {"/chatter": 0} and not player.done.is_set()
        late = Node("late", NodeOptions(context=b))  # the other process's node, done loading its models
        late.create_subscription("std_msgs/msg/String", "/late_input", lambda m: None)
        assert player.wait(60) and player.error is None
        assert player.published == {"/chatter": 10}
    finally:
        player.destroy_node()


def test_the_player_plays_at_the_deadline_and_says_what_was_missing(
    tmp_path: Path, pair: tuple[Context, Context], caplog: pytest.LogCaptureFixture
) -> None:
    a, _ = pair
    sink = Node("sink", NodeOptions(context=a))
    sink.create_subscription("std_msgs/msg/String", "/chatter", lambda m: None)
    overrides = {
        "bag": [_bag(tmp_path)],
        "topics": ["/chatter"],
        "rate": 20.0,
        "wait_matching": 0.5,
        "wait_subscribed": ["/nobody"],
    }
    with caplog.at_level(logging.WARNING):
        player = Player(NodeOptions(context=a, parameter_overrides=overrides))
        try:
            assert player.wait(60) and player.published == {"/chatter": 10}
        finally:
            player.destroy_node()
    assert "no subscriber yet on /nobody" in caplog.text


def test_a_bad_wait_subscribed_name_is_a_parameter_error(tmp_path: Path, pair: tuple[Context, Context]) -> None:
    a, _ = pair
    overrides = {"bag": [_bag(tmp_path)], "wait_matching": 5.0, "wait_subscribed": ["/ok", "/not a topic"]}
    with pytest.raises(ParameterError, match=r"wait_subscribed: topic name '/not a topic'"):
        Player(NodeOptions(context=a, parameter_overrides=overrides))
