"""The player's /clock schedule: absolute deadlines start + k·period, no drift, late ticks skipped and counted."""

from __future__ import annotations

from pathlib import Path

import pytest
from bagsamples import samples, write_samples
from physpose.nodes.bag_nodes import Player, TickSchedule

from physpose.interfaces import ns_from_time
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
from physpose.qos import QoS

START = 5_000_000_000


def test_deadlines_are_absolute_and_do_not_drift_when_every_tick_is_a_little_late() -> None:
    ticks = TickSchedule(START, 30.0)
    assert ticks.deadline == START
    for k in range(1, 9001):  # five minutes at 30 Hz, each tick done 0.9 ms after its deadline
        ticks.advance(ticks.deadline + 900_000)
        assert ticks.deadline == START + round(k * 1e9 / 30.0)
    assert ticks.skipped == 0
    assert ticks.deadline == START + 300_000_000_000  # exactly 5 min later: 9000 ticks, no summed rounding
    # the old rule, next = now + period, had drifted by 9000 × 0.9 ms in the same ticks
    old = START
    for _ in range(9000):
        old = old + 900_000 + round(1e9 / 30.0)
    assert old - ticks.deadline > 8_000_000_000


def test_a_tick_late_by_more_than_a_period_skips_ahead_onto_the_grid_and_counts() -> None:
    ticks = TickSchedule(START, 10.0)  # 100 ms
    ticks.advance(START)  # tick 0 on time
    assert ticks.deadline == START + 100_000_000
    # tick 1 done 350 ms late (at 450 ms): ticks 2 and 3 are more than a period over and skipped;
    # tick 4 (due at 400 ms, 50 ms over) is next, at once
    ticks.advance(START + 100_000_000 + 350_000_000)
    assert (ticks.index, ticks.skipped, ticks.deadline) == (4, 2, START + 400_000_000)
    ticks.advance(START + 460_000_000)  # tick 4 done 60 ms late: less than a period, nothing skipped
    assert (ticks.index, ticks.skipped, ticks.deadline) == (5, 2, START + 500_000_000)
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="tick rate"):
            TickSchedule(START, bad)


def test_the_player_publishes_or_skips_every_clock_tick_of_the_bag(tmp_path: Path) -> None:
    items = samples(21, period_ns=25_000_000)  # 0.5 s of bag
    write_samples(tmp_path / "c.mcap", items)
    with Context() as context:
        clock: list[int] = []
        sink = Node("sink", NodeOptions(context=context))
        sink.create_subscription(
            "rosgraph_msgs/msg/Clock", "/clock", lambda m: clock.append(ns_from_time(m.clock)), QoS(depth=10000)
        )
        player = Player(
            NodeOptions(context=context, parameter_overrides={"bag": [str(tmp_path / "c.mcap")], "clock": 40.0})
        )
        assert player.wait(60.0)
        player.destroy_node()
        spin = SingleThreadedExecutor()
        spin.add_node(sink)
        spin.spin_until_idle()
        sink.destroy_node()
    ticks = player.clock_schedule
    assert ticks is not None and ticks.rate_hz == 40.0
    assert len(clock) == player.clock_published and clock == sorted(clock)
    # tick 0 went out at the start; every tick since was published or skipped, none left behind
    assert player.clock_published + player.clock_skipped == ticks.index
    assert ticks.index >= 0.5 * 40 - 1  # the whole 0.5 s of bag at 40 Hz, however loaded the machine


def test_the_player_refuses_a_clock_rate_that_is_not_a_finite_number(tmp_path: Path) -> None:
    write_samples(tmp_path / "c.mcap", samples(2))
    with Context() as context:
        for bad in (float("inf"), float("nan")):
            with pytest.raises(ValueError, match=r"parameter clock must be within \(0, inf\) or 0.0 \(off\)"):
                Player(
                    NodeOptions(context=context, parameter_overrides={"bag": [str(tmp_path / "c.mcap")], "clock": bad})
                )
