"""`physpose eval body` end to end on a short motion (the table, the JSON, bad input) and its noise model."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from physpose.cli.main import main
from physpose.evaluation.body import (
    BLAZEPOSE_ERRORS_PX,
    GROUND_TRUTH,
    ROWS,
    SITE_GROUPS,
    BodyEvalOptions,
    KeypointNoise,
    _params,
    available_rows,
    evaluate,
    noisy_keypoints,
)


def test_eval_body_prints_the_table_and_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "eval.json"
    rc = main(
        [
            "eval",
            "body",
            "--motions",
            "walker/turn_right0",
            "--seconds",
            "3",
            "--seeds",
            "0",
            "--keypoints",
            "truth",
            "--work",
            str(tmp_path / "work"),
            "--json",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    rows = available_rows(list(ROWS))
    assert "KinPose" in rows
    for name in [*rows, GROUND_TRUTH]:
        assert f"| {name} |" in text
    results = json.loads(out.read_text())
    row = results["sequences"]["turn_right0|0"]
    kin = row["KinPose"]
    assert kin["frames"] >= 85  # 3 s at 30 Hz, less any failing ground-truth frames
    assert 0 < kin["PA_MPJPE"] <= kin["MPJPE"] < 200  # exact keypoints: a close fit
    assert math.isfinite(kin["accel"]) and kin["ground_penetration"] == pytest.approx(0.0, abs=1e-6)
    assert "force_mean" not in kin  # no physics, no residual
    assert kin["foot_sliding_all"] >= 0 and "teleports_per_min" not in kin
    if "physics tracking" in rows:
        phys = row["physics tracking"]
        assert phys["force_mean"] > 0
        # the honest figures, over every frame: resets as teleports per minute of the 3 s, residual in BW
        assert phys["teleports_per_min"] == pytest.approx(phys["resets"] * 60 / (phys["frames"] / 30), rel=0.1)
        assert phys["force_mean_bw"] == pytest.approx(phys["impulse_bw_s_per_s"])
        assert 0 <= phys["valid_share"] <= 1 and phys["force_p95_bw"] <= 0.4 + 1e-6
        by_cause = sum(phys[f"teleports_{c}_per_min"] for c in ("head", "pose", "root", "value", "sim"))
        assert by_cause == pytest.approx(phys["teleports_per_min"], rel=0.1, abs=1e-9)  # every reset has one
        assert "What the physics cost" in text
        assert row["physics, no residual force"]["force_p95"] == pytest.approx(0.0, abs=1e-9)
        # the controller alone, following the true body: every frame, and closer to it than KinPose's fit
        oracle = row["expert on the true body"]
        assert oracle["frames"] == kin["frames"] and oracle["MPJPE"] < kin["MPJPE"]
    assert row[GROUND_TRUTH]["force_mean"] > 0 and "MPJPE" not in row[GROUND_TRUTH]
    assert results["summary"]["mean"]["KinPose"]["MPJPE"] == pytest.approx(kin["MPJPE"])
    assert (tmp_path / "work" / "turn_right0-third-seed0.mcap").is_file()  # kept, reused by a rerun
    if "physics tracking" in rows:  # the root gains reach the physics rows' expert, and only those
        stiff = evaluate(
            BodyEvalOptions(
                motions=["walker/turn_right0"],
                seconds=3,
                seeds=[0],
                keypoints="truth",
                work=str(tmp_path / "work"),
                rows=["KinPose", "physics tracking"],
                root_gains=(20.0, 20.0, 8.0),
            )
        )["sequences"]["turn_right0|0"]
        assert stiff["KinPose"]["MPJPE"] == pytest.approx(kin["MPJPE"])
        assert stiff["physics tracking"]["MPJPE"] != pytest.approx(row["physics tracking"]["MPJPE"], rel=1e-3)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["--motions", "missing_clip.txt"], "--motions missing_clip.txt: no such file"),
        (["--motions", "walker/turn_right0", "--keypoints", "openpose"], "--keypoints openpose: must be one of"),
        (["--split", "train"], "--split train: must be one of val, test"),
        (["--seeds", "0", "0"], "--seeds 0 0: must be distinct"),
        (["--motions", "no_such_clip", "--seconds", "2", "--seeds", "0"], "no_such_clip"),
        (["--motions", "walker/turn_right0", "--root-gains", "20", "0", "8"], "--root-gains 20.0 0.0 8.0: must be"),
        (["--motions", "walker/turn_right0", "--tracker", "no_such_dir"], "--tracker no_such_dir: no tracker model"),
    ],
)
def test_eval_body_bad_input_is_one_error_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], expected: str
) -> None:
    assert main(["eval", "body", "--work", str(tmp_path / "work"), *args]) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    assert lines[0].startswith("physpose eval: error: ") and expected in lines[0]
    assert captured.out == ""
    assert not list((tmp_path / "work").glob("*.mcap"))  # nothing generated


def test_noise_model_matches_blazeposes_measured_errors() -> None:
    """Keypoints 100 px tall: per group, the median and p90 error are BlazePose's measured ones, errors
    persist from frame to frame, and about drop_fraction of the keypoints drop out."""
    names = list(SITE_GROUPS)
    t = 20000
    truth = np.zeros((t, len(names), 3))
    truth[..., 0] = 160.0
    truth[..., 1] = np.linspace(70.0, 170.0, len(names))  # 100 px from the highest to the lowest
    truth[..., 2] = 1.0
    noise = KeypointNoise()
    kp = noisy_keypoints(truth, names, noise, np.random.default_rng(0))
    err = np.linalg.norm(kp[..., :2] - truth[..., :2], axis=-1)
    for group, (median, p90) in BLAZEPOSE_ERRORS_PX.items():
        cols = [i for i, n in enumerate(names) if SITE_GROUPS[n] == group]
        e = err[:, cols].ravel()
        assert np.median(e) == pytest.approx(median, rel=0.1), group
        assert np.percentile(e, 90) == pytest.approx(p90, rel=0.1), group
    dx = kp[:, 0, 0] - truth[:, 0, 0]
    assert np.corrcoef(dx[1:], dx[:-1])[0, 1] > 0.2  # not white: a detector's error persists
    dropped = kp[..., 2] == 0
    assert dropped.mean() == pytest.approx(noise.drop_fraction, rel=0.3)
    conf = kp[..., 2][~dropped]
    assert conf.min() >= noise.confidence[0] and conf.max() <= noise.confidence[1]
    # keypoints outside the image stay out
    truth[:10, 0, 2] = 0.0
    assert np.all(noisy_keypoints(truth[:50], names, noise, np.random.default_rng(1))[:10, 0, 2] == 0.0)


def test_noise_model_rejects_errors_no_mixture_has() -> None:
    # a p90 below the median's Rayleigh ratio cannot come from a Gaussian mixture of this outlier fraction
    from physpose.simpoe.noise import _mixture_scales

    with pytest.raises(ValueError, match="no inlier/outlier mixture"):
        _mixture_scales(3.0, 3.1, 0.15)
    s_in, s_out = _mixture_scales(2.1, 8.7, 0.15)
    assert 0 < s_in < s_out


def test_the_tracker_rows_take_the_given_tracker_and_run_only_when_there_is_one() -> None:
    o = BodyEvalOptions(tracker="my/tracker")
    assert _params("refinement + tracker", o, {}, "my/simpoe") == {"policy": "my/simpoe", "tracker": "my/tracker"}
    assert _params("tracker", BodyEvalOptions(), {}) == {"tracker": "default"}  # models/tracker
    assert _params("SimPoE", o, {}, "m") == {"policy": "m"}  # no tracker where the row has none
    assert "tracker" in available_rows(["KinPose", "tracker"], tracker="my/tracker")
    from physpose.cards import default_model_dir

    if not (default_model_dir("tracker") / "tracker.json").is_file():
        assert available_rows(["KinPose", "tracker", "refinement + tracker"]) == ["KinPose"]
