"""The resolved launch graph: what `physpose launch` starts, after arguments, groups and includes.

Everything here is plain data with every substitution already evaluated, so `--print` can show
exactly what would run and the supervisor never looks at YAML.
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from physpose.node.spec import NodeSpec, ParamValue, format_param_value

__all__ = [
    "LaunchArgument",
    "LaunchDescription",
    "Location",
    "NodeSpec",
    "Output",
    "ParamValue",
    "ProcessSpec",
    "Respawn",
    "format_param_value",
]

Output = Literal["screen", "log", "both"]


@dataclass(frozen=True)
class Location:
    """Where something was declared: shown in `--print` and in runtime messages."""

    file: str
    line: int

    def __str__(self) -> str:
        return f"{self.file}:{self.line}"


@dataclass(frozen=True)
class LaunchArgument:
    """A declared `arg`: `default` None means the caller must give it."""

    name: str
    default: str | None
    description: str
    location: Location


@dataclass(frozen=True)
class Respawn:
    """When and how often a process that exited is started again: exponential backoff and a burst limit.

    Like systemd's Restart=: the n-th restart in a row waits `delay * 2**(n-1)` seconds, at most
    `delay_max` (never less than `delay`); a run that lasted `interval` seconds resets the doubling.
    A process that would be started more than `burst` times within `interval` seconds is given up, as
    is one restarted `max_retries` times (-1: no such limit). Giving up is a failure of the launch.
    """

    delay: float = 0.1
    delay_max: float = 10.0
    burst: int = 5
    interval: float = 10.0
    max_retries: int = -1

    def delay_for(self, attempt: int) -> float:
        """The wait before restart `attempt` (1-based) of a run of quick failures."""
        cap = max(self.delay, self.delay_max)
        return min(cap, self.delay * 2.0 ** min(attempt - 1, 60))

    def describe(self) -> str:
        retries = "unlimited" if self.max_retries < 0 else str(self.max_retries)
        return (
            f"respawn (delay {self.delay:g} s doubling to {max(self.delay, self.delay_max):g} s, "
            f"at most {self.burst} starts in {self.interval:g} s, retries {retries})"
        )


@dataclass(frozen=True)
class ProcessSpec:
    """One child process: a single node, or a container of nodes sharing the in-process transport."""

    label: str
    kind: Literal["node", "container"]
    nodes: tuple[NodeSpec, ...]
    env: Mapping[str, str] = field(default_factory=dict)
    output: Output = "screen"
    respawn: Respawn | None = None  # None: not started again when it exits
    required: bool = False
    sigterm_timeout: float | None = None
    location: Location | None = None

    def argv(self, spec_file: Path | None = None, python: str = sys.executable) -> list[str]:
        """The command line; a container needs the path its JSON spec was written to."""
        if self.kind == "node":
            return [python, "-m", "physpose", "run", *self.nodes[0].run_arguments()]
        if spec_file is None:
            raise ValueError(f"container {self.label} needs a spec file")
        return [python, "-m", "physpose", "container", "--spec", str(spec_file)]

    def container_spec(self) -> list[dict[str, Any]]:
        return [node.to_dict() for node in self.nodes]


@dataclass(frozen=True)
class LaunchDescription:
    """A resolved launch file: the arguments it declared and the processes to start, in order."""

    file: str
    arguments: tuple[LaunchArgument, ...]
    configurations: Mapping[str, str]
    processes: tuple[ProcessSpec, ...]

    def describe(self, spec_dir: Path | None = None, python: str = sys.executable) -> str:
        """The human-readable graph printed by `physpose launch --print`."""
        lines: list[str] = [f"launch file: {self.file}"]
        if self.configurations:
            lines.append("arguments:")
            lines += [f"  {key} := {value}" for key, value in sorted(self.configurations.items())]
        lines.append(f"processes: {len(self.processes)}")
        for proc in self.processes:
            policy = _policy(proc)
            lines.append(f"- {proc.kind} {proc.label}  ({proc.location}){policy}")
            spec_file = (spec_dir / f"{proc.label}.json") if spec_dir is not None else Path(f"<{proc.label}.json>")
            lines.append("    cmd: " + " ".join(shlex.quote(a) for a in proc.argv(spec_file, python)))
            for key, value in sorted(proc.env.items()):
                lines.append(f"    env: {key}={value}")
            for node in proc.nodes:
                lines += _describe_node(node, "    ")
        return "\n".join(lines)


def _policy(proc: ProcessSpec) -> str:
    parts: list[str] = [f"output={proc.output}"]
    if proc.respawn is not None:
        parts.append(proc.respawn.describe())
    if proc.required:
        parts.append("required")
    if proc.sigterm_timeout is not None:
        parts.append(f"sigterm_timeout={proc.sigterm_timeout:g} s")
    return "  " + ", ".join(parts)


def _describe_node(node: NodeSpec, indent: str) -> list[str]:
    lines = [f"{indent}node {node.fully_qualified_name}  ({node.pkg}/{node.exec})"]
    for key, value in node.parameters.items():
        lines.append(f"{indent}  param {key} = {format_param_value(value)}")
    lines += [f"{indent}  params file {path}" for path in node.params_files]
    lines += [f"{indent}  remap {rule}" for rule in node.remappings]
    return lines
