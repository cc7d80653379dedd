"""The first messages of a run carry the stream's stamps, never 0: the tracker's first frames hold nobody
(no track is confirmed yet), and their forecast is of those frames, not of the epoch; a planner given an
unstamped forecast stops without claiming an age of 1.8e9 s."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from physpose.nodes.planner import Planner
from physpose.nodes.trajectories import TrajectoriesNode

from physpose.bag import BagReader, BagWriter
from physpose.interfaces import deserialize, msg_class, ns_from_time, serialize, time_from_ns
from physpose.replay import Lockstep
from physpose.trajectories.bags import frames_to_bag

T0 = 1_798_030_000_000_000_000  # a recording's stamps: wall time


def test_a_forecast_of_empty_first_frames_has_their_stamp(tmp_path: Path) -> None:
    step = 100_000_000
    frames: list[tuple[int, list[int], np.ndarray]] = [(T0 + i * step, [], np.zeros((0, 2))) for i in range(8)]
    frames += [(T0 + i * step, [3], np.array([[0.1 * i, 0.0]])) for i in range(8, 20)]
    bag = frames_to_bag(frames, tmp_path / "agents.mcap")
    with Lockstep(bag, output=tmp_path / "out.mcap", record=["/trajectories"]) as replay:
        replay.add_node(
            TrajectoriesNode(
                replay.options(name="trajectories", remappings=["agents:=/agents"], forecaster="cv", background=False)
            )
        )
        result = replay.run()
    assert result.callback_errors == 0
    with BagReader(tmp_path / "out.mcap") as reader:
        got = [deserialize(m.data, m.type_name) for m in reader.messages(["/trajectories"])]
    stamps = [ns_from_time(m.forecast_stamp) for m in got]
    assert got and min(stamps) >= T0, stamps[:5]
    assert got[0].num_agents == 0  # the first frames' forecast: nobody, as of those frames
    assert any(m.num_agents == 1 for m in got)


def trajectories(stamp_ns: int, forecast_ns: int) -> Any:
    header = msg_class("std_msgs/msg/Header")(stamp=time_from_ns(stamp_ns), frame_id="world")
    return msg_class("physpose_msgs/msg/AgentTrajectories")(
        header=header,
        forecast_stamp=time_from_ns(forecast_ns),
        agent_ids=np.zeros(0, np.uint32),
        num_agents=0,
        history_steps=0,
        num_samples=0,
        num_steps=12,
        dt=0.4,
        history=np.zeros(0, np.float32),
        samples=np.zeros(0, np.float32),
        weights=np.zeros(0, np.float32),
    )


def test_the_planner_stops_on_an_unstamped_forecast_without_an_epoch_age(tmp_path: Path) -> None:
    bag = tmp_path / "forecasts.mcap"
    with BagWriter(bag) as writer:
        writer.add_channel("/trajectories", "physpose_msgs/msg/AgentTrajectories")
        writer.write("/trajectories", T0, serialize(trajectories(T0, 0)))
        writer.write("/trajectories", T0 + 10**8, serialize(trajectories(T0 + 10**8, T0 + 10**8)))
    with Lockstep(bag, output=tmp_path / "out.mcap", record=["/decision"]) as replay:
        replay.add_node(Planner(replay.options(name="planner", check_hz=0.5)))
        result = replay.run()
    assert result.callback_errors == 0
    with BagReader(tmp_path / "out.mcap") as reader:
        decisions = [deserialize(m.data, m.type_name) for m in reader.messages(["/decision"])]
    reasons = [d.reason for d in decisions]
    assert [d.decision for d in decisions] == [2, 0], reasons  # stop (age unknown), then go
    assert "no forecast_stamp" in reasons[0] and "s old" not in reasons[0]
