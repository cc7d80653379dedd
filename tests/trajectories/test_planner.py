"""The example planner: collision probabilities from weighted samples, and its go / slow / stop."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from physpose.nodes.planner import Planner

from physpose.bag import BagReader, BagWriter
from physpose.interfaces import deserialize, msg_class, ns_from_time, serialize, time_from_ns
from physpose.replay import Lockstep
from physpose.trajectories.risk import collision_probabilities, path_positions


def forecast(stamp_ns: int, forecast_ns: int, samples: np.ndarray, weights: np.ndarray) -> Any:
    k, n, t, _ = samples.shape
    header = msg_class("std_msgs/msg/Header")(stamp=time_from_ns(stamp_ns), frame_id="world")
    return msg_class("physpose_msgs/msg/AgentTrajectories")(
        header=header,
        forecast_stamp=time_from_ns(forecast_ns),
        agent_ids=np.arange(1, n + 1, dtype=np.uint32),
        num_agents=n,
        history_steps=0,
        num_samples=k,
        num_steps=t,
        dt=0.4,
        history=np.zeros(0, np.float32),
        samples=samples.astype(np.float32).reshape(-1),
        weights=weights.astype(np.float32),
    )


def standing(x: float, y: float, k: int = 4) -> np.ndarray:
    return np.tile(np.array([x, y]), (k, 1, 12, 1)).astype(float)


def test_probabilities_are_summed_sample_weights() -> None:
    robot = path_positions([0, 0, 10, 0], 1.0, np.arange(1, 13) * 0.4)
    assert np.allclose(robot[:3, 0], [0.4, 0.8, 1.2]) and np.allclose(robot[-1], [4.8, 0])
    samples = standing(2.0, 5.0)  # far from the path in every sample
    samples[1, 0] = [2.0, 0.1]  # ...except sample 1 (weight 0.3) and sample 3 (weight 0.1)
    samples[3, 0, 6:] = [4.0, 0.0]
    prob, first = collision_probabilities(samples, np.array([0.4, 0.3, 0.2, 0.1]), robot, radius=0.5)
    assert np.isclose(prob[0], 0.4)
    assert first[0] == 3  # sample 1: the robot is within 0.5 m of (2, 0.1) from 1.6 s, step index 3
    _, first_short = collision_probabilities(samples, np.ones(4), robot, 0.5, steps=3)
    assert first_short[0] == -1


def test_planner_goes_slows_stops_and_stops_on_a_stale_forecast(tmp_path: Path) -> None:
    t0 = 10_000_000_000
    step = 1_000_000_000
    crossing = standing(1.0, 0.0)  # on the path, 1 m ahead: a conflict within 0.4 s in every sample
    maybe = standing(9.0, 9.0)
    maybe[0, 0] = [3.0, 0.2]  # one sample of four on the path at 3 m: p = 0.25 → slow
    cases = [(crossing, "stop"), (standing(3.0, 6.0), "go"), (maybe, "slow")]
    bag = tmp_path / "forecasts.mcap"
    with BagWriter(bag) as writer:
        writer.add_channel("/trajectories", "physpose_msgs/msg/AgentTrajectories")
        for i, (samples, _) in enumerate(cases):
            stamp = t0 + i * step
            writer.write("/trajectories", stamp, serialize(forecast(stamp, stamp, samples, np.full(4, 0.25))))
        stale = t0 + len(cases) * step
        old = forecast(stale, stale - 2 * step, standing(50.0, 50.0), np.full(4, 0.25))  # 2 s old
        writer.write("/trajectories", stale, serialize(old))
    with Lockstep(bag, output=tmp_path / "out.mcap", record=["/decision"]) as replay:
        replay.add_node(
            Planner(
                replay.options(name="planner", path=[0.0, 0.0, 10.0, 0.0], speed=1.0, safety_radius=0.5, check_hz=0.5)
            )
        )
        result = replay.run()
    assert result.callback_errors == 0
    with BagReader(tmp_path / "out.mcap") as reader:
        decisions = [deserialize(m.data, m.type_name) for m in reader.messages(["/decision"])]
    names = ["go", "slow", "stop"]
    got = [names[d.decision] for d in decisions]
    assert got[:3] == [c[1] for c in cases], [d.reason for d in decisions]
    assert got[3] == "stop" and "old" in decisions[3].reason
    assert np.isclose(decisions[2].probabilities[0], 0.25) and decisions[0].probabilities[0] == 1.0
    assert "person 1" in decisions[0].reason


def pose_forecast(stamp_ns: int, positions: np.ndarray, frame_id: str = "world") -> Any:
    k, t, b, _ = positions.shape
    header = msg_class("std_msgs/msg/Header")(stamp=time_from_ns(stamp_ns), frame_id=frame_id)
    return msg_class("physpose_msgs/msg/PoseForecast")(
        header=header,
        body_names=[f"b{i}" for i in range(b)],
        num_samples=k,
        num_steps=t,
        dt=0.4,
        positions=positions.astype(np.float32).reshape(-1),
        weights=np.full(k, 1.0 / k, np.float32),
    )


def body(x: float, y: float, reach: float = 0.0, k: int = 4) -> np.ndarray:
    """(K, 12, 3 bodies, 3): a pelvis and head at (x, y), a hand `reach` metres towards -y."""
    pts = np.array([[x, y, 1.0], [x, y, 1.7], [x, y - reach, 1.2]])
    return np.tile(pts, (k, 12, 1, 1))


def test_planner_counts_a_body_forecast_as_one_more_person(tmp_path: Path) -> None:
    t0, step = 10_000_000_000, 1_000_000_000
    reaching = body(2.0, 0.9, reach=0.6)  # the pelvis 0.9 m off the path, a hand 0.3 m off it
    bag = tmp_path / "forecasts.mcap"
    with BagWriter(bag) as writer:
        writer.add_channel("/trajectories", "physpose_msgs/msg/AgentTrajectories")
        writer.add_channel("/pose_forecast", "physpose_msgs/msg/PoseForecast")
        # 1. a body forecast alone decides: its hand reaches into the 0.5 m radius → stop
        writer.write("/pose_forecast", t0, serialize(pose_forecast(t0, reaching)))
        # 2. people far away, and the same body forecast (fresh): the body makes it a stop, reported by id
        s2 = t0 + step // 2
        writer.write("/pose_forecast", s2, serialize(pose_forecast(s2, reaching)))
        writer.write("/trajectories", s2, serialize(forecast(s2, s2, standing(3.0, 6.0), np.full(4, 0.25))))
        # 3. a body forecast in another frame is left out → go
        s3 = t0 + step
        writer.write("/pose_forecast", s3, serialize(pose_forecast(s3, reaching, frame_id="camera")))
        writer.write("/trajectories", s3, serialize(forecast(s3, s3, standing(3.0, 6.0), np.full(4, 0.25))))
    with Lockstep(bag, output=tmp_path / "out.mcap", record=["/decision"]) as replay:
        replay.add_node(
            Planner(
                replay.options(
                    name="planner", path=[0.0, 0.0, 10.0, 0.0], speed=1.0, safety_radius=0.5, pose_agent_id=77
                )
            )
        )
        result = replay.run()
    assert result.callback_errors == 0
    with BagReader(tmp_path / "out.mcap") as reader:
        decisions = [deserialize(m.data, m.type_name) for m in reader.messages(["/decision"])]
    got = [(["go", "slow", "stop"][d.decision], list(d.agent_ids)) for d in decisions]
    # the second body forecast still decides alone: no people forecast has come yet
    assert got == [("stop", [77]), ("stop", [77]), ("stop", [1, 77]), ("go", [1])], [d.reason for d in decisions]
    assert decisions[2].probabilities[1] == 1.0 and "person 77" in decisions[2].reason
    assert np.isclose(decisions[2].min_time_s[1], 2.0)  # the robot reaches x ≈ 2 m at 2.0 s


def test_one_decision_per_new_forecast_not_per_republished_message(tmp_path: Path) -> None:
    """The trajectories node republishes each forecast at 30 Hz (new header.stamp, same forecast_stamp)."""
    t0, tick = 10_000_000_000, 33_333_333
    bag = tmp_path / "forecasts.mcap"
    computed = [t0, t0 + 333_333_333, t0 + 666_666_666]  # three forecasts, 3 a second
    people = [standing(1.0, 0.0), standing(3.0, 6.0), standing(1.0, 0.0)]  # stop, go, stop
    messages = 0
    with BagWriter(bag) as writer:
        writer.add_channel("/trajectories", "physpose_msgs/msg/AgentTrajectories")
        for fstamp, samples in zip(computed, people, strict=True):
            for k in range(10):  # each republished on the 30 Hz output grid until the next one
                stamp = fstamp + k * tick
                writer.write("/trajectories", stamp, serialize(forecast(stamp, fstamp, samples, np.full(4, 0.25))))
                messages += 1
    with Lockstep(bag, output=tmp_path / "out.mcap", record=["/decision"]) as replay:
        planner = Planner(replay.options(name="planner", path=[0.0, 0.0, 10.0, 0.0], safety_radius=0.5))
        replay.add_node(planner)
        assert replay.run().callback_errors == 0
    with BagReader(tmp_path / "out.mcap") as reader:
        decisions = [deserialize(m.data, m.type_name) for m in reader.messages(["/decision"])]
    assert [ns_from_time(d.forecast_stamp) for d in decisions] == computed
    assert [d.decision for d in decisions] == [2, 0, 2]
    assert planner.republished == messages - len(computed)
