"""Lockstep replay of ETH/UCY agent positions through `trajectories` gives the offline numbers."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from physpose.nodes.trajectories import TrajectoriesNode, seed_of

from physpose.bag import BagReader
from physpose.interfaces import deserialize, ns_from_time
from physpose.replay import Lockstep
from physpose.trajectories.bags import frame_ns, frames_to_bag, sample_frames
from physpose.trajectories.eth_ucy import FUTURE_STEPS, PAST_STEPS, Sample, load_fold
from physpose.trajectories.forecaster import AgentFormerForecaster, ConstantVelocity, Forecaster, model_path
from physpose.trajectories.metrics import agent_errors, summarize

FOLD = "eth"


def spaced(samples: list[Sample], count: int) -> list[Sample]:
    """Samples whose windows are at least 30 steps apart, so their agents' histories never mix."""
    out: list[Sample] = []
    for s in samples:
        if not out or s.frame - out[-1].frame >= 30 * 10:
            out.append(s)
    return out[:count]


def forecaster_kind() -> tuple[str, Forecaster]:
    path = model_path(FOLD)
    return ("agentformer", AgentFormerForecaster(path)) if path.is_file() else ("cv_noise", ConstantVelocity(20))


def test_lockstep_replay_equals_offline_evaluation(tmp_path: Path) -> None:
    samples = spaced(load_fold(FOLD, "test"), 6)
    assert len(samples) == 6
    frames = sample_frames(samples)
    frames.append((frames[-1][0] + 400_000_000, [], np.zeros((0, 2))))  # one more 0.4 s tick of sim time
    bag = frames_to_bag(frames, tmp_path / "agents.mcap")
    kind, offline = forecaster_kind()
    with Lockstep(bag, output=tmp_path / "out.mcap", record=["/trajectories"]) as replay:
        node = TrajectoriesNode(
            replay.options(
                name="trajectories",
                remappings=["agents:=/agents"],
                forecaster=kind,
                fold=FOLD,
                min_history_steps=PAST_STEPS,
                background=False,  # forecast inside the tick: deterministic lockstep
            )
        )
        replay.add_node(node)
        result = replay.run()
    assert result.callback_errors == 0 and result.messages_in == 6 * PAST_STEPS + 1
    by_stamp: dict[int, Any] = {}
    with BagReader(tmp_path / "out.mcap") as reader:
        for m in reader.messages(["/trajectories"]):
            msg = deserialize(m.data, m.type_name)
            stamp = ns_from_time(msg.forecast_stamp)
            if msg.num_agents and stamp not in by_stamp:
                by_stamp[stamp] = msg
            assert ns_from_time(msg.header.stamp) == m.log_time_ns >= stamp  # re-stamped, never ahead
    node_rows, offline_rows = [], []
    for s in samples:
        assert frame_ns(s.frame) in by_stamp, (frame_ns(s.frame), sorted(by_stamp)[:12])
        msg = by_stamp[frame_ns(s.frame)]  # a forecast from exactly the sample's 8 observed frames
        assert np.asarray(msg.agent_ids).tolist() == s.ids.tolist()
        pred = np.asarray(msg.samples, dtype=np.float64).reshape(msg.num_samples, msg.num_agents, FUTURE_STEPS, 2)
        assert np.allclose(np.asarray(msg.history).reshape(-1, PAST_STEPS, 2), s.past + s.centre, atol=1e-4)
        node_rows.append(agent_errors(pred - s.centre, s.future))
        ref, _ = offline.forecast(s.past + s.centre, seed=seed_of(frame_ns(s.frame)))
        offline_rows.append(agent_errors(ref - s.centre, s.future))
    ours, theirs = summarize(node_rows), summarize(offline_rows)
    assert ours.agents == theirs.agents > 6
    assert abs(ours.ade - theirs.ade) < 1e-4 and abs(ours.fde - theirs.fde) < 1e-4  # float32 on the wire
