"""Helpers of the launch tests: launch files on disk, `physpose launch` as a real child, orphan checks.

Every process a test starts inherits a unique PHYSPOSE_TEST_TOKEN, so "no process left behind" is
checked by scanning /proc for that token: it finds grandchildren too, whoever their parent is now.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from physpose.testing import OutputLines

TOKEN_VAR = "PHYSPOSE_TEST_TOKEN"
ROOT = Path(__file__).resolve().parents[2]


def write(directory: Path, name: str, text: str) -> Path:
    path = directory / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text).lstrip("\n"), encoding="utf-8")
    return path


def alive(pid: int) -> bool:
    """True while the process exists and is not a zombie (a container's PID 1 may never reap)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def processes_with_token(token: str) -> list[int]:
    """Live processes whose environment carries this test's token."""
    needle = f"{TOKEN_VAR}={token}".encode()
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
        except OSError:
            continue
        if needle in environ.split(b"\0") and alive(int(entry.name)):
            found.append(int(entry.name))
    return found


class LaunchRun:
    """`python -m physpose launch ...` in its own session, its output collected line by line."""

    def __init__(self, args: list[str], env: dict[str, str], cwd: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "physpose", "launch", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            cwd=cwd,
            start_new_session=True,
        )
        assert self.proc.stdout is not None
        self.out = OutputLines(self.proc.stdout)

    @property
    def lines(self) -> list[str]:
        return self.out.lines

    @property
    def output(self) -> str:
        return self.out.text

    def wait_for(self, pattern: str, timeout: float = 60.0, after: int = 0) -> re.Match[str]:
        """The first output line from index `after` matching `pattern`; fails the test on timeout."""
        return self.out.wait_for(pattern, timeout, after)

    def pid_of(self, name: str, timeout: float = 60.0, after: int = 0) -> int:
        match = self.wait_for(rf"started {re.escape(name)} \(pid (\d+)\)", timeout, after)
        return int(match.group(1))

    def send(self, sig: signal.Signals) -> None:
        self.proc.send_signal(sig)

    def wait(self, timeout: float = 30.0) -> int:
        code = self.proc.wait(timeout=timeout)
        self.out.join(5.0)
        return code


@pytest.fixture
def token() -> str:
    return uuid.uuid4().hex


@pytest.fixture
def launch_env(zenoh_endpoint: str, token: str) -> dict[str, str]:
    """The environment of a test's launch: its own rendezvous and its own token."""
    env = dict(os.environ)
    env[TOKEN_VAR] = token
    env["PHYSPOSE_ZENOH_ENDPOINT"] = zenoh_endpoint
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def start_launch(launch_env: dict[str, str], tmp_path: Path, token: str) -> Iterator[Callable[..., LaunchRun]]:
    """Starts `physpose launch`; at the end kills whatever of the test is still running."""
    runs: list[LaunchRun] = []

    def start(*args: str, env: dict[str, str] | None = None) -> LaunchRun:
        run = LaunchRun(["--log-dir", str(tmp_path / "logs"), *args], env or launch_env, tmp_path)
        runs.append(run)
        return run

    yield start
    for run in runs:
        if run.proc.poll() is None:
            os.killpg(run.proc.pid, signal.SIGKILL)
            run.proc.wait(timeout=10)
    for pid in processes_with_token(token):
        os.kill(pid, signal.SIGKILL)
