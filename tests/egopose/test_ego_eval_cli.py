"""`physpose eval ego` end to end on a short motion: the table, the JSON, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from physpose.cli.main import main
from physpose.evaluation.ego import BASELINES, VARIANTS


def test_eval_ego_prints_the_table_and_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "eval.json"
    rc = main(
        [
            "eval",
            "ego",
            "--motions",
            "walker/turn_right0",
            "--seconds",
            "4",
            "--seeds",
            "0",
            "--work",
            str(tmp_path / "work"),
            "--json",
            str(out),
            "--no-head-bound",  # tested on its own (test_head_bound.py)
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    for name in VARIANTS:
        assert f"| {name} |" in text
    assert "| EgoPose forecast |" in text and "| constant pose |" in text and "| kinematic recurrent |" in text
    results = json.loads(out.read_text())
    row = results["sequences"]["turn_right0|0"]
    main_row = row["EgoPose (value fail-safe)"]
    assert main_row["frames"] > 100 and main_row["E_pose"] > 0
    assert main_row["force_max"] <= 0.4 + 1e-6 and main_row["torque_max"] <= 100.0 + 1e-6  # the bound, every step
    assert "force_mean" not in row["PoseReg"]  # no physics, no residual
    tracked = row["PoseReg, tracked physically"]  # PoseReg followed by the body tracker: its residual and resets
    assert tracked["force_mean"] > 0 and tracked["force_max"] <= 0.4 + 1e-6
    assert 0 <= tracked["teleports_per_min"] <= tracked["N_reset"] / (tracked["frames"] / 1800) + 1e-9
    assert row["ground truth"]["E_pose"] == pytest.approx(0.0)
    assert row["ground truth"]["falls_per_min"] == 0.0  # the walker never lies on the floor
    for name in BASELINES:  # one pose held: no motion at all, and worse than the truth
        assert f"| {name} |" in text
        assert row[name]["A_accl"] == pytest.approx(0.0) and row[name]["MPJPE"] > 0
    # the estimate is compared with the trivial baselines on the same frames, not with a fixed number
    assert min(row[name]["MPJPE"] for name in BASELINES) > 0.5 * main_row["MPJPE"]
    assert row["forecast"]["EgoPose forecast"]["forecasts"] >= 1
    # the tracked mode's forecasts: the node's (the learned forecast followed physically) and the learned
    # forecaster's own kinematic one, from the same pasts, beside the baselines
    ours = row["forecast tracked"]
    assert ours["EgoPose forecast"]["forecasts"] >= 1 and ours["EgoPose forecast"]["resets"] >= 0
    assert ours["learned forecast, kinematic"]["forecasts"] == ours["constant pose"]["forecasts"]
    assert ours["EgoPose forecast"]["0.33s"] != ours["learned forecast, kinematic"]["0.33s"]
    assert "Forecasting from the tracked estimate" in text and "| learned forecast, kinematic |" in text
    # the head camera's motion read from the flow: a fraction of its true speeds wrong
    head = row["head motion"]
    assert head["frames"] > 100 and head["rotation_error_deg_s"] < 0.5 * head["angular_speed_deg_s"]
    assert head["speed_error_m_s"] < 0.5 * head["speed_m_s"] and "The head camera's motion" in text
    assert "true head -> body" not in text  # --no-head-bound


def test_eval_ego_bad_input_is_one_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["eval", "ego", "--bag", str(tmp_path / "missing.mcap")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["eval", "ego", "--models", str(tmp_path), "--motions", "walker/turn_right0"]) == 2
    assert "no EgoPose model card" in capsys.readouterr().err
    assert main(["eval", "ego", "--motions", "no_such_clip", "--seconds", "2", "--seeds", "0"]) == 2
    assert "no_such_clip" in capsys.readouterr().err
