"""The examples/ packages, installed as a user installs a package of their own, run with physpose: their nodes
are found by entry point (group physpose.nodes) and their launch files publish on the real bus.

The package is built from a copy (no build/ or .egg-info left in examples/) with pip, without build isolation
or an index (the build backend is this venv's setuptools), into a folder of its own put on PYTHONPATH: the
children `physpose` starts see it beside the checkout's editable physpose.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from physpose.bus import ZenohSettings
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
from physpose.testing import wait_for

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "person_counter"
LAUNCH = EXAMPLE / "launch" / "person_counter.launch.yaml"


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The folder the example package was pip-installed into (`pip install --target`)."""
    base = tmp_path_factory.mktemp("example")
    source, target = base / "person_counter", base / "site"
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-q",
            "--target",
            str(target),
            str(source),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert (target / "person_counter" / "node.py").is_file()
    return target


@pytest.fixture
def on_path(installed: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The installed example, on the PYTHONPATH of every child this test starts."""
    paths = [str(installed), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(paths))
    return installed


def test_the_example_node_is_found_by_its_entry_point(on_path: Path, processes: Any) -> None:
    shown = processes.run("run", "person_counter", "--pkg", "person_counter", "--help")
    assert shown.returncode == 0, shown.stdout + shown.stderr
    assert "min_confidence" in shown.stdout and "min_keypoints" in shown.stdout
    bad = processes.run("launch", str(LAUNCH), "min_confidence:=1.5", "--print")
    assert bad.returncode == 2 and "min_confidence" in bad.stderr, bad.stderr  # its range, checked at launch


def test_the_example_launch_publishes_the_count_on_the_bus(
    on_path: Path, processes: Any, zenoh_endpoint: str, tmp_path: Path
) -> None:
    with Context(ZenohSettings(endpoint=zenoh_endpoint)) as ctx:  # this process hosts the rendezvous
        watcher = Node("watcher", NodeOptions(context=ctx))
        counts: list[Any] = []
        watcher.create_subscription("std_msgs/msg/UInt32", "/cam0/people", counts.append)
        executor = SingleThreadedExecutor()
        executor.add_node(watcher)
        launch = processes.start("launch", str(LAUNCH), "rate:=2.0", "--log-dir", str(tmp_path / "logs"), cwd=tmp_path)
        try:
            assert wait_for(lambda: len(counts) >= 30, timeout=60.0, spin=executor), "no counts on /cam0/people"
        finally:
            launch.send_signal(signal.SIGINT)
            out, _ = launch.communicate(timeout=30)
    assert launch.returncode == 0, out
    assert {m.data for m in counts} == {1}, sorted({m.data for m in counts})  # the demo bag's one walker
    assert "[person_counter] [INFO] [physpose.person_counter] people: 1" in out, out
