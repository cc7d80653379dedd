"""CVM-S and the two protocols (physpose.trajectories.protocols) on hand-built tracks and one real val scene."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from physpose.trajectories.baselines import constant_velocity, cvm_s
from physpose.trajectories.errors import TrajectoryError
from physpose.trajectories.evaluation import CVM_S, METHODS, evaluate
from physpose.trajectories.forecaster import CvmS, make_forecaster
from physpose.trajectories.protocols import pedestrian_windows, schoeller_errors, sweep


def straight(n: int, pid: int = 1, start: int = 0, v: tuple[float, float] = (0.5, 0.2)) -> np.ndarray:
    k = np.arange(n, dtype=float)
    return np.stack([(start + k) * 10, np.full(n, pid), v[0] * k, v[1] * k], axis=1)


def test_cvm_s_turns_every_sample_and_keeps_the_speed() -> None:
    past = straight(8)[:, 2:][None]
    out = cvm_s(past, 20, 20.0, seed=3)
    cv = constant_velocity(past)[0]
    assert out.shape == (20, 1, 12, 2)
    assert not np.any(np.all(np.isclose(out, cv[None]), axis=(1, 2, 3)))  # no sample kept straight
    speed = np.linalg.norm(np.diff(out[:, 0], axis=1), axis=-1)
    assert np.allclose(speed, np.hypot(0.5, 0.2))
    assert np.array_equal(out, cvm_s(past, 20, 20.0, seed=3)) and not np.array_equal(out, cvm_s(past, 20, 20.0, 4))
    assert np.allclose(cvm_s(past, 20, 0.0), cv[None])  # no noise: constant velocity, 20 times


def test_pedestrian_windows_keep_partial_futures_down_to_two_steps() -> None:
    table = np.concatenate([straight(12, pid=1), straight(9, pid=2, start=3)])  # 12 and 9 positions
    windows = pedestrian_windows(table)
    assert [len(w.future) for w in windows] == [4, 3, 2]  # pedestrian 2 has no window of 10
    assert all(w.past.shape == (8, 2) for w in windows)
    assert np.allclose(windows[1].past[0], table[1, 2:])  # slides by one position
    long = pedestrian_windows(straight(25))
    assert [len(w.future) for w in long][:6] == [12] * 6 and len(long[-1].future) == 2
    with pytest.raises(TrajectoryError, match="min_length"):
        pedestrian_windows(table, min_length=8)


def test_schoeller_scores_partial_futures_and_a_straight_walker_exactly() -> None:
    windows = pedestrian_windows(straight(14))
    assert schoeller_errors(windows, 0.0) == pytest.approx((0.0, 0.0), abs=1e-12)
    ade, fde = schoeller_errors(windows, 25.0)
    assert 0.0 < ade < fde  # turned samples drift further with the horizon
    with pytest.raises(TrajectoryError, match="no windows"):
        schoeller_errors([], 25.0)


def test_cvm_s_is_a_row_of_the_table_and_a_forecaster() -> None:
    assert CVM_S in METHODS
    f = make_forecaster("cvm_s")
    assert isinstance(f, CvmS) and f.num_samples == 20
    with pytest.raises(TrajectoryError, match="cvm_s"):
        make_forecaster("nope")


def test_on_a_real_val_scene_partial_futures_make_cvm_s_look_better() -> None:
    """hotel's val split under both protocols: the published protocol's short futures lower both errors."""
    ours = sweep(["hotel"], "val", [20.0], "agentformer")["hotel"][20.0]
    theirs = sweep(["hotel"], "val", [20.0], "schoeller")["hotel"][20.0]
    assert theirs[0] < ours[0] and theirs[1] < ours[1]
    samples_cv = sweep(["hotel"], "val", [0.0], "agentformer")["hotel"][0.0]
    assert ours[0] < samples_cv[0]  # 20 turned samples beat one straight line, best-of-20


def test_eval_cvm_cli_refuses_a_bad_sigma() -> None:
    run = subprocess.run(
        [sys.executable, "-m", "physpose", "eval", "cvm", "--sigmas", "-5"], capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 2 and "--sigmas" in run.stderr


def test_evaluate_takes_cvm_s() -> None:
    from physpose.trajectories.eth_ucy import Sample

    past = straight(8)[:, 2:][None]
    future = straight(20)[8:, 2:][None]
    s = Sample("x", 0, np.array([1]), past, future, np.zeros(2))
    e = evaluate(CvmS(20, 0.0), [s])
    assert e.ade == pytest.approx(0.0, abs=1e-12) and e.agents == 1
