"""`physpose eval body-video` on a real video (TUD-Campus, its first 40 frames) with a guessed camera."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from physpose.resources import data_dir

VIDEO = "real/tud/TUD-Campus/TUD-Campus.mp4"


@pytest.fixture(scope="module")
def video() -> Path:
    path = data_dir(None) / VIDEO
    assert path.is_file(), f"the shared data's {VIDEO} is missing"
    return path


def test_real_video_reports_each_person_followed(video: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "physpose",
            "eval",
            "body-video",
            str(video),
            "--hfov",
            "60",
            "--height",
            "1.85",
            "--pitch",
            "8",
            "--max-frames",
            "60",
            "--json",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=os.environ | {"MUJOCO_GL": "egl"},
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert "| person | s | seen whole | teleports (by the value fail-safe) | per 20 s |" in run.stdout
    r = json.loads(out.read_text())
    assert r["frames"] == 60 and r["size"] == [640, 480] and r["fps"] == pytest.approx(25.0)
    assert r["people"], "nobody followed for 2 s in TUD-Campus's first 60 frames"
    for p in r["people"]:
        assert p["frames"] >= 50 and p["seconds"] == pytest.approx(p["frames"] / 25.0, abs=0.01)
        assert p["teleports_per_20s"] == pytest.approx(p["teleports"] * 20.0 / p["seconds"], abs=0.01)
        assert 0.0 <= p["force_median_bw"] <= p["force_p95_bw"] <= 0.4 + 1e-6  # within the residual's bound
        assert (p["jump_mean_m"] is None) == (p["teleports"] == 0)


def test_bad_arguments_exit_2_naming_them(video: Path, tmp_path: Path) -> None:
    for args, word in (
        (["/no/such.mp4"], "no such video"),
        ([str(video), "--pitch", "100"], "--pitch"),
        ([str(video), "--ground", str(tmp_path / "g.yaml")], "--ground"),
        ([str(video), "--tracker", str(tmp_path)], "--tracker"),
    ):
        run = subprocess.run(
            [sys.executable, "-m", "physpose", "eval", "body-video", *args], capture_output=True, text=True, timeout=120
        )
        assert run.returncode == 2 and word in run.stderr
