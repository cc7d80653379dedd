"""Fixtures shared by the suite: an in-process context, free loopback Zenoh endpoints and child processes that
never outlive a test. Waiting on a condition is physpose.testing.wait_for (with NodeRig, for nodes in-process)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from physpose.node import Context

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.fixture
def context() -> Iterator[Context]:
    """An in-process context (the bus without Zenoh), closed after the test."""
    with Context() as ctx:
        yield ctx


@pytest.fixture
def tcp_port() -> int:
    """A free loopback TCP port (for servers a test starts)."""
    return free_port()


@pytest.fixture(autouse=True)
def _own_rendezvous(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test's processes meet at a rendezvous of their own, never the default tcp/127.0.0.1:7447: tests
    that run at once (two xdist workers) or a developer's running graph do not see each other's topics."""
    monkeypatch.setenv("PHYSPOSE_ZENOH_ENDPOINT", f"tcp/127.0.0.1:{free_port()}")


@pytest.fixture
def zenoh_endpoint(monkeypatch: pytest.MonkeyPatch) -> str:
    """A fresh loopback rendezvous for this test, also exported to child processes."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    monkeypatch.setenv("PHYSPOSE_ZENOH_ENDPOINT", endpoint)
    return endpoint


class Processes:
    """Starts `python -m physpose ...` children and kills whatever is left at the end of the test."""

    def __init__(self) -> None:
        self.started: list[subprocess.Popen[str]] = []

    def start(self, *args: str, **kwargs: object) -> subprocess.Popen[str]:
        proc = subprocess.Popen(
            [sys.executable, "-m", "physpose", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=dict(os.environ),
            start_new_session=True,
            **kwargs,  # type: ignore[call-overload]
        )
        self.started.append(proc)
        return proc

    def run(self, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "physpose", *args],
            capture_output=True,
            text=True,
            timeout=timeout,
            env=dict(os.environ),
        )

    def cleanup(self) -> None:
        for proc in self.started:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)


@pytest.fixture
def processes() -> Iterator[Processes]:
    procs = Processes()
    try:
        yield procs
    finally:
        procs.cleanup()
