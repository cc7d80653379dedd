"""Every command has --help and answers bad input with one clear line and a non-zero exit."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from physpose.cli.main import build_parser


def physpose(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "physpose", *args], capture_output=True, text=True, timeout=60)


def _command_paths() -> list[list[str]]:
    """Every command and verb the parser knows, found by walking it."""
    import argparse

    paths: list[list[str]] = []

    def walk(parser: argparse.ArgumentParser, prefix: list[str]) -> None:
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, child in action.choices.items():
                    paths.append([*prefix, name])
                    walk(child, [*prefix, name])

    walk(build_parser(), [])
    return paths


def test_the_parser_knows_the_core_commands() -> None:
    paths = {" ".join(p) for p in _command_paths()}
    assert {
        "run",
        "container",
        "router",
        "topic list",
        "topic echo",
        "topic hz",
        "topic pub",
        "node list",
        "interface show",
        "interface list",
    } <= paths


@pytest.mark.parametrize("path", _command_paths(), ids=lambda p: " ".join(p))
def test_help(path: list[str]) -> None:
    result = physpose(*path, "--help")
    assert result.returncode == 0, result.stderr
    assert "usage:" in result.stdout


def test_node_help_lists_parameters() -> None:
    result = physpose("run", "talker", "--help")
    assert result.returncode == 0
    assert "rate_hz (float, default 30.0)" in result.stdout and "frames published per second" in result.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["run", "nosuch"], "package 'physpose' has no node 'nosuch' (it has: "),
        (["run", "talker", "-p", "rate_hz"], "must have the form key:=value"),
        (["run", "talker", "-r", "a=b"], "must have the form from:=to"),
        (["interface", "show", "sensor_msgs/msg/Nope"], "unknown message type"),
        (["topic", "pub", "/x", "std_msgs/msg/String", "{data: 3}", "--once"], "data must be a string"),
        (["topic", "echo", "bad//name", "--zenoh-endpoint", "tcp/127.0.0.1:9"], "must not contain '//'"),
        (["topic", "list", "--zenoh-endpoint", "tcp/127.0.0.1:9"], "cannot reach the Zenoh rendezvous"),
        (["container", "--spec", "/nonexistent.json"], "/nonexistent.json"),
        (["motion", "track", "walk", "--residual-cost", "0"], "--residual-cost must be positive (got 0.0)"),
    ],
)
def test_bad_input_is_one_clear_line(args: list[str], message: str) -> None:
    result = physpose(*args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr


def test_offscreen_rendering_adds_no_line_to_an_error() -> None:
    """Under MUJOCO_GL=egl, `import mujoco` makes PyOpenGL log an INFO line; a command's error stays one line."""
    env = {**os.environ, "MUJOCO_GL": "egl"}
    args = [sys.executable, "-m", "physpose", "motion", "track", "walk", "--residual-cost", "0"]
    result = subprocess.run(args, capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode == 2 and result.stderr.strip().splitlines() == [
        "physpose motion: error: --residual-cost must be positive (got 0.0)"
    ], result.stderr


NOWHERE = ["--zenoh-endpoint", "tcp/127.0.0.1:9"]  # parameters are checked before any network is joined


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["-p", "rate_hz:=abc"],
            "physpose run: error: -p rate_hz: wrong type: physpose/talker parameter rate_hz is float, got 'abc'",
        ),
        (
            ["-p", "rate_hz:=5", "-p", "widht:=3"],
            "physpose run: error: -p widht: unknown parameter of physpose/talker; did you mean 'width'? (it has: "
            "best_effort, diagnostics_s, frame_id, height, rate_hz, use_sim_time, width)",
        ),
        (
            ["-p", "width:=[1, 2]", "-p", "use_sim_time:=maybe"],
            "physpose run: error: -p width: wrong type: physpose/talker parameter width is int, got [1, 2]; "
            "-p use_sim_time: wrong type: physpose/talker parameter use_sim_time is bool, got 'maybe'",
        ),
    ],
)
def test_bad_parameters_of_run_are_one_error_line(args: list[str], message: str) -> None:
    result = physpose("run", "talker", *args, *NOWHERE)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [message]


def test_a_params_file_of_run_is_checked_like_p(tmp_path: Path) -> None:
    wrong = tmp_path / "wrong.yaml"
    wrong.write_text("/cam:\n  ros__parameters:\n    rate_hz: fast\n")
    result = physpose("run", "talker", "--name", "cam", "--params-file", str(wrong), *NOWHERE)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"physpose run: error: --params-file {wrong}: wrong type: physpose/talker parameter rate_hz is float, "
        "got 'fast'"
    ]
    deep = tmp_path / "deep.yaml"
    deep.write_text("talker: {ros__parameters: {x: " + "[" * 2000 + "]" * 2000 + "}}\n")
    result = physpose("run", "talker", "--params-file", str(deep), *NOWHERE)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"physpose run: error: cannot read parameters file {deep}: nested too deeply"
    ]


def test_a_node_that_cannot_start_exits_nonzero() -> None:
    result = physpose("run", "image_folder", "--zenoh-endpoint", "tcp/127.0.0.1:9")
    assert result.returncode == 1
    assert (
        "node image_folder (physpose/image_folder) could not start: parameter path: give the folder to play"
        in result.stderr
    )
