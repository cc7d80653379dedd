"""The shipped motion model at run time (models/motion, onnxruntime): K distinct samples from one eps, DSF's
greedy MAP, seeded determinism, the world frame, the evaluation's batched sets, and bad inputs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from physpose.evaluation.motion import _sets, model_rows
from physpose.forecasting.forecaster import MotionForecaster, default_model_dir
from physpose.forecasting.metrics import ForecastError
from physpose.forecasting.windows import PAST_FRAMES, load_windows
from physpose.humanoid.model import BODY_NAMES


@pytest.fixture(scope="module")
def past_world() -> tuple[np.ndarray, float]:
    """A val walk's last 15 frames of world body positions and its heading, moved and turned in the room."""
    w = load_windows("val", keys=["walker/turn_left1"], stride=40)
    s, a = w.index[1]
    pos = w.positions[s][a : a + PAST_FRAMES].copy()
    heading = float(w.yaws[s][a + PAST_FRAMES - 1])
    return pos, heading


def test_dlow_gives_k_distinct_samples_from_one_eps_in_the_world(past_world: tuple[np.ndarray, float]) -> None:
    pos, heading = past_world
    f = MotionForecaster(sampler="dlow")
    out = f.forecast(pos, heading, np.random.default_rng(0))
    k, t = f.card.k, f.card.future_frames
    assert out.positions.shape == (k, t, len(BODY_NAMES), 3) and math.isclose(out.dt, 1 / 30)
    assert np.allclose(out.weights, 1 / k) and math.isclose(float(out.weights.sum()), 1.0)
    flat = out.positions.reshape(k, -1)
    d = np.linalg.norm(flat[:, None] - flat[None], axis=-1)
    assert d[~np.eye(k, dtype=bool)].min() > 0.05  # K different futures, not copies
    # the first future frame continues the past: the pelvis a step ahead, the body near the last pose
    assert np.linalg.norm(out.positions[:, 0, 0] - pos[-1, 0], axis=-1).max() < 0.2
    assert np.abs(out.positions[:, 0] - out.positions[:, 0, :1] - (pos[-1] - pos[-1, :1])).max() < 0.25
    # seeded: the same past and seed give the same forecast; another seed other samples
    again = f.forecast(pos, heading, np.random.default_rng(0))
    np.testing.assert_array_equal(out.positions, again.positions)
    assert not np.allclose(f.forecast(pos, heading, np.random.default_rng(1)).positions, out.positions)


def test_forecasts_turn_and_move_with_the_person(past_world: tuple[np.ndarray, float]) -> None:
    pos, heading = past_world
    f = MotionForecaster(sampler="dsf")
    base = f.forecast(pos, heading, np.random.default_rng(0)).positions
    turn = 1.1
    c, s = math.cos(turn), math.sin(turn)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    moved = pos @ rot.T + np.array([3.0, -2.0, 0.0])
    other = f.forecast(moved, heading + turn, np.random.default_rng(0)).positions
    np.testing.assert_allclose(other, base @ rot.T + np.array([3.0, -2.0, 0.0]), atol=2e-4)


def test_dsf_picks_k_of_its_n_and_the_evaluation_batches_the_same_sets() -> None:
    f = MotionForecaster(sampler="dsf")
    w = load_windows("val", keys=["walker/turn_left1"], stride=40)
    past, _, _ = w.take()
    one = np.stack([f.forecast_normalised(p, np.random.default_rng(0)) for p in past[:5]])
    batched = _sets(f, "dsf", past[:5], np.random.default_rng(0), batch=2)
    np.testing.assert_allclose(batched, one, atol=1e-5)
    assert one.shape[1] == f.k <= f.card.dsf_n
    assert model_rows(default_model_dir()) == ["cVAE", "DSF", "DLow"]


def test_bad_pasts_and_settings_are_one_clear_error(past_world: tuple[np.ndarray, float]) -> None:
    pos, heading = past_world
    f = MotionForecaster()
    with pytest.raises(ForecastError, match="shape"):
        f.forecast(pos[1:], heading, np.random.default_rng(0))
    bad = pos.copy()
    bad[3, 2, 1] = np.nan
    with pytest.raises(ForecastError, match="NaN"):
        f.forecast(bad, heading, np.random.default_rng(0))
    with pytest.raises(ForecastError, match="unknown sampler"):
        MotionForecaster(sampler="gan")
    with pytest.raises(ForecastError, match="trained for K"):
        MotionForecaster(sampler="dlow", k=f.card.k + 1)
    with pytest.raises(ForecastError, match="at most its N"):
        MotionForecaster(sampler="dsf", k=f.card.dsf_n + 1)


@pytest.mark.parametrize(
    ("changes", "rows"),
    [
        ({"lambda_d": 0.0}, ["DLow w/o E_d"]),
        ({"lambda_r": 0.0}, ["DLow w/o E_r"]),
        ({"lambda_d": 0.0, "lambda_r": 0.0}, ["DLow w/o E_d, E_r"]),
        ({"lambda_s": 20.0}, ["DLow, legs alike"]),
    ],
)
def test_an_ablation_folder_gives_its_row(tmp_path: Path, changes: dict[str, float], rows: list[str]) -> None:
    import json
    import shutil

    folder = tmp_path / "model"
    shutil.copytree(default_model_dir(), folder)
    card = json.loads((folder / "motion.json").read_text())
    card["training"]["arguments"].update(changes)
    (folder / "motion.json").write_text(json.dumps(card))
    assert model_rows(folder) == rows
