"""The tracked mode's learned forecaster: the card's graphs, the estimator's snapshot, the node's forecasts."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from egohelpers import flows
from physpose.nodes.ego_pose import EgoPoseNode

from physpose.egopose.estimator import EgoEstimator
from physpose.egopose.forecast import EgoForecaster, ForecastStart, LearnedForecaster
from physpose.egopose.models import KINEMATIC_SHARE, EgoModels, with_kinematic
from physpose.egopose.sequences import EgoSequence
from physpose.humanoid.features import POSE_DIMS
from physpose.humanoid.metrics import heading_centred
from physpose.node import Context, NodeOptions
from physpose.policies import PolicyError
from physpose.testing import NodeRig


def tracked_snapshot(models: EgoModels, walk: EgoSequence, frames: int = 60) -> tuple[EgoEstimator, ForecastStart]:
    est = EgoEstimator(models, mode="tracked")
    for flow, stamp in flows(walk)[:frames]:
        est.step(flow, stamp)
    snap = est.snapshot()
    assert snap is not None
    return est, snap


def test_the_shipped_card_has_a_forecaster_of_several_members(models: EgoModels) -> None:
    assert models.has_forecaster
    h = models.nets["forecaster_encoder"].run(states=np.zeros((1, 30, 67), np.float32))["h"]
    assert h.shape[0] == 1 and h.shape[1] >= 2  # one row per member of the ensemble
    record = models.card.training["forecaster"]
    assert max(record["onnx_max_abs_error"].values()) <= 1e-4
    val = record["val_tracked_pasts"]
    assert set(val) == {"learned forecaster", "kinematic recurrent", "constant pose"}


def test_the_learned_forecast_is_joined_by_the_kinematic_baseline_as_the_horizon_grows(
    models: EgoModels, walk: EgoSequence
) -> None:
    """The ensemble's own forecast at the first step, the kinematic baseline's share ramping to KINEMATIC_SHARE
    at the card's horizon (and held after it)."""
    _, snap = tracked_snapshot(models, walk)
    steps = models.card.forecast_steps
    ours = models.learned_forecast(snap.past, steps + 10)
    learned = models._rollout("forecaster", snap.past, steps + 10)
    kinematic = models.kinematic_forecast(snap.past, steps + 10)
    np.testing.assert_allclose(ours[0], learned[0], atol=1e-6)
    for t, w in (
        (steps // 2, KINEMATIC_SHARE * (steps // 2) / (steps - 1)),
        (steps - 1, KINEMATIC_SHARE),
        (steps + 9, KINEMATIC_SHARE),
    ):
        np.testing.assert_allclose(ours[t], (1 - w) * learned[t] + w * kinematic[t], atol=1e-5)
    assert not np.allclose(learned[-1], kinematic[-1], atol=1e-3)  # the two differ, so the blend is seen
    with pytest.raises(ValueError, match="same shape"):
        with_kinematic(learned, kinematic[:5], steps)


def test_the_learned_forecast_continues_the_present(models: EgoModels, walk: EgoSequence) -> None:
    """From the tracked estimate's last second: the card's forecast placed at the present (the root integrated
    from its velocities), closer to what the walk did next than holding the present pose; followed
    physically it stays up within the residual bound and near the kinematic forecast."""
    est, snap = tracked_snapshot(models, walk)
    assert snap.state is None and snap.past.shape == (models.card.forecast_context_frames, 67)
    settings = est.forecast_settings
    kinematic = LearnedForecaster(models, physical=False, settings=settings).forecast(snap)
    physical = LearnedForecaster(models, physical=True, settings=settings).forecast(snap)
    for f in (kinematic, physical):
        assert f.qpos.shape == (90, 35) and f.bodies.shape == (90, 15, 3) and np.isfinite(f.bodies).all()
        assert f.bodies[:, 2, 2].min() > 0.8  # the head stays up
    np.testing.assert_allclose(kinematic.states, models.learned_forecast(snap.past, 90), atol=1e-5)
    assert np.linalg.norm(kinematic.qpos[0, :2] - snap.qpos[:2]) < 0.1  # it starts where the body is
    assert kinematic.residual_force == 0.0 and kinematic.resets == 0
    assert 0 < physical.residual_force / est.h.weight <= models.card.bound.force_bw + 1e-6
    assert not np.allclose(physical.qpos, kinematic.qpos)  # simulated, not the network's pose
    poses = [heading_centred(f.bodies, f.qpos[:, 3:7]) for f in (physical, kinematic)]  # root-relative
    assert np.linalg.norm(poses[0] - poses[1], axis=-1).mean() < 0.08  # it follows the forecast's pose
    k = round(flows(walk)[59][1] * 30 / 1e9) + 1  # the present is the 60th flow's frame; the forecast from the next
    truth = walk.features[k : k + 90, :POSE_DIMS]  # the walk's next 2 s (the clip ends there)
    ours = np.linalg.norm(kinematic.states[: len(truth), :POSE_DIMS] - truth, axis=1).mean()
    held = np.linalg.norm(snap.past[-1, :POSE_DIMS] - truth, axis=1).mean()
    assert ours < held, (ours, held)


def test_the_tracked_node_publishes_forecasts(models: EgoModels, walk: EgoSequence) -> None:
    from test_ego_node import flow_msg

    node = EgoPoseNode(
        NodeOptions(context=Context(), parameter_overrides={"background": False, "report_s": 0.0, "mode": "tracked"})
    )
    r = NodeRig(
        node,
        inputs={"/optical_flow": "physpose_msgs/msg/OpticalFlow"},
        outputs={"/ego_pose_forecast": "physpose_msgs/msg/PoseForecast"},
    )
    for flow, stamp in flows(walk)[:50]:
        r.send(flow_msg(flow, stamp))
    got = r.received["/ego_pose_forecast"]
    assert len(got) >= 2 and node.callback_errors == 0  # 1 s of past, then one every 0.3 s
    assert got[-1].num_steps == 90 and np.isfinite(np.asarray(got[-1].positions)).all()


def _copy(models: EgoModels, to: Path) -> dict:  # type: ignore[type-arg]
    for f in models.folder.iterdir():
        if f.suffix in (".onnx", ".json", ".npz"):
            shutil.copy(f, to / f.name)
    card: dict = json.loads((to / "egopose.json").read_text())  # type: ignore[type-arg]
    return card


def test_a_card_without_its_forecaster_loads_and_the_node_falls_back(tmp_path: Path, models: EgoModels) -> None:
    card = _copy(models, tmp_path)
    for name in ("forecaster_encoder", "forecaster_step"):
        card["files"].pop(name)
        card["sha256"].pop(name)
    (tmp_path / "egopose.json").write_text(json.dumps(card))
    older = EgoModels(tmp_path)
    assert not older.has_forecaster
    with pytest.raises(ValueError, match="no forecaster"):
        older.learned_forecast(np.zeros((30, 67)), 5)
    for mode, kind in (("tracked", type(None)), ("policy", EgoForecaster)):  # the policy's match instead
        node = EgoPoseNode(NodeOptions(context=Context(), parameter_overrides={"models": str(tmp_path), "mode": mode}))
        try:
            assert isinstance(node.forecaster, kind), (mode, node.forecaster)
        finally:
            node.destroy_node()


def test_both_modes_forecast_with_the_learned_forecaster_unless_asked_for_the_match() -> None:
    chosen = {}
    for mode, kind in (("policy", "learned"), ("tracked", "learned"), ("policy", "match"), ("posereg", "learned")):
        node = EgoPoseNode(NodeOptions(context=Context(), parameter_overrides={"mode": mode, "forecaster": kind}))
        try:
            chosen[mode, kind] = type(node.forecaster)
        finally:
            node.destroy_node()
    assert chosen == {
        ("policy", "learned"): LearnedForecaster,
        ("tracked", "learned"): LearnedForecaster,
        ("policy", "match"): EgoForecaster,
        ("posereg", "learned"): type(None),
    }


def test_a_card_with_half_a_forecaster_is_one_clear_error(tmp_path: Path, models: EgoModels) -> None:
    card = _copy(models, tmp_path)
    card["files"].pop("forecaster_step")
    card["sha256"].pop("forecaster_step")
    (tmp_path / "egopose.json").write_text(json.dumps(card))
    with pytest.raises(PolicyError, match="forecaster_encoder"):
        EgoModels(tmp_path)


def test_train_ego_forecaster_refuses_bad_input_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("torch", reason="training needs the [train] extra (make test installs it)")
    from physpose.cli.main import main

    work = tmp_path / "work"
    assert main(["train", "ego-forecaster", "--models", str(tmp_path / "none"), "--work", str(work)]) == 2
    assert "no EgoPose model card" in capsys.readouterr().err
    assert main(["train", "ego-forecaster", "--kinds", "tracked,guess", "--work", str(work)]) == 2
    assert "--kinds" in capsys.readouterr().err
    assert not work.exists()  # nothing rendered
