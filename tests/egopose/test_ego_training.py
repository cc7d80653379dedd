"""A few-iteration EgoPose training run, end to end through the CLI: data, every stage, ONNX checked."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch", reason="training needs the [train] extra (make test installs it)")


def test_a_quick_training_run_exports_networks_that_match_pytorch(tmp_path: Path) -> None:
    from physpose.cli.main import main
    from physpose.egopose.models import EgoModels

    out = tmp_path / "models"
    rc = main(["train", "ego", "--quick", "--work", str(tmp_path / "work"), "--out", str(out), "--jobs", "2"])
    assert rc == 0
    card = json.loads((out / "egopose.json").read_text())
    errors = card["training"]["onnx_max_abs_error"] | card["training"]["forecaster"]["onnx_max_abs_error"]
    assert set(errors) == set(card["files"]) and max(errors.values()) <= 1e-4
    t = card["training"]
    assert t["ppo"]["iterations"] and t["encoder"]["steps"] > 0 and t["database_frames"] > 100
    assert len(t["matching"]["candidates"]) == 2 and t["value"]["calibration"]["candidates"]
    assert 0 < card["fail_safe"]["kappa"] < 1 and card["match"] == t["matching"]["chosen"]
    assert card["training"]["sequences"]["train"][0]["sha256"]
    assert (out / "egopose_curves.png").stat().st_size > 10_000
    models = EgoModels(out)  # the run time loads what training wrote, hashes checked
    assert models.card.state_size == 67 and models.database.size == t["database_frames"]
    # the last stage: the tracked mode's learned forecaster, two members, scored on val beside its baselines
    f = t["forecaster"]
    assert [m["kind"] for m in f["members"]] == ["tracked", "truth"] and f["windows"] > 0
    assert set(f["val_tracked_pasts"]) == {"learned forecaster", "kinematic recurrent", "constant pose"}
    assert models.has_forecaster and models.learned_forecast(np.zeros((30, 67)), 4).shape == (4, 67)
    assert (out / "forecaster_curves.png").stat().st_size > 5_000
