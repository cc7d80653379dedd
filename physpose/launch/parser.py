"""Parses, validates and resolves YAML launch files (ROS 2 launch YAML syntax) into a LaunchDescription.

A launch file is data: a top-level `launch:` list of actions (`arg`, `let`, `node`, `container`,
`group`, `push_ros_namespace`, `include`), with `$(...)` substitutions in strings. Actions are
resolved in order, like ROS 2 does, because `arg`/`let` define what later `$(var ...)` read.
Every problem found is collected with its file, line and key, and reported together before
anything is started. Resolution is bounded: groups and includes nest at most `MAX_NESTING` deep, at
most `MAX_ACTIONS` actions are read (YAML aliases and includes can repeat a part many times), and a
launch starts at most `max_processes` processes (default `DEFAULT_MAX_PROCESSES`). Parts switched
off by `if`/`unless` are still checked for unknown keys and wrongly typed literals, but their
substitutions are not evaluated.

The parts: `schema` (the keys each action takes, the limits, literal conversions), `resolution` (the
scope, the shared `LaunchContext` and the readers that report problems), `actions` (one function per
action, registered by name), `node_keys` (a process's and a node's keys); this module is the entry.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from physpose.launch.actions import run_file
from physpose.launch.errors import Diagnostic, LaunchError
from physpose.launch.model import LaunchArgument, LaunchDescription, Location, ProcessSpec
from physpose.launch.resolution import LaunchContext, LimitReached, Scope
from physpose.launch.schema import (
    ARG_NAME,
    DEFAULT_MAX_PROCESSES,
    MAX_ACTIONS,
    MAX_NESTING,
    scalar_text,
    show,
)
from physpose.launch.yaml_loader import MarkedList, MarkedMap, load_yaml_file

__all__ = [
    "DEFAULT_MAX_PROCESSES",
    "MAX_ACTIONS",
    "MAX_NESTING",
    "declared_arguments",
    "parse_cli_arguments",
    "parse_launch_file",
]


def _labels(processes: Sequence[ProcessSpec]) -> list[ProcessSpec]:
    """Process labels name log prefixes and files, so they are made unique (namespace, then a number)."""
    counts: dict[str, int] = {}
    for proc in processes:
        counts[proc.label] = counts.get(proc.label, 0) + 1
    used: set[str] = set()
    out: list[ProcessSpec] = []
    for proc in processes:
        label = proc.label
        ns = proc.nodes[0].namespace.strip("/") if proc.kind == "node" else ""
        if counts[label] > 1 and ns:
            label = f"{ns.replace('/', '.')}.{label}"
        base, number = label, 2
        while label in used:
            label = f"{base}-{number}"
            number += 1
        used.add(label)
        out.append(dataclasses.replace(proc, label=label))
    return out


def parse_launch_file(
    path: str | os.PathLike[str],
    arguments: Mapping[str, str] | None = None,
    *,
    environ: Mapping[str, str] | None = None,
    check_nodes: bool = True,
    max_processes: int = DEFAULT_MAX_PROCESSES,
    allow_loader_env: bool = False,
) -> LaunchDescription:
    """Resolves a launch file with `name:=value` arguments; a LaunchError lists every problem found.

    max_processes: more processes than this is an error (found while resolving, before any starts).
    allow_loader_env: let `env` set variables that change what code a child loads (PYTHONPATH, ...).
    """
    file = Path(path)
    given = dict(arguments or {})
    resolver = LaunchContext(
        dict(os.environ) if environ is None else environ,
        check_nodes,
        max_processes=max_processes,
        allow_loader_env=allow_loader_env,
    )
    scope = Scope(file=file, display=str(path), configurations=dict(given))
    if not file.is_file():
        raise LaunchError("no such launch file", file=str(path))
    try:
        run_file(resolver, scope)
    except LimitReached as limit:  # what was found before the limit is reported too
        raise LaunchError([*resolver.diagnostics, limit.diagnostic]) from limit
    for name in given:
        if name not in resolver.declared:
            declared = ", ".join(sorted(resolver.declared)) or "none"
            resolver.diagnostics.append(
                Diagnostic(
                    f"unknown argument {name!r} given on the command line (declared: {declared})",
                    str(path),
                    None,
                    name,
                )
            )
    if resolver.diagnostics:
        raise LaunchError(resolver.diagnostics)
    return LaunchDescription(
        file=str(path),
        arguments=tuple(resolver.arguments),
        configurations={k: v for k, v in scope.configurations.items()},
        processes=tuple(_labels(resolver.processes)),
    )


def declared_arguments(path: str | os.PathLike[str]) -> list[LaunchArgument]:
    """The `arg`s a file declares (also inside groups), unresolved: what `--show-args` lists."""
    file = Path(path)
    root = load_yaml_file(file, str(path))
    found: list[LaunchArgument] = []
    walked: set[int] = set()  # a list repeated through aliases is listed once (and not walked 3**n times)

    def walk(actions: Any) -> None:
        if not isinstance(actions, MarkedList) or id(actions) in walked:
            return
        walked.add(id(actions))
        for item in actions:
            if not isinstance(item, MarkedMap) or len(item) != 1:
                continue
            (kind,) = item.keys()
            body = item[kind]
            if kind == "arg" and isinstance(body, MarkedMap) and isinstance(body.get("name"), str):
                default = body.get("default")
                if default is not None and not isinstance(default, bool | int | float | str):
                    raise LaunchError(
                        f"wrong type: expected a string, number or boolean, got {show(default)}",
                        file=str(path),
                        line=body.value_lines.get("default", body.line),
                        key="arg.default",
                    )
                found.append(
                    LaunchArgument(
                        body["name"],
                        None if default is None else scalar_text(default),
                        str(body.get("description", "")),
                        Location(str(path), body.line),
                    )
                )
            elif kind == "group":
                walk(body.get("children") if isinstance(body, MarkedMap) else body)

    if isinstance(root, MarkedMap):
        walk(root.get("launch"))
    return found


def parse_cli_arguments(tokens: Sequence[str]) -> dict[str, str]:
    """`name:=value` tokens of the command line."""
    out: dict[str, str] = {}
    problems: list[Diagnostic] = []
    for token in tokens:
        name, sep, value = token.partition(":=")
        if not sep or not ARG_NAME.fullmatch(name):
            problems.append(Diagnostic(f"launch arguments have the form name:=value, got {token!r}", key=token))
            continue
        out[name] = value
    if problems:
        raise LaunchError(problems)
    return out
