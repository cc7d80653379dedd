"""Fixtures of the bus tests."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from bushelpers import close_sdk_session, install_sdk


@pytest.fixture
def sdk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    """The independent rmw_zenoh client (../shared/third_party), installed for this test, its session closed
    after it; skipped where the checkout has no copy."""
    monkeypatch.setenv(
        "ZENOH_CONFIG_OVERRIDE",
        'mode="peer";scouting/multicast/enabled=false;listen/endpoints=["tcp/127.0.0.1:0"]',
    )
    monkeypatch.setenv("ZENOH_ROS2_SDK_CACHE", str(tmp_path / "sdk-cache"))  # never cloned: messages are local
    module = install_sdk(tmp_path)
    try:
        yield module
    finally:
        close_sdk_session(module)
