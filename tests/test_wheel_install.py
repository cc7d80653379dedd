"""Installed as a user installs it: the wheel built from this checkout, installed into a fresh venv, runs the
main launch (launch/physpose.launch.yaml, every half) from a folder that is not the checkout.

The fresh venv gets the wheel alone (`--no-deps`); its dependencies come from this venv's site-packages on
PYTHONPATH, which does not process .pth files, so the checkout's editable install (a .pth finder) stays
off and `physpose` is the wheel's. The build runs on a copy of the checkout, so that it leaves no build/
folder here and sees no stale one.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from physpose.nodes.summary import read_medians

from physpose.testing import wait_for

ROOT = Path(__file__).resolve().parent.parent
LEFT_OUT_AT_TOP = {".git", ".venv", "build", "dist", "out", "shared", ".pytest_cache", ".mypy_cache", ".ruff_cache"}
OUTPUTS = ("ego_pose", "body_pose", "/cam0/detections", "/trajectories", "/decision")


def _ignore(folder: str, names: list[str]) -> set[str]:
    top = Path(folder) == ROOT
    return {
        n for n in names if n == "__pycache__" or n.endswith((".egg-info", ".pyc")) or (top and n in LEFT_OUT_AT_TOP)
    }


def _run(cmd: list[str], timeout: float, **kwargs: object) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, check=False, **kwargs)  # type: ignore[call-overload]
    assert done.returncode == 0, f"{cmd}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"
    return done  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def fresh(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the checkout's wheel installed (no dependencies)."""
    base = tmp_path_factory.mktemp("wheel")
    source, wheels, venv = base / "source", base / "wheels", base / "fresh"
    shutil.copytree(ROOT, source, ignore=_ignore, symlinks=True)
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-q",
            "-w",
            str(wheels),
            str(source),
        ],
        timeout=600,
    )
    (wheel,) = wheels.glob("physpose-*.whl")
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], timeout=120)
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(venv / "bin" / "python"),
            "install",
            "--no-deps",
            "--no-index",
            "-q",
            str(wheel),
        ],
        timeout=600,
    )
    return venv


def _unpublished(summary: Path) -> list[str]:
    """The outputs the summary's JSON (the medians so far) has no rate for yet: those that have not published."""
    medians = read_medians(summary)
    return [name for name in OUTPUTS if "rate Hz" not in medians.get(name, {})]


def _why(summary: Path, log: Path, logs: Path) -> str:
    """What a failure shows: the outputs not published, the launch's start (which processes came up when) and
    its end, and the end of each process's own log."""
    text = log.read_text()
    parts = [f"unpublished: {_unpublished(summary)}", text[:2500], "...", text[-2500:]]
    for process in sorted(logs.glob("*.log")):
        parts += [f"--- {process.name}", process.read_text()[-1500:]]
    return "\n".join(parts)


def fresh_env(venv: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    paths = sysconfig.get_paths()
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys([paths["purelib"], paths["platlib"]]))
    env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(venv)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def test_the_wheel_holds_every_model_folder_and_the_fresh_venv_imports_it(fresh: Path, tmp_path: Path) -> None:
    probe = "import json, physpose, physpose.resources as r; print(json.dumps([physpose.__file__, str(r.share_dir())]))"
    done = _run([str(fresh / "bin" / "python"), "-c", probe], timeout=120, env=fresh_env(fresh), cwd=tmp_path)
    module, share = json.loads(done.stdout.strip().splitlines()[-1])
    assert Path(module).is_relative_to(fresh), module  # the wheel's, not the checkout's
    assert Path(share) == fresh / "share" / "physpose"

    def model_folders(models: Path) -> set[str]:  # pip byte-compiles models/tfjs_to_onnx.py into __pycache__
        return {p.name for p in models.iterdir() if p.is_dir() and p.name != "__pycache__"}

    installed = model_folders(fresh / "share" / "physpose" / "models")
    assert installed == model_folders(ROOT / "models")
    assert {"motion", "motion_k50"} <= installed
    for card in ("motion/motion.json", "motion_k50/motion.json", "blazepose/pose_landmark_full.yaml"):
        assert (fresh / "share" / "physpose" / "models" / card).is_file()


def test_the_main_launch_runs_from_the_wheel_in_any_folder(fresh: Path, tmp_path: Path, zenoh_endpoint: str) -> None:
    env = fresh_env(fresh) | {"PHYSPOSE_ZENOH_ENDPOINT": zenoh_endpoint}
    work = tmp_path / "anywhere"
    work.mkdir()
    physpose = str(fresh / "bin" / "physpose")  # the console script, its shebang the fresh python
    printed = _run([physpose, "launch", "physpose.launch.yaml", "--print"], timeout=120, env=env, cwd=work).stdout
    share = fresh / "share" / "physpose"
    assert f"launch file: {share / 'launch' / 'physpose.launch.yaml'}" in printed
    assert f"{share / 'recordings' / 'demo_walk.mcap'}" in printed and str(ROOT) not in printed
    assert f"cmd: {fresh / 'bin' / 'python'} -m physpose container" in printed

    summary, log = tmp_path / "summary.json", tmp_path / "launch.out"
    with log.open("w") as sink:
        proc = subprocess.Popen(
            [
                physpose,
                "launch",
                "--log-dir",
                str(tmp_path / "logs"),
                "physpose.launch.yaml",
                "--duration",
                "600",  # a bound on a run that never gets there, far beyond the wait below
                f"summary_json:={summary}",
            ],
            stdout=sink,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
            cwd=work,
            start_new_session=True,
        )
    try:  # until every output has published (the summary replaces its JSON after every screen), then Ctrl-C
        published = wait_for(lambda: not _unpublished(summary) or proc.poll() is not None, 300.0, interval=0.5)
        assert published and proc.poll() is None, _why(summary, log, tmp_path / "logs")
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    output = log.read_text()
    assert proc.returncode == 0, output[-5000:]
    assert "Traceback" not in output and "could not start" not in output, output[-5000:]
    assert not _unpublished(summary), (_unpublished(summary), output[-3000:])
    # start-up noise a user cannot act on: a latest-only queue doing its job, ages counted from the epoch
    assert "(queue depth 1)" not in output, output[-5000:]
    ages = [float(a) for a in re.findall(r"([0-9.]+) s old", output)]
    assert all(a < 1e6 for a in ages), ages
