"""End to end from pixels: ETH/UCY walkers seen by a virtual calibrated camera, tracked and forecast.

Walkers of a real scene are placed in front of a virtual camera, their feet projected into noisy,
sometimes missed detections (one walker is hidden for 0.5 s), and run through tracker → trajectories
in lockstep. The tracks must keep their ids through the misses and the forecasts must stay close to
the offline forecasts from the true positions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from physpose.nodes.tracker import Tracker
from physpose.nodes.trajectories import TrajectoriesNode, seed_of

from physpose.bag import BagReader
from physpose.calibration import write_camera_info
from physpose.calibration.ground import write_ground
from physpose.interfaces import deserialize, ns_from_time
from physpose.replay import Lockstep
from physpose.trajectories.eth_ucy import FUTURE_STEPS, PAST_STEPS, fold_dir
from physpose.trajectories.forecaster import AgentFormerForecaster, ConstantVelocity, Forecaster, model_path
from physpose.trajectories.mot import clear_mot, visible_truth
from physpose.trajectories.virtual_camera import VirtualCamera, detections_bag, walkers

FOLD = "zara1"


def test_pixels_to_tracks_to_forecasts(tmp_path: Path) -> None:
    camera = VirtualCamera()
    info = write_camera_info(camera.calibration, tmp_path / "camera.yaml")
    ground_file = write_ground(camera.ground, tmp_path / "ground.yaml")
    truth = walkers(fold_dir(FOLD) / "test" / "crowds_zara01.txt", 40.0, camera)
    long_lived = [p for p, (st, _) in truth.items() if len(st) > 60]
    hidden = long_lived[0]
    bag = detections_bag(tmp_path / "detections.mcap", truth, camera, hidden, hidden_s=0.5)
    model = model_path(FOLD)
    kind = "agentformer" if model.is_file() else "cv"
    with Lockstep(bag, output=tmp_path / "out.mcap", record=["/agents", "/trajectories"]) as replay:
        replay.add_node(
            Tracker(
                replay.options(
                    name="tracker",
                    remappings=["keypoints:=/keypoints", "agents:=/agents"],
                    camera_info_url=str(info),
                    ground=str(ground_file),
                )
            )
        )
        replay.add_node(
            TrajectoriesNode(
                replay.options(
                    name="trajectories",
                    remappings=["agents:=/agents"],
                    forecaster=kind,
                    fold=FOLD,
                    min_history_steps=PAST_STEPS,
                    background=False,  # forecast inside the tick: deterministic lockstep
                )
            )
        )
        result = replay.run()
    assert result.callback_errors == 0
    with BagReader(tmp_path / "out.mcap") as reader:
        agents = [deserialize(m.data, m.type_name) for m in reader.messages(["/agents"])]
        forecasts = [deserialize(m.data, m.type_name) for m in reader.messages(["/trajectories"])]

    # ids: CLEAR-MOT against the true walkers (Hungarian matching within 0.5 m, frame by frame)
    hyps = [
        (ns_from_time(m.header.stamp), [int(i) for i in m.agent_ids], np.asarray(m.history).reshape(-1, 2))
        for m in agents
    ]
    mot = clear_mot(visible_truth(truth, camera), hyps)
    matched = mot.objects - mot.misses
    assert mot.walkers >= 10 and matched > 1000
    assert mot.id_switches <= 0.01 * matched, mot
    assert mot.switches_by_walker.get(hidden, 0) == 0, mot  # kept its id through the 0.5 s occlusion

    # forecasts: against offline forecasts from the true positions of the same walkers
    offline: Forecaster = AgentFormerForecaster(model) if kind == "agentformer" else ConstantVelocity(1)
    gaps, hist_err = [], []
    for msg in {ns_from_time(m.forecast_stamp): m for m in forecasts if m.num_agents}.values():
        end = ns_from_time(msg.forecast_stamp)
        times = end - np.arange(PAST_STEPS - 1, -1, -1) * 400_000_000
        hist = np.asarray(msg.history).reshape(-1, PAST_STEPS, 2)
        ids, past = [], []
        for n in range(int(msg.num_agents)):
            for st, xy in truth.values():
                near = st[0] <= times[0] and st[-1] >= end
                if near and np.linalg.norm(xy[np.searchsorted(st, end)] - hist[n, -1]) < 0.5:
                    ids.append(n)
                    past.append(xy[np.searchsorted(st, times)])
        if len(ids) != msg.num_agents:
            continue  # a track without a clean match: not comparable
        ours = np.asarray(msg.samples).reshape(msg.num_samples, msg.num_agents, FUTURE_STEPS, 2).mean(axis=0)
        ref, _ = offline.forecast(np.array(past), seed=seed_of(end))
        gaps.append(np.linalg.norm(ours - ref.mean(axis=0), axis=-1).mean())
        hist_err.append(np.linalg.norm(hist - np.array(past), axis=-1).mean())
    assert len(gaps) > 20
    print("history error", np.percentile(hist_err, [50, 90]), "forecast gap", np.percentile(gaps, [50, 90]))
    assert float(np.median(hist_err)) < 0.1
    assert float(np.median(gaps)) < 0.5
