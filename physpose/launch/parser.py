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
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml

from physpose.launch.environment import loader_variable_reason
from physpose.launch.errors import Diagnostic, LaunchError
from physpose.launch.model import (
    LaunchArgument,
    LaunchDescription,
    Location,
    NodeSpec,
    Output,
    ParamValue,
    ProcessSpec,
    Respawn,
)
from physpose.launch.node_index import parameter_problems, params_file_values, unknown_node_message
from physpose.launch.substitutions import (
    SubstitutionContext,
    SubstitutionError,
    UndefinedVariable,
    has_substitutions,
    substitute,
)
from physpose.launch.yaml_loader import MarkedList, MarkedMap, load_yaml_file
from physpose.names import InvalidNameError, parse_remapping, validate_namespace, validate_node_name
from physpose.node import ParameterError

__all__ = [
    "DEFAULT_MAX_PROCESSES",
    "MAX_ACTIONS",
    "MAX_NESTING",
    "declared_arguments",
    "parse_cli_arguments",
    "parse_launch_file",
]

DEFAULT_MAX_PROCESSES = 64  # processes one launch may start (`physpose launch --max-processes N`)
MAX_NESTING = 64  # groups and includes nested in each other, counted together across files
MAX_ACTIONS = 10_000  # actions, parameters and parameter list items read in all, switched off or not

T = TypeVar("T")

_ARG_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")
_PARAM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
_OUTPUTS: tuple[Output, ...] = ("screen", "log", "both")

_CONDITION_KEYS = ("if", "unless")
_PROCESS_KEYS = (
    "env",
    "output",
    "respawn",
    "respawn_delay",
    "respawn_delay_max",
    "respawn_burst",
    "respawn_interval",
    "respawn_max_retries",
    "required",
    "on_exit",
    "sigterm_timeout",
    *_CONDITION_KEYS,
)
_NODE_KEYS = ("pkg", "exec", "name", "namespace", "param", "remap")
_SCHEMAS: dict[str, tuple[str, ...]] = {
    "arg": ("name", "default", "description"),
    "let": ("name", "value"),
    "push_ros_namespace": ("namespace",),
    "group": ("children", "namespace", "scoped", "forwarding", "keep", *_CONDITION_KEYS),
    "include": ("file", "arg", *_CONDITION_KEYS),
    "node": (*_NODE_KEYS, *_PROCESS_KEYS),
    "container": ("name", "composable_node", *_PROCESS_KEYS),
    "composable_node": (*_NODE_KEYS, *_CONDITION_KEYS),
    "param": ("name", "value", "param", "from"),
    "remap": ("from", "to"),
    "env": ("name", "value"),
    "include.arg": ("name", "value"),
    "group.keep": ("name", "value"),
}
_REQUIRED: dict[str, tuple[str, ...]] = {
    "arg": ("name",),
    "let": ("name", "value"),
    "push_ros_namespace": ("namespace",),
    "group": ("children",),
    "include": ("file",),
    "node": ("exec",),
    "container": ("name", "composable_node"),
    "composable_node": ("exec",),
    "remap": ("from", "to"),
    "env": ("name", "value"),
    "include.arg": ("name", "value"),
    "group.keep": ("name", "value"),
}
_ACTIONS = ("arg", "let", "node", "container", "group", "include", "push_ros_namespace")
_ALIASES = {"push-ros-namespace": "push_ros_namespace"}
# ROS 2 keys physpose does not take, with the reason, so the error says more than "unknown key".
_UNSUPPORTED = {
    "args": "command-line arguments are not passed to nodes; use param and remap",
    "ros_args": "use param and remap",
    "launch-prefix": "a launch file is data; it cannot wrap a node in another program",
    "exec_name": "the process is named after the node",
    "plugin": "composable nodes are named by exec, like nodes",
    "executable": "a launch file starts registered nodes only (node/container)",
    "node_container": "physpose composes nodes with `container` (composable_node: [...])",
    "load_composable_node": "list the nodes under the container's composable_node",
    "set_env": "set a process's environment with its env list",
}


@dataclass
class _Scope:
    """Where resolution stands: the file, the launch configurations, the pushed ROS namespace."""

    file: Path
    display: str
    configurations: dict[str, str]
    namespace: str = "/"
    active: bool = True
    chain: tuple[Path, ...] = ()
    depth: int = 0  # groups and includes this scope is inside
    def copy(self, **changes: Any) -> _Scope:
        fields = {"configurations": dict(self.configurations), **changes}
        return dataclasses.replace(self, **fields)


@dataclass
class _FileRecord:
    declared: list[str] = field(default_factory=list)


class _LimitReached(Exception):
    """Resolution stops at once: the launch is too large or too deeply nested to go on reading."""

    def __init__(self, diagnostic: Diagnostic) -> None:
        super().__init__(str(diagnostic))
        self.diagnostic = diagnostic


class _Resolver:
    def __init__(
        self,
        environ: Mapping[str, str],
        check_nodes: bool,
        *,
        max_processes: int = DEFAULT_MAX_PROCESSES,
        allow_loader_env: bool = False,
    ) -> None:
        self.environ = environ
        self.check_nodes = check_nodes
        self.max_processes = max_processes
        self.allow_loader_env = allow_loader_env
        self.actions_read = 0
        self.diagnostics: list[Diagnostic] = []
        self.processes: list[ProcessSpec] = []
        self.arguments: list[LaunchArgument] = []
        self.declared: set[str] = set()
        self.node_names: dict[str, Location] = {}
        self.missing: set[str] = set()  # arguments reported missing: their $(var ...) are not reported again
        self.suppressed = 0

    @property
    def problems(self) -> int:
        """Problems so far, reported or not: an action compares it before and after reading its keys."""
        return len(self.diagnostics) + self.suppressed

    # -- diagnostics and values --------------------------------------------------------------------

    def error(self, scope: _Scope, line: int | None, key: str | None, message: str) -> None:
        self.diagnostics.append(Diagnostic(message, scope.display, line, key))

    def location(self, scope: _Scope, line: int) -> Location:
        return Location(scope.display, line)

    def count_read(self, scope: _Scope, line: int, where: str, n: int = 1) -> None:
        """Counts actions, parameters and parameter list items read; stops beyond MAX_ACTIONS in all."""
        self.actions_read += n
        if self.actions_read > MAX_ACTIONS:
            message = (
                f"more than {MAX_ACTIONS} actions and parameters to read (the limit; YAML aliases and "
                "includes repeat what they refer to)"
            )
            raise _LimitReached(Diagnostic(message, scope.display, line, where))

    def nested(self, scope: _Scope, line: int, key: str) -> None:
        """Called entering a group or include; stops resolution beyond MAX_NESTING levels."""
        if scope.depth >= MAX_NESTING:
            message = f"groups and includes nested more than {MAX_NESTING} levels deep (the limit)"
            raise _LimitReached(Diagnostic(message, scope.display, line, key))

    def add_process(self, scope: _Scope, proc: ProcessSpec, line: int, key: str) -> None:
        if len(self.processes) >= self.max_processes:
            message = (
                f"the launch would start more than {self.max_processes} processes (the limit; "
                "includes and groups multiply them; `physpose launch --max-processes N` raises it)"
            )
            raise _LimitReached(Diagnostic(message, scope.display, line, key))
        self.processes.append(proc)

    def check_keys(self, scope: _Scope, m: MarkedMap, schema: str, path: str) -> bool:
        """Reports unknown and missing keys; False when a required key is missing."""
        allowed = _SCHEMAS[schema]
        for key in m:
            if key in allowed:
                continue
            if key in _UNSUPPORTED:
                message = f"unknown key: {_UNSUPPORTED[key]}"
            else:
                hint = difflib.get_close_matches(key, allowed, n=1)
                message = f"unknown key; did you mean {hint[0]!r}?" if hint else "unknown key"
                message += f" (allowed: {', '.join(allowed)})"
            self.error(scope, m.key_lines[key], f"{path}.{key}", message)
        ok = True
        for key in _REQUIRED.get(schema, ()):
            if key not in m:
                self.error(scope, m.line, f"{path}.{key}", f"missing key {key!r}")
                ok = False
        return ok

    def text(self, scope: _Scope, raw: str, line: int, key: str) -> str | None:
        """Evaluates substitutions; None when skipped (inactive) or failed (error recorded)."""
        if not has_substitutions(raw):
            return raw
        if not scope.active:
            return None
        context = SubstitutionContext(scope.configurations, scope.file, self.environ)
        try:
            return substitute(raw, context)
        except UndefinedVariable as err:
            if err.name in self.missing:
                self.suppressed += 1  # follows from a missing argument, which is reported already
            else:
                self.error(scope, line, key, str(err))
            return None
        except SubstitutionError as err:
            self.error(scope, line, key, str(err))
            return None

    def value(
        self,
        scope: _Scope,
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
            raw = self.text(scope, raw, line, where)
            if raw is None:
                return default
        try:
            return convert(raw)
        except (TypeError, ValueError):
            self.error(scope, line, where, f"wrong type: expected {kind}, got {_show(m[key])}")
            return default

    def string(self, scope: _Scope, m: MarkedMap, key: str, path: str, default: str = "") -> str:
        return self.value(scope, m, key, path, "a string", _to_string, default)

    def scalar(self, scope: _Scope, m: MarkedMap, key: str, path: str, default: str = "") -> str:
        return self.value(scope, m, key, path, "a string, number or boolean", _scalar_text, default)

    def boolean(self, scope: _Scope, m: MarkedMap, key: str, path: str, default: bool = False) -> bool:
        return self.value(scope, m, key, path, "a boolean (true or false)", _to_bool, default)

    def seconds(self, scope: _Scope, m: MarkedMap, key: str, path: str, default: float) -> float:
        return self.value(scope, m, key, path, "a number of seconds >= 0", _to_seconds, default)

    def items(self, scope: _Scope, m: MarkedMap, key: str, path: str) -> list[tuple[int, MarkedMap]]:
        """The mappings of a list-valued key, with their lines; other items are reported."""
        if key not in m:
            return []
        raw = m[key]
        if not isinstance(raw, MarkedList):
            self.error(
                scope, m.value_lines[key], f"{path}.{key}", f"wrong type: expected a list, got {_show(raw)}"
            )
            return []
        out: list[tuple[int, MarkedMap]] = []
        for index, (item, line) in enumerate(zip(raw, raw.item_lines, strict=True)):
            if isinstance(item, MarkedMap):
                out.append((index, item))
            else:
                self.error(
                    scope,
                    line,
                    f"{path}.{key}[{index}]",
                    f"wrong type: expected a mapping, got {_show(item)}",
                )
        return out

    def condition(self, scope: _Scope, m: MarkedMap, path: str) -> bool:
        """Evaluates `if`/`unless`: whether the action takes part."""
        if "if" in m and "unless" in m:
            self.error(
                scope, m.key_lines["unless"], f"{path}.unless", "'if' and 'unless' cannot both be given"
            )
            return False
        if "if" in m:
            return self.boolean(scope, m, "if", path, True)
        if "unless" in m:
            return not self.boolean(scope, m, "unless", path, False)
        return True

    # -- files and action lists --------------------------------------------------------------------

    def run_file(self, scope: _Scope) -> _FileRecord:
        record = _FileRecord()
        try:
            root = load_yaml_file(scope.file, scope.display)
        except LaunchError as err:
            self.diagnostics.extend(err.diagnostics)
            return record
        if not isinstance(root, MarkedMap) or "launch" not in root:
            line = root.line if isinstance(root, MarkedMap | MarkedList) else 1
            self.error(scope, line, "launch", "a launch file is a mapping with a top-level 'launch:' list")
            return record
        for key in root:
            if key != "launch":
                self.error(
                    scope, root.key_lines[key], key, "unknown top-level key (only 'launch' is allowed)"
                )
        actions = root["launch"]
        if actions is None:
            return record
        if not isinstance(actions, MarkedList):
            self.error(
                scope,
                root.value_lines["launch"],
                "launch",
                f"wrong type: expected a list of actions, got {_show(actions)}",
            )
            return record
        self.actions(scope, actions, "launch", record)
        return record

    def actions(self, scope: _Scope, actions: MarkedList, path: str, record: _FileRecord) -> None:
        for index, (item, line) in enumerate(zip(actions, actions.item_lines, strict=True)):
            where = f"{path}[{index}]"
            self.count_read(scope, line, where)
            if not isinstance(item, MarkedMap) or len(item) != 1:
                got = _show(item)
                if isinstance(item, MarkedMap) and item:
                    got = f"keys {', '.join(item)}"
                    first = next(iter(item))
                    if first in _ACTIONS and item[first] is None:
                        got += f" (indent the keys under '{first}:')"
                self.error(
                    scope,
                    line,
                    where,
                    f"an action is a mapping with one key ({', '.join(_ACTIONS)}), got {got}",
                )
                continue
            (name,) = item.keys()
            kind = _ALIASES.get(name, name)
            if kind not in _ACTIONS:
                reason = _UNSUPPORTED.get(name)
                hint = difflib.get_close_matches(name, _ACTIONS, n=1)
                message = f"unknown action: {reason}" if reason else "unknown action"
                if not reason and hint:
                    message += f"; did you mean {hint[0]!r}?"
                self.error(scope, item.key_lines[name], name, message + f" (actions: {', '.join(_ACTIONS)})")
                continue
            body = item[name]
            body_line = item.value_lines[name]
            self.action(scope, kind, body, body_line, record)

    def action(self, scope: _Scope, kind: str, body: Any, line: int, record: _FileRecord) -> None:
        if kind in ("group", "include"):
            self.nested(scope, line, kind)
        if kind == "group" and isinstance(body, MarkedList):
            self.group_children(
                scope, body, scoped=True, forwarding=True, keep={}, namespace=None, record=record
            )
            return
        if kind == "include" and isinstance(body, str):
            wrapped = MarkedMap(line)
            wrapped["file"] = body
            wrapped.key_lines["file"] = wrapped.value_lines["file"] = line
            body = wrapped
        if not isinstance(body, MarkedMap):
            self.error(scope, line, kind, f"wrong type: expected a mapping of {kind} keys, got {_show(body)}")
            return
        handler: dict[str, Callable[[_Scope, MarkedMap, _FileRecord], None]] = {
            "arg": self.arg,
            "let": self.let,
            "push_ros_namespace": self.push_namespace,
            "group": self.group,
            "include": self.include,
            "node": self.node,
            "container": self.container,
        }
        handler[kind](scope, body, record)

    # -- actions -----------------------------------------------------------------------------------

    def arg(self, scope: _Scope, m: MarkedMap, record: _FileRecord) -> None:
        if not self.check_keys(scope, m, "arg", "arg"):
            return
        before = self.problems
        name = self.string(scope, m, "name", "arg")
        if name and not _ARG_NAME.fullmatch(name):
            self.error(scope, m.value_lines["name"], "arg.name", f"invalid argument name {name!r}")
        default = self.scalar(scope, m, "default", "arg") if "default" in m else None
        description = self.string(scope, m, "description", "arg")
        if name:
            self.declared.add(name)  # also when switched off, so giving it is not "unknown"
        if not scope.active or self.problems > before:
            return
        if name in record.declared:
            self.error(
                scope, m.value_lines["name"], "arg.name", f"argument {name!r} is declared twice in this file"
            )
            return
        record.declared.append(name)
        self.arguments.append(LaunchArgument(name, default, description, self.location(scope, m.line)))
        if name in scope.configurations:
            return
        if default is None:
            self.missing.add(name)
            self.error(
                scope,
                m.value_lines["name"],
                "arg.name",
                f"missing argument {name!r}: it has no default; pass {name}:=VALUE",
            )
            return
        scope.configurations[name] = default

    def let(self, scope: _Scope, m: MarkedMap, record: _FileRecord) -> None:
        if not self.check_keys(scope, m, "let", "let"):
            return
        before = self.problems
        name = self.string(scope, m, "name", "let")
        value = self.scalar(scope, m, "value", "let")
        if scope.active and self.problems == before:
            scope.configurations[name] = value

    def push_namespace(self, scope: _Scope, m: MarkedMap, record: _FileRecord) -> None:
        if not self.check_keys(scope, m, "push_ros_namespace", "push_ros_namespace"):
            return
        before = self.problems
        namespace = self.string(scope, m, "namespace", "push_ros_namespace")
        if scope.active and self.problems == before:
            scope.namespace = self.join_namespace(
                scope, scope.namespace, namespace, m, "push_ros_namespace.namespace"
            )

    def join_namespace(self, scope: _Scope, base: str, namespace: str, m: MarkedMap, key: str) -> str:
        """A relative namespace goes under the pushed one; an absolute one replaces it (ROS 2)."""
        joined = namespace if namespace.startswith("/") else f"{base.rstrip('/')}/{namespace}"
        try:
            return validate_namespace(joined.rstrip("/") or "/")
        except InvalidNameError as err:
            self.error(scope, m.value_lines.get("namespace", m.line), key, str(err))
            return base

    def group(self, scope: _Scope, m: MarkedMap, record: _FileRecord) -> None:
        if not self.check_keys(scope, m, "group", "group"):
            return
        active = self.condition(scope, m, "group") and scope.active
        inner = scope.copy(active=False) if not active else scope
        scoped = self.boolean(inner, m, "scoped", "group", True)
        forwarding = self.boolean(inner, m, "forwarding", "group", True)
        keep: dict[str, str] = {}
        for index, item in self.items(inner, m, "keep", "group"):
            where = f"group.keep[{index}]"
            if self.check_keys(inner, item, "group.keep", where):
                keep[self.string(inner, item, "name", where)] = self.scalar(inner, item, "value", where)
        if (keep or not forwarding) and not scoped:
            self.error(scope, m.line, "group.forwarding", "forwarding and keep need a scoped group")
        namespace = self.string(inner, m, "namespace", "group") if "namespace" in m else None
        children = m["children"]
        if not isinstance(children, MarkedList):
            self.error(
                scope,
                m.value_lines["children"],
                "group.children",
                f"wrong type: expected a list of actions, got {_show(children)}",
            )
            return
        self.group_children(
            inner,
            children,
            scoped=scoped,
            forwarding=forwarding,
            keep=keep,
            namespace=namespace,
            record=record,
            m=m,
        )

    def group_children(
        self,
        scope: _Scope,
        children: MarkedList,
        *,
        scoped: bool,
        forwarding: bool,
        keep: dict[str, str],
        namespace: str | None,
        record: _FileRecord,
        m: MarkedMap | None = None,
    ) -> None:
        """Scoped groups (the default) keep their lets and pushed namespaces to themselves."""
        inner = scope
        if scoped or not scope.active:
            inner = scope.copy()
            if not forwarding:
                inner.configurations = dict(keep)
            else:
                inner.configurations.update(keep)
        outer_depth = scope.depth
        inner.depth = outer_depth + 1  # an unscoped group shares its scope: restored below
        if namespace is not None and inner.active and m is not None:
            inner.namespace = self.join_namespace(inner, inner.namespace, namespace, m, "group.namespace")
        try:
            self.actions(inner, children, "group.children", record)
        finally:
            if inner is scope:
                scope.depth = outer_depth

    def include(self, scope: _Scope, m: MarkedMap, record: _FileRecord) -> None:
        if not self.check_keys(scope, m, "include", "include"):
            return
        active = self.condition(scope, m, "include") and scope.active
        inner = scope if active else scope.copy(active=False)
        before = self.problems
        raw_file = self.string(inner, m, "file", "include")
        given: dict[str, tuple[str, int]] = {}
        for index, item in self.items(inner, m, "arg", "include"):
            where = f"include.arg[{index}]"
            if self.check_keys(inner, item, "include.arg", where):
                name = self.string(inner, item, "name", where)
                given[name] = (self.scalar(inner, item, "value", where), item.value_lines["name"])
        if not inner.active or self.problems > before:
            return
        line = m.value_lines["file"]
        if not raw_file.endswith((".yaml", ".yml")):
            self.error(
                scope,
                line,
                "include.file",
                f"only YAML launch files can be included (a launch file is data): {raw_file}",
            )
            return
        path = Path(raw_file)
        if not path.is_absolute():
            path = scope.file.parent / path  # relative to the including file, so launch folders can move
        resolved = path.resolve()
        if not resolved.is_file():
            self.error(scope, line, "include.file", f"no such launch file: {path}")
            return
        if resolved in scope.chain or resolved == scope.file.resolve():
            self.error(scope, line, "include.file", f"include cycle: {path} is already being included")
            return
        configurations = dict(scope.configurations)
        configurations.update({name: value for name, (value, _) in given.items()})
        included_scope = _Scope(
            file=path,
            display=str(path),
            configurations=configurations,
            namespace=scope.namespace,
            chain=(*scope.chain, scope.file.resolve()),
            depth=scope.depth + 1,
        )
        included = self.run_file(included_scope)
        for name, (_, arg_line) in given.items():
            if name not in included.declared:
                declared = ", ".join(included.declared) or "none"
                self.error(
                    scope,
                    arg_line,
                    "include.arg.name",
                    f"{path.name} declares no argument {name!r} (it declares: {declared})",
                )

    # -- processes ---------------------------------------------------------------------------------

    def process_options(self, scope: _Scope, m: MarkedMap, path: str) -> dict[str, Any]:
        """The keys shared by nodes and containers: environment, output, respawn, required, timeout."""
        env: dict[str, str] = {}
        for index, item in self.items(scope, m, "env", path):
            where = f"{path}.env[{index}]"
            if not self.check_keys(scope, item, "env", where):
                continue
            before = self.problems
            name = self.string(scope, item, "name", where)
            value = self.scalar(scope, item, "value", where)
            if self.problems > before or (not name and not scope.active):
                continue
            line = item.value_lines["name"]
            if not name or "=" in name or "\0" in name:
                self.error(scope, line, f"{where}.name", f"invalid environment variable name {name!r}")
                continue
            reason = loader_variable_reason(name)
            if reason is not None and not self.allow_loader_env:
                self.error(
                    scope,
                    line,
                    f"{where}.name",
                    f"a launch file cannot set {name}: {reason} (`physpose launch --allow-loader-env` "
                    "allows it)",
                )
                continue
            env[name] = value
        output = self.string(scope, m, "output", path, "screen")
        if output not in _OUTPUTS:
            self.error(
                scope,
                m.value_lines["output"],
                f"{path}.output",
                f"wrong value {output!r}: expected one of {', '.join(_OUTPUTS)}",
            )
        required = self.boolean(scope, m, "required", path, False)
        if "on_exit" in m:
            on_exit = self.string(scope, m, "on_exit", path, "shutdown")
            if on_exit != "shutdown":
                self.error(
                    scope,
                    m.value_lines["on_exit"],
                    f"{path}.on_exit",
                    f"wrong value {on_exit!r}: only 'shutdown' is supported",
                )
            required = True
        respawn = self.boolean(scope, m, "respawn", path, False)
        policy = self.respawn_policy(scope, m, path)
        if respawn and required:
            self.error(
                scope,
                m.key_lines.get("required", m.line),
                f"{path}.required",
                "a process cannot both respawn and be required",
            )
        timeout = self.seconds(scope, m, "sigterm_timeout", path, -1.0)
        return {
            "env": env,
            "output": output,
            "respawn": policy if respawn else None,
            "required": required,
            "sigterm_timeout": None if timeout < 0 else timeout,
        }

    def respawn_policy(self, scope: _Scope, m: MarkedMap, path: str) -> Respawn:
        """The respawn_* keys (read, and checked, also when respawn is off); defaults from `Respawn`."""
        default = Respawn()
        return Respawn(
            delay=self.seconds(scope, m, "respawn_delay", path, default.delay),
            delay_max=self.seconds(scope, m, "respawn_delay_max", path, default.delay_max),
            burst=self.value(scope, m, "respawn_burst", path, "an integer >= 1", _to_count, default.burst),
            interval=self.seconds(scope, m, "respawn_interval", path, default.interval),
            max_retries=self.value(
                scope,
                m,
                "respawn_max_retries",
                path,
                "an integer >= -1 (-1: no limit)",
                _to_retries,
                default.max_retries,
            ),
        )

    def node_spec(self, scope: _Scope, m: MarkedMap, path: str) -> NodeSpec | None:
        """Reads the keys of node and composable_node; None when switched off or in error."""
        before = self.problems
        pkg = self.string(scope, m, "pkg", path, "physpose")
        executable = self.string(scope, m, "exec", path)
        name = self.string(scope, m, "name", path) if "name" in m else None
        namespace = self.string(scope, m, "namespace", path) if "namespace" in m else None
        where: dict[tuple[str, str], tuple[int, str]] = {}
        parameters, files = self.parameters(scope, m, path, where)
        remappings = self.remappings(scope, m, path)
        if not scope.active or self.problems > before:
            return None
        if self.check_nodes:
            problem = unknown_node_message(pkg, executable)
            if problem is not None:
                key = "pkg" if problem.startswith("unknown package") and "pkg" in m else "exec"
                self.error(scope, m.value_lines[key], f"{path}.{key}", problem)
                return None
            for param_name, part, message in parameter_problems(pkg, executable, parameters):
                line, key = m.value_lines["exec"], f"{path}.exec"
                if param_name is not None and (param_name, part) in where:
                    line, key = where[(param_name, part)]
                self.error(scope, line, key, message)
        if name is not None:
            try:
                validate_node_name(name)
            except InvalidNameError as err:
                self.error(scope, m.value_lines["name"], f"{path}.name", str(err))
                return None
        resolved_ns = scope.namespace
        if namespace is not None:
            resolved_ns = self.join_namespace(scope, scope.namespace, namespace, m, f"{path}.namespace")
        if self.check_nodes and self.problems == before:
            for file in files:
                given = where[(file, "from")]
                self.params_file_problems(scope, pkg, executable, name, resolved_ns, file, given)
        if self.problems > before:
            return None
        spec = NodeSpec(
            pkg=pkg,
            exec=executable,
            name=name,
            namespace=resolved_ns,
            parameters=parameters,
            remappings=tuple(remappings),
            params_files=tuple(files),
            location=str(self.location(scope, m.line)),
        )
        if name is not None:
            fqn = spec.fully_qualified_name
            if fqn in self.node_names:
                self.error(
                    scope,
                    m.value_lines["name"],
                    f"{path}.name",
                    f"node {fqn} is already launched at {self.node_names[fqn]}",
                )
                return None
            self.node_names[fqn] = self.location(scope, m.line)
        return spec

    def node(self, scope: _Scope, m: MarkedMap, record: _FileRecord) -> None:
        if not self.check_keys(scope, m, "node", "node"):
            return
        before = self.problems
        active = self.condition(scope, m, "node") and scope.active
        inner = scope if active else scope.copy(active=False)
        options = self.process_options(inner, m, "node")
        spec = self.node_spec(inner, m, "node")
        if spec is None or self.problems > before:
            return
        label = spec.name if spec.name is not None else spec.exec
        proc = ProcessSpec(
            label=label, kind="node", nodes=(spec,), location=self.location(scope, m.line), **options
        )
        self.add_process(scope, proc, m.line, "node")

    def container(self, scope: _Scope, m: MarkedMap, record: _FileRecord) -> None:
        if not self.check_keys(scope, m, "container", "container"):
            return
        before = self.problems
        active = self.condition(scope, m, "container") and scope.active
        inner = scope if active else scope.copy(active=False)
        options = self.process_options(inner, m, "container")
        name = self.string(inner, m, "name", "container")
        if inner.active and name:
            try:
                validate_node_name(name)
            except InvalidNameError as err:
                self.error(scope, m.value_lines["name"], "container.name", f"container {err}")
        raw_nodes = m["composable_node"]
        if not isinstance(raw_nodes, MarkedList) or not raw_nodes:
            self.error(
                inner,
                m.value_lines["composable_node"],
                "container.composable_node",
                f"wrong type: expected a non-empty list of nodes, got {_show(raw_nodes)}",
            )
            return
        nodes: list[NodeSpec] = []
        for index, item in self.items(inner, m, "composable_node", "container"):
            where = f"container.composable_node[{index}]"
            if not self.check_keys(inner, item, "composable_node", where):
                continue
            node_active = self.condition(inner, item, where) and inner.active
            spec = self.node_spec(inner if node_active else inner.copy(active=False), item, where)
            if spec is not None:
                nodes.append(spec)
        if not inner.active or self.problems > before or not nodes:
            return  # switched off, in error, or every node switched off by its own condition
        proc = ProcessSpec(
            label=name, kind="container", nodes=tuple(nodes), location=self.location(scope, m.line), **options
        )
        self.add_process(scope, proc, m.line, "container")

    def parameters(
        self,
        scope: _Scope,
        m: MarkedMap,
        path: str,
        where_given: dict[tuple[str, str], tuple[int, str]],
        prefix: str = "",
    ) -> tuple[dict[str, ParamValue], list[str]]:
        """The `param` list: `{name, value}`, nested `{name, param: [...]}` (dotted names), `{from: FILE}`.

        `where_given` receives the line and key of each parameter's name and value, for the node's checks.
        """
        values: dict[str, ParamValue] = {}
        files: list[str] = []
        for index, item in self.items(scope, m, "param", path):
            where = f"{path}.param[{index}]"
            self.count_read(scope, item.line, where)
            if not self.check_keys(scope, item, "param", where):
                continue
            if "from" in item:
                if len(item) != 1:
                    self.error(scope, item.line, where, "a parameter file entry has only the key 'from'")
                    continue
                before = self.problems
                path_text = self.string(scope, item, "from", where)
                if scope.active and self.problems == before:
                    found = self.params_file(scope, path_text, item.value_lines["from"], f"{where}.from")
                    if found is not None:
                        files.append(found)
                        where_given[(found, "from")] = (item.value_lines["from"], f"{where}.from")
                continue
            if "name" not in item:
                self.error(
                    scope, item.line, f"{where}.name", "missing key 'name' (or 'from' for a parameter file)"
                )
                continue
            if ("value" in item) == ("param" in item):
                self.error(
                    scope,
                    item.line,
                    where,
                    "a parameter has exactly one of 'value' or 'param' (nested parameters)",
                )
                continue
            before = self.problems
            name = self.string(scope, item, "name", where)
            full = f"{prefix}{name}"
            if (
                self.problems == before
                and not _PARAM_NAME.fullmatch(full)
                and not (has_substitutions(str(item["name"])) and not scope.active)
            ):
                self.error(
                    scope, item.value_lines["name"], f"{where}.name", f"invalid parameter name {full!r}"
                )
                continue
            if "param" in item:
                nested, nested_files = self.parameters(scope, item, where, where_given, prefix=f"{full}.")
                values.update(nested)
                files.extend(nested_files)
                continue
            value = self.param_value(scope, item["value"], item.value_lines["value"], f"{where}.value")
            if value is not None:
                values[full] = value
                where_given[(full, "name")] = (item.value_lines["name"], f"{where}.name")
                where_given[(full, "value")] = (item.value_lines["value"], f"{where}.value")
        return values, files

    def params_file(self, scope: _Scope, text: str, line: int, key: str) -> str | None:
        """Checks a parameter file exists and is a YAML mapping; its contents are the node's to read."""
        path = Path(text)
        if not path.is_absolute():
            path = scope.file.parent / path
        if not path.is_file():
            self.error(scope, line, key, f"no such parameter file: {path}")
            return None
        try:
            content = load_yaml_file(path)  # bounded nesting, like launch files
        except LaunchError as err:
            self.error(scope, line, key, f"unreadable parameter file: {err}")
            return None
        if not isinstance(content, dict):
            self.error(
                scope, line, key, f"parameter file {path} is not a mapping of node names to ros__parameters"
            )
            return None
        return str(path.resolve())

    def params_file_problems(
        self,
        scope: _Scope,
        pkg: str,
        executable: str,
        name: str | None,
        namespace: str,
        file: str,
        where: tuple[int, str],
    ) -> None:
        """The node's section of a parameter file, checked like its `param` entries."""
        line, key = where
        try:
            values = params_file_values(file, name or executable, namespace)
        except ParameterError as err:
            self.error(scope, line, key, str(err))
            return
        for param_name, _, message in parameter_problems(pkg, executable, values):
            shown = f"{param_name} in {file}" if param_name is not None else file
            self.error(scope, line, key, f"{shown}: {message}")

    def param_value(self, scope: _Scope, raw: Any, line: int, key: str) -> ParamValue | None:
        """A typed parameter value; strings are read as YAML after substitution, like ROS 2 does."""
        if isinstance(raw, MarkedList):
            self.count_read(scope, line, key, len(raw))
            items: list[Any] = []
            for item in raw:
                if isinstance(item, str):
                    item = self.text(scope, item, line, key)
                    if item is None:
                        return None
                items.append(item)
            try:
                return _typed_list(items)
            except ValueError as err:
                self.error(scope, line, key, f"wrong type: {err}")
                return None
        if isinstance(raw, bool | int | float):
            return raw
        if isinstance(raw, str):
            text = self.text(scope, raw, line, key)
            return None if text is None else _infer(text)
        kind = "a mapping (nest parameters with 'param:')" if isinstance(raw, MarkedMap) else _show(raw)
        self.error(
            scope,
            line,
            key,
            f"wrong type: a parameter value is a boolean, number, string or list, got {kind}",
        )
        return None

    def remappings(self, scope: _Scope, m: MarkedMap, path: str) -> list[str]:
        rules: list[str] = []
        for index, item in self.items(scope, m, "remap", path):
            where = f"{path}.remap[{index}]"
            if not self.check_keys(scope, item, "remap", where):
                continue
            before = self.problems
            source = self.string(scope, item, "from", where)
            target = self.string(scope, item, "to", where)
            if not scope.active or self.problems > before:
                continue
            rule = f"{source}:={target}"
            try:
                parse_remapping(rule)
            except InvalidNameError as err:
                self.error(scope, item.line, where, str(err))
                continue
            rules.append(rule)
        return rules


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
    resolver = _Resolver(
        dict(os.environ) if environ is None else environ,
        check_nodes,
        max_processes=max_processes,
        allow_loader_env=allow_loader_env,
    )
    scope = _Scope(file=file, display=str(path), configurations=dict(given))
    if not file.is_file():
        raise LaunchError("no such launch file", file=str(path))
    try:
        resolver.run_file(scope)
    except _LimitReached as limit:  # what was found before the limit is reported too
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
                        f"wrong type: expected a string, number or boolean, got {_show(default)}",
                        file=str(path),
                        line=body.value_lines.get("default", body.line),
                        key="arg.default",
                    )
                found.append(
                    LaunchArgument(
                        body["name"],
                        None if default is None else _scalar_text(default),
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
        if not sep or not _ARG_NAME.fullmatch(name):
            problems.append(
                Diagnostic(f"launch arguments have the form name:=value, got {token!r}", key=token)
            )
            continue
        out[name] = value
    if problems:
        raise LaunchError(problems)
    return out


# -- conversions -------------------------------------------------------------------------------------


def _show(value: Any) -> str:
    if isinstance(value, MarkedMap):
        return "a mapping"
    if isinstance(value, MarkedList):
        return "a list"
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, int | float):
        text = repr(value)
        return f"number {text if len(text) <= 40 else text[:40] + '...'}"
    text = repr(value)
    return text if len(text) <= 80 else f"{text[:60]}... ({len(str(value))} characters)"


def _to_string(value: Any) -> str:
    if not isinstance(value, str):
        raise TypeError("_")
    return value


def _scalar_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float | str):
        return str(value)
    raise TypeError("_")


def _to_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
        return value.strip().lower() in ("true", "1")
    raise ValueError("_")


def _to_seconds(value: Any) -> float:
    if isinstance(value, bool):
        raise TypeError("_")
    number = float(value) if isinstance(value, int | float | str) else math.nan
    if not math.isfinite(number) or number < 0:
        raise ValueError("_")
    return number


def _to_count(value: Any) -> int:
    if isinstance(value, bool | float) or not isinstance(value, int | str):
        raise TypeError("_")
    number = int(value)
    if number < 1:
        raise ValueError("_")
    return number


def _to_retries(value: Any) -> int:
    if isinstance(value, bool | float) or not isinstance(value, int | str):
        raise TypeError("_")
    number = int(value)
    if number < -1:
        raise ValueError("_")
    return number


def _infer(text: str) -> ParamValue:
    """ROS 2 reads a parameter string as YAML; anything that is not a parameter type stays a string."""
    try:
        loaded = yaml.load(text, Loader=_SCALAR_LOADER)
    except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError):
        return text
    if isinstance(loaded, bool | int | float | str):
        return loaded
    if isinstance(loaded, list) and loaded:
        try:
            return _typed_list(loaded)
        except ValueError:
            return text
    return text


_SCALAR_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _typed_list(items: list[Any]) -> ParamValue:
    if all(isinstance(i, bool) for i in items):
        return [bool(i) for i in items]
    if all(isinstance(i, int) and not isinstance(i, bool) for i in items):
        return [int(i) for i in items]
    if all(isinstance(i, int | float) and not isinstance(i, bool) for i in items):
        return [float(i) for i in items]
    if all(isinstance(i, str) for i in items):
        return [str(i) for i in items]
    raise ValueError("list items must all be booleans, all numbers or all strings")
