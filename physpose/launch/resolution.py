"""What resolving a launch file shares: where it stands (`Scope`), what it found (`LaunchContext`),
and the readers every action uses to take a key's value and report what is wrong with it.

A reader never raises for a bad input: it records a `Diagnostic` (file, line, key) and returns the
default, so one run reports every problem. Only the limits (`LimitReached`) stop resolution at once.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from physpose.launch.errors import Diagnostic, LaunchError
from physpose.launch.model import LaunchArgument, Location, ProcessSpec
from physpose.launch.schema import (
    MAX_ACTIONS,
    MAX_NESTING,
    REQUIRED,
    SCHEMAS,
    UNSUPPORTED,
    scalar_text,
    show,
    to_bool,
    to_seconds,
    to_string,
)
from physpose.launch.substitutions import (
    SubstitutionContext,
    SubstitutionError,
    UndefinedVariable,
    has_substitutions,
    substitute,
)
from physpose.launch.yaml_loader import MarkedList, MarkedMap
from physpose.names import InvalidNameError, validate_namespace

__all__ = [
    "FileRecord",
    "LaunchContext",
    "LimitReached",
    "Scope",
    "boolean",
    "check_keys",
    "conditioned",
    "items",
    "join_namespace",
    "scalar",
    "seconds",
    "string",
    "text",
    "value",
]

T = TypeVar("T")


@dataclass
class Scope:
    """Where resolution stands: the file, the launch configurations, the pushed ROS namespace."""

    file: Path
    display: str
    configurations: dict[str, str]
    namespace: str = "/"
    active: bool = True
    chain: tuple[Path, ...] = ()
    depth: int = 0  # groups and includes this scope is inside

    def copy(self, **changes: Any) -> Scope:
        fields = {"configurations": dict(self.configurations), **changes}
        return dataclasses.replace(self, **fields)


@dataclass
class FileRecord:
    """What one launch file declared (its `arg` names), for the `include` that read it."""

    declared: list[str] = field(default_factory=list)


class LimitReached(LaunchError):
    """Resolution stops at once: the launch is too large or too deeply nested to go on reading (caught by the
    parser, which reports the diagnostic with the others)."""

    def __init__(self, diagnostic: Diagnostic) -> None:
        super().__init__(str(diagnostic))
        self.diagnostic = diagnostic


@dataclass
class LaunchContext:
    """The state one resolution shares across files and scopes: its options and what it found so far."""

    environ: Mapping[str, str]
    check_nodes: bool
    max_processes: int
    allow_loader_env: bool
    actions_read: int = 0
    diagnostics: list[Diagnostic] = field(default_factory=list)
    processes: list[ProcessSpec] = field(default_factory=list)
    arguments: list[LaunchArgument] = field(default_factory=list)
    declared: set[str] = field(default_factory=set)
    node_names: dict[str, Location] = field(default_factory=dict)
    missing: set[str] = field(default_factory=set)  # arguments reported missing: their $(var ...) are not again
    suppressed: int = 0

    @property
    def problems(self) -> int:
        """Problems so far, reported or not: an action compares it before and after reading its keys."""
        return len(self.diagnostics) + self.suppressed

    def error(self, scope: Scope, line: int | None, key: str | None, message: str) -> None:
        self.diagnostics.append(Diagnostic(message, scope.display, line, key))

    def location(self, scope: Scope, line: int) -> Location:
        return Location(scope.display, line)

    def count_read(self, scope: Scope, line: int, where: str, n: int = 1) -> None:
        """Counts actions, parameters and parameter list items read; stops beyond MAX_ACTIONS in all."""
        self.actions_read += n
        if self.actions_read > MAX_ACTIONS:
            message = (
                f"more than {MAX_ACTIONS} actions and parameters to read (the limit; YAML aliases and "
                "includes repeat what they refer to)"
            )
            raise LimitReached(Diagnostic(message, scope.display, line, where))

    def nested(self, scope: Scope, line: int, key: str) -> None:
        """Called entering a group or include; stops resolution beyond MAX_NESTING levels."""
        if scope.depth >= MAX_NESTING:
            message = f"groups and includes nested more than {MAX_NESTING} levels deep (the limit)"
            raise LimitReached(Diagnostic(message, scope.display, line, key))

    def add_process(self, scope: Scope, proc: ProcessSpec, line: int, key: str) -> None:
        if len(self.processes) >= self.max_processes:
            message = (
                f"the launch would start more than {self.max_processes} processes (the limit; "
                "includes and groups multiply them; `physpose launch --max-processes N` raises it)"
            )
            raise LimitReached(Diagnostic(message, scope.display, line, key))
        self.processes.append(proc)


# -- readers -----------------------------------------------------------------------------------------


def check_keys(ctx: LaunchContext, scope: Scope, m: MarkedMap, schema: str, path: str) -> bool:
    """Reports unknown and missing keys; False when a required key is missing."""
    allowed = SCHEMAS[schema]
    for key in m:
        if key in allowed:
            continue
        if key in UNSUPPORTED:
            message = f"unknown key: {UNSUPPORTED[key]}"
        else:
            hint = difflib.get_close_matches(key, allowed, n=1)
            message = f"unknown key; did you mean {hint[0]!r}?" if hint else "unknown key"
            message += f" (allowed: {', '.join(allowed)})"
        ctx.error(scope, m.key_lines[key], f"{path}.{key}", message)
    ok = True
    for key in REQUIRED.get(schema, ()):
        if key not in m:
            ctx.error(scope, m.line, f"{path}.{key}", f"missing key {key!r}")
            ok = False
    return ok


def text(ctx: LaunchContext, scope: Scope, raw: str, line: int, key: str) -> str | None:
    """Evaluates substitutions; None when skipped (inactive) or failed (error recorded)."""
    if not has_substitutions(raw):
        return raw
    if not scope.active:
        return None
    context = SubstitutionContext(scope.configurations, scope.file, ctx.environ)
    try:
        return substitute(raw, context)
    except UndefinedVariable as err:
        if err.name in ctx.missing:
            ctx.suppressed += 1  # follows from a missing argument, which is reported already
        else:
            ctx.error(scope, line, key, str(err))
        return None
    except SubstitutionError as err:
        ctx.error(scope, line, key, str(err))
        return None


def value(
    ctx: LaunchContext,
    scope: Scope,
    m: MarkedMap,
    key: str,
    path: str,
    kind: str,
    convert: Callable[[Any], T],
    default: T,
) -> T:
    """Reads `m[key]` as `kind`; strings are substituted first, then converted."""
    if key not in m:
        return default
    raw = m[key]
    line = m.value_lines[key]
    where = f"{path}.{key}"
    if isinstance(raw, str):
        raw = text(ctx, scope, raw, line, where)
        if raw is None:
            return default
    try:
        return convert(raw)
    except (TypeError, ValueError):
        ctx.error(scope, line, where, f"wrong type: expected {kind}, got {show(m[key])}")
        return default


def string(ctx: LaunchContext, scope: Scope, m: MarkedMap, key: str, path: str, default: str = "") -> str:
    return value(ctx, scope, m, key, path, "a string", to_string, default)


def scalar(ctx: LaunchContext, scope: Scope, m: MarkedMap, key: str, path: str, default: str = "") -> str:
    return value(ctx, scope, m, key, path, "a string, number or boolean", scalar_text, default)


def boolean(ctx: LaunchContext, scope: Scope, m: MarkedMap, key: str, path: str, default: bool = False) -> bool:
    return value(ctx, scope, m, key, path, "a boolean (true or false)", to_bool, default)


def seconds(ctx: LaunchContext, scope: Scope, m: MarkedMap, key: str, path: str, default: float) -> float:
    return value(ctx, scope, m, key, path, "a number of seconds >= 0", to_seconds, default)


def items(ctx: LaunchContext, scope: Scope, m: MarkedMap, key: str, path: str) -> list[tuple[int, MarkedMap]]:
    """The mappings of a list-valued key, with their lines; other items are reported."""
    if key not in m:
        return []
    raw = m[key]
    if not isinstance(raw, MarkedList):
        ctx.error(scope, m.value_lines[key], f"{path}.{key}", f"wrong type: expected a list, got {show(raw)}")
        return []
    out: list[tuple[int, MarkedMap]] = []
    for index, (item, line) in enumerate(zip(raw, raw.item_lines, strict=True)):
        if isinstance(item, MarkedMap):
            out.append((index, item))
        else:
            ctx.error(scope, line, f"{path}.{key}[{index}]", f"wrong type: expected a mapping, got {show(item)}")
    return out


def _condition(ctx: LaunchContext, scope: Scope, m: MarkedMap, path: str) -> bool:
    """Evaluates `if`/`unless`: whether the action takes part."""
    if "if" in m and "unless" in m:
        ctx.error(scope, m.key_lines["unless"], f"{path}.unless", "'if' and 'unless' cannot both be given")
        return False
    if "if" in m:
        return boolean(ctx, scope, m, "if", path, True)
    if "unless" in m:
        return not boolean(ctx, scope, m, "unless", path, False)
    return True


def conditioned(ctx: LaunchContext, scope: Scope, m: MarkedMap, path: str) -> Scope:
    """The scope an action with `if`/`unless` runs in: `scope`, or a switched-off copy of it when the
    condition is false or `scope` is off (the condition is read either way, so its errors are reported)."""
    active = _condition(ctx, scope, m, path) and scope.active
    return scope if active else scope.copy(active=False)


def join_namespace(ctx: LaunchContext, scope: Scope, base: str, namespace: str, m: MarkedMap, key: str) -> str:
    """A relative namespace goes under the pushed one; an absolute one replaces it (ROS 2)."""
    joined = namespace if namespace.startswith("/") else f"{base.rstrip('/')}/{namespace}"
    try:
        return validate_namespace(joined.rstrip("/") or "/")
    except InvalidNameError as err:
        ctx.error(scope, m.value_lines.get("namespace", m.line), key, str(err))
        return base
