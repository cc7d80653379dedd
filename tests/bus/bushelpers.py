"""Helpers of the bus tests: Zenoh sessions configured as rmw_zenoh configures
them, and the independent rmw_zenoh implementation (ROBOTIS zenoh_ros2_sdk) copied to a temporary folder."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import pytest
import zenoh

ROOT = Path(__file__).resolve().parents[2]


def rmw_zenoh_peer_config(router: str) -> dict[str, Any]:
    """A session as rmw_zenoh opens one (DEFAULT_RMW_ZENOH_SESSION_CONFIG), on loopback."""
    return {
        "mode": "peer",
        "connect": {"endpoints": [router]},
        "listen": {"endpoints": ["tcp/127.0.0.1:0"]},
        "scouting": {
            "multicast": {"enabled": False},
            "gossip": {
                "enabled": True,
                "multihop": False,
                "target": {"router": ["router", "peer"], "peer": ["router"]},
                "autoconnect": {"router": [], "peer": ["router", "peer"]},
            },
        },
        "timestamping": {"enabled": True},
    }


def open_peer(router: str) -> Any:
    return zenoh.open(zenoh.Config.from_json5(json.dumps(rmw_zenoh_peer_config(router))))


def open_client(router: str) -> Any:
    cfg = {
        "mode": "client",
        "connect": {"endpoints": [router]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))


def sdk_source() -> Path | None:
    """Where the shared third-party SDK lies (beside the checkout, or inside it)."""
    for candidate in (
        os.environ.get("PHYSPOSE_ZENOH_ROS2_SDK"),
        ROOT / "shared" / "third_party" / "zenoh_ros2_sdk",
        ROOT.parent / "shared" / "third_party" / "zenoh_ros2_sdk",
    ):
        if candidate and (Path(candidate) / "zenoh_ros2_sdk" / "__init__.py").is_file():
            return Path(candidate)
    return None


def install_sdk(tmp: Path) -> Any:
    """A writable copy of the SDK (with physpose_msgs added to its messages), imported from there."""
    source = sdk_source()
    if source is None:
        pytest.skip("the third-party zenoh_ros2_sdk is not in this checkout (shared/third_party)")
    pytest.importorskip("git", reason="the SDK needs GitPython (pip install -e '.[dev]')")
    copy = tmp / "zenoh_ros2_sdk"
    shutil.copytree(source, copy, ignore=shutil.ignore_patterns("__pycache__", ".git"))
    ours = copy / "messages" / "physpose_msgs" / "msg"
    ours.mkdir(parents=True, exist_ok=True)
    for msg in (ROOT / "msgs").glob("*.msg"):
        shutil.copy(msg, ours / msg.name)
    for name in [m for m in sys.modules if m == "zenoh_ros2_sdk" or m.startswith("zenoh_ros2_sdk.")]:
        del sys.modules[name]  # another test's copy, imported earlier in this process
    sys.path[:] = [p for p in sys.path if Path(p).name != "zenoh_ros2_sdk"]  # and its folder
    sys.path.insert(0, str(copy))
    import zenoh_ros2_sdk

    assert Path(zenoh_ros2_sdk.__file__).resolve().is_relative_to(copy.resolve())
    return zenoh_ros2_sdk


def close_sdk_session(sdk: Any) -> None:
    """The SDK keeps one session per process (a singleton): close it so that the next test opens its own."""
    from zenoh_ros2_sdk.session import ZenohSession

    if ZenohSession._instance is not None:
        ZenohSession._instance.close()
        ZenohSession._instance = None
