"""Protocol, metrics and baselines on hand-built cases and on one real held-out scene."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from physpose.trajectories.baselines import constant_velocity, constant_velocity_heading_noise
from physpose.trajectories.card import read_card
from physpose.trajectories.eth_ucy import load_fold, load_scene, random_rotation
from physpose.trajectories.evaluation import CV_NOISE, evaluate
from physpose.trajectories.forecaster import AgentFormerForecaster, ConstantVelocity, model_path
from physpose.trajectories.metrics import agent_errors, summarize


def write_scene(path: Path, rows: list[tuple[int, int, float, float]]) -> Path:
    path.write_text("".join(f"{f}\t{i}\t{x}\t{y}\n" for f, i, x, y in rows))
    return path


def test_min_ade_and_min_fde_are_taken_separately() -> None:
    future = np.zeros((1, 2, 2))
    samples = np.array([[[[1.0, 0.0], [1.0, 0.0]]], [[[0.0, 0.0], [3.0, 0.0]]]])  # ADE 1 / 1.5; FDE 1 / 3
    ade, fde = agent_errors(samples, future)
    assert ade.tolist() == [1.0] and fde.tolist() == [1.0]
    samples[0, 0, 1] = [4.0, 0.0]  # now ADE 2.5 / 1.5 and FDE 4 / 3: the minima come from sample 1
    ade, fde = agent_errors(samples, future)
    assert ade.tolist() == [1.5] and fde.tolist() == [3.0]
    e = summarize([(np.array([1.0, 3.0]), np.array([2.0, 2.0])), (np.array([2.0]), np.array([5.0]))])
    assert (e.ade, e.fde, e.agents) == (2.0, 3.0, 3)  # averaged over agents, not over samples
    with pytest.raises(ValueError, match="must be"):
        agent_errors(np.zeros((2, 1, 3, 2)), future)


def test_samples_keep_agents_present_in_all_20_frames_and_centre_on_the_past(tmp_path: Path) -> None:
    rows = []
    for k in range(21):
        f = 100 + 10 * k
        rows.append((f, 1, 0.1 * k, 1.0))  # walks along x, all 21 frames
        rows.append((f, 2, 5.0, -0.2 * k))
        if k != 15:  # agent 3 misses frame 250: in no window that holds it
            rows.append((f, 3, 2.0, 2.0))
    samples = load_scene(write_scene(tmp_path / "s.txt", rows))
    assert [s.frame for s in samples] == [170, 180]  # last observed frames of the two complete windows
    first = samples[0]
    assert first.ids.tolist() == [1, 2]
    assert first.past.shape == (2, 8, 2) and first.future.shape == (2, 12, 2)
    world_past = np.array([[[0.1 * k, 1.0] for k in range(8)], [[5.0, -0.2 * k] for k in range(8)]])
    assert np.allclose(first.centre, world_past.reshape(-1, 2).mean(axis=0))
    # moving the future does not move the centre: nothing of the future leaks into the frame
    rows2 = [(f, i, x + (100.0 if f > 170 else 0.0), y) for f, i, x, y in rows]
    moved = load_scene(write_scene(tmp_path / "m.txt", rows2))[0]
    assert np.allclose(moved.centre, first.centre) and np.allclose(moved.past, first.past)
    rotated = random_rotation(first, np.random.default_rng(0))
    assert np.allclose(np.linalg.norm(rotated.future, axis=-1), np.linalg.norm(first.future, axis=-1))


def test_constant_velocity_baselines() -> None:
    past = np.stack([np.column_stack([np.arange(8.0), np.zeros(8)]), np.full((8, 2), 3.0)])
    cv = constant_velocity(past)
    assert cv.shape == (1, 2, 12, 2)
    assert np.allclose(cv[0, 0, :, 0], np.arange(8.0, 20.0)) and np.allclose(cv[0, 1], 3.0)
    noisy = constant_velocity_heading_noise(past, k=20, sigma_deg=25.0, seed=3)
    assert noisy.shape == (20, 2, 12, 2) and np.allclose(noisy[0], cv[0])
    speeds = np.linalg.norm(noisy[:, 0, -1] - past[0, -1], axis=-1)
    assert np.allclose(speeds, 12.0) and noisy[:, 0, -1, 1].std() > 0.5  # same speed, other headings


def test_hotel_test_constant_velocity_matches_the_measured_protocol_numbers() -> None:
    """The held-out hotel scene gives the data README's measured constant-velocity row (0.32/0.61)."""
    samples = load_fold("hotel", "test")
    assert len(samples) == 445
    e = evaluate(ConstantVelocity(1), samples)
    assert e.cell() == "0.319/0.614" and e.agents == 1197
    noisy = evaluate(ConstantVelocity(20), samples)
    assert noisy.ade < e.ade and noisy.fde < e.fde


def test_eval_cli_prints_the_table_beside_the_published_rows(processes: Any) -> None:
    result = processes.run("eval", "trajectories", "--fold", "hotel")
    assert result.returncode == 0, result.stderr
    rows = {line.split("|")[1].strip(): line for line in result.stdout.splitlines() if line.startswith("| ")}
    assert "0.319/0.614" in rows["constant velocity (K=1)"]
    assert "0.14/0.22" in rows["AgentFormer (published, corrected code)"]
    assert "AgentFormer, this model" in rows
    bad = processes.run("eval", "trajectories", "--fold", "nowhere")
    assert bad.returncode == 2 and "unknown fold" in bad.stderr


def test_eval_cli_writes_json_with_the_spread_over_sampling_seed_offsets(processes: Any, tmp_path: Path) -> None:
    """(On the val split: a failure message here shows the model's numbers, which must not be test numbers.)"""
    out = tmp_path / "eth.json"
    argv = ("eval", "trajectories", "--fold", "eth", "--split", "val", "--seed-offsets", "0", "1", "--json", str(out))
    result = processes.run(*argv, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = {line.split("|")[1].strip(): line for line in result.stdout.splitlines() if line.startswith("| ")}
    assert re.search(r"\| \d\.\d{3}/\d\.\d{3} ± \d\.\d{3}/\d\.\d{3} \|", rows["AgentFormer, this model"])
    got = json.loads(out.read_text())
    assert got["seed_offsets"] == [0, 1] and got["folds"]["eth"]["samples"] == 733
    noisy = got["folds"]["eth"]["methods"][CV_NOISE]
    assert len(noisy["ade"]) == 2 and noisy["ade"][0] != noisy["ade"][1]  # two different draws of the samples
    assert noisy["ade_mean"] == pytest.approx(sum(noisy["ade"]) / 2, abs=1e-5) and noisy["ade_std"] > 0
    model = got["folds"]["eth"]["methods"]["AgentFormer, this model"]
    if read_card(model_path("eth")).facts.get("latent") == "mean":  # the sampler's means: no draw at all
        assert model["ade"][0] == model["ade"][1] and model["ade_std"] == 0
    else:
        assert model["ade"][0] != model["ade"][1]
    # offset 0 is the draw of a plain run (the committed table)
    single = evaluate(AgentFormerForecaster(model_path("eth"), threads=2), load_fold("eth", "val"))
    assert model["ade"][0] == pytest.approx(single.ade, abs=1e-5)
    assert got["models"]["eth"]["sha256"] == read_card(model_path("eth")).sha256["model"]
    bad = processes.run("eval", "trajectories", "--fold", "eth", "--json", str(tmp_path / "nowhere" / "x.json"))
    assert bad.returncode == 2 and "does not exist" in bad.stderr and "Traceback" not in bad.stderr
