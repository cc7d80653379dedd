"""The launch actions, one function each, registered by name in `ACTIONS` (like launch_ros's
`@expose_action('node')`), and the loop that reads a file's action list and dispatches to them.

An action function takes the resolution's shared `LaunchContext`, the `Scope` it runs in, the action's
mapping and the `FileRecord` of the file it is in. The order actions are registered in here is the
order error messages list them in.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from physpose.launch.errors import LaunchError
from physpose.launch.model import LaunchArgument, NodeSpec, ProcessSpec
from physpose.launch.node_keys import node_spec, process_options
from physpose.launch.resolution import (
    FileRecord,
    LaunchContext,
    Scope,
    boolean,
    check_keys,
    conditioned,
    items,
    join_namespace,
    scalar,
    string,
)
from physpose.launch.schema import ALIASES, ARG_NAME, UNSUPPORTED, show
from physpose.launch.yaml_loader import MarkedList, MarkedMap, load_yaml_file
from physpose.names import InvalidNameError, validate_node_name

__all__ = ["ACTIONS", "Action", "action", "run_file"]

ActionFunction = Callable[[LaunchContext, Scope, MarkedMap, FileRecord], None]


@dataclass(frozen=True)
class Action:
    """A registered action: its function, whether it nests (counted against MAX_NESTING), and the
    shorthand it accepts: a body of `shorthand[0]` stands for the mapping `{shorthand[1]: body}`."""

    parse: ActionFunction
    nests: bool = False
    shorthand: tuple[type, str] | None = None


ACTIONS: dict[str, Action] = {}


def action(
    name: str, *, nests: bool = False, shorthand: tuple[type, str] | None = None
) -> Callable[[ActionFunction], ActionFunction]:
    """Registers the decorated function as the launch action `name`."""

    def register(parse: ActionFunction) -> ActionFunction:
        if name in ACTIONS:
            raise ValueError(f"launch action {name!r} is registered twice")
        ACTIONS[name] = Action(parse, nests, shorthand)
        return parse

    return register


# -- files and action lists --------------------------------------------------------------------------


def run_file(ctx: LaunchContext, scope: Scope) -> FileRecord:
    """Reads one launch file and runs its actions in `scope`."""
    record = FileRecord()
    try:
        root = load_yaml_file(scope.file, scope.display)
    except LaunchError as err:
        ctx.diagnostics.extend(err.diagnostics)
        return record
    if not isinstance(root, MarkedMap) or "launch" not in root:
        line = root.line if isinstance(root, MarkedMap | MarkedList) else 1
        ctx.error(scope, line, "launch", "a launch file is a mapping with a top-level 'launch:' list")
        return record
    for key in root:
        if key != "launch":
            ctx.error(scope, root.key_lines[key], key, "unknown top-level key (only 'launch' is allowed)")
    actions = root["launch"]
    if actions is None:
        return record
    if not isinstance(actions, MarkedList):
        ctx.error(
            scope,
            root.value_lines["launch"],
            "launch",
            f"wrong type: expected a list of actions, got {show(actions)}",
        )
        return record
    _run_actions(ctx, scope, actions, "launch", record)
    return record


def _run_actions(ctx: LaunchContext, scope: Scope, actions: MarkedList, path: str, record: FileRecord) -> None:
    names = ", ".join(ACTIONS)
    for index, (item, line) in enumerate(zip(actions, actions.item_lines, strict=True)):
        where = f"{path}[{index}]"
        ctx.count_read(scope, line, where)
        if not isinstance(item, MarkedMap) or len(item) != 1:
            got = show(item)
            if isinstance(item, MarkedMap) and item:
                got = f"keys {', '.join(item)}"
                first = next(iter(item))
                if first in ACTIONS and item[first] is None:
                    got += f" (indent the keys under '{first}:')"
            ctx.error(scope, line, where, f"an action is a mapping with one key ({names}), got {got}")
            continue
        (name,) = item.keys()
        kind = ALIASES.get(name, name)
        if kind not in ACTIONS:
            reason = UNSUPPORTED.get(name)
            hint = difflib.get_close_matches(name, ACTIONS, n=1)
            message = f"unknown action: {reason}" if reason else "unknown action"
            if not reason and hint:
                message += f"; did you mean {hint[0]!r}?"
            ctx.error(scope, item.key_lines[name], name, message + f" (actions: {names})")
            continue
        _dispatch(ctx, scope, kind, item[name], item.value_lines[name], record)


def _dispatch(ctx: LaunchContext, scope: Scope, kind: str, body: Any, line: int, record: FileRecord) -> None:
    entry = ACTIONS[kind]
    if entry.nests:
        ctx.nested(scope, line, kind)
    if entry.shorthand is not None and isinstance(body, entry.shorthand[0]):
        wrapped = MarkedMap(line)
        key = entry.shorthand[1]
        wrapped[key] = body
        wrapped.key_lines[key] = wrapped.value_lines[key] = line
        body = wrapped
    if not isinstance(body, MarkedMap):
        ctx.error(scope, line, kind, f"wrong type: expected a mapping of {kind} keys, got {show(body)}")
        return
    entry.parse(ctx, scope, body, record)


# -- actions, in the order messages list them --------------------------------------------------------


@action("arg")
def arg(ctx: LaunchContext, scope: Scope, m: MarkedMap, record: FileRecord) -> None:
    if not check_keys(ctx, scope, m, "arg", "arg"):
        return
    before = ctx.problems
    name = string(ctx, scope, m, "name", "arg")
    if name and not ARG_NAME.fullmatch(name):
        ctx.error(scope, m.value_lines["name"], "arg.name", f"invalid argument name {name!r}")
    default = scalar(ctx, scope, m, "default", "arg") if "default" in m else None
    description = string(ctx, scope, m, "description", "arg")
    if name:
        ctx.declared.add(name)  # also when switched off, so giving it is not "unknown"
    if not scope.active or ctx.problems > before:
        return
    if name in record.declared:
        ctx.error(scope, m.value_lines["name"], "arg.name", f"argument {name!r} is declared twice in this file")
        return
    record.declared.append(name)
    ctx.arguments.append(LaunchArgument(name, default, description, ctx.location(scope, m.line)))
    if name in scope.configurations:
        return
    if default is None:
        ctx.missing.add(name)
        ctx.error(
            scope,
            m.value_lines["name"],
            "arg.name",
            f"missing argument {name!r}: it has no default; pass {name}:=VALUE",
        )
        return
    scope.configurations[name] = default


@action("let")
def let(ctx: LaunchContext, scope: Scope, m: MarkedMap, record: FileRecord) -> None:
    if not check_keys(ctx, scope, m, "let", "let"):
        return
    before = ctx.problems
    name = string(ctx, scope, m, "name", "let")
    val = scalar(ctx, scope, m, "value", "let")
    if scope.active and ctx.problems == before:
        scope.configurations[name] = val


@action("node")
def node(ctx: LaunchContext, scope: Scope, m: MarkedMap, record: FileRecord) -> None:
    if not check_keys(ctx, scope, m, "node", "node"):
        return
    before = ctx.problems
    inner = conditioned(ctx, scope, m, "node")
    options = process_options(ctx, inner, m, "node")
    spec = node_spec(ctx, inner, m, "node")
    if spec is None or ctx.problems > before:
        return
    label = spec.name if spec.name is not None else spec.exec
    proc = ProcessSpec(label=label, kind="node", nodes=(spec,), location=ctx.location(scope, m.line), **options)
    ctx.add_process(scope, proc, m.line, "node")


@action("container")
def container(ctx: LaunchContext, scope: Scope, m: MarkedMap, record: FileRecord) -> None:
    if not check_keys(ctx, scope, m, "container", "container"):
        return
    before = ctx.problems
    inner = conditioned(ctx, scope, m, "container")
    options = process_options(ctx, inner, m, "container")
    name = string(ctx, inner, m, "name", "container")
    if inner.active and name:
        try:
            validate_node_name(name)
        except InvalidNameError as err:
            ctx.error(scope, m.value_lines["name"], "container.name", f"container {err}")
    raw_nodes = m["composable_node"]
    if not isinstance(raw_nodes, MarkedList) or not raw_nodes:
        ctx.error(
            inner,
            m.value_lines["composable_node"],
            "container.composable_node",
            f"wrong type: expected a non-empty list of nodes, got {show(raw_nodes)}",
        )
        return
    nodes: list[NodeSpec] = []
    for index, item in items(ctx, inner, m, "composable_node", "container"):
        where = f"container.composable_node[{index}]"
        if not check_keys(ctx, inner, item, "composable_node", where):
            continue
        spec = node_spec(ctx, conditioned(ctx, inner, item, where), item, where)
        if spec is not None:
            nodes.append(spec)
    if not inner.active or ctx.problems > before or not nodes:
        return  # switched off, in error, or every node switched off by its own condition
    proc = ProcessSpec(
        label=name, kind="container", nodes=tuple(nodes), location=ctx.location(scope, m.line), **options
    )
    ctx.add_process(scope, proc, m.line, "container")


@action("group", nests=True, shorthand=(MarkedList, "children"))
def group(ctx: LaunchContext, scope: Scope, m: MarkedMap, record: FileRecord) -> None:
    """Scoped groups (the default) keep their lets and pushed namespaces to themselves."""
    if not check_keys(ctx, scope, m, "group", "group"):
        return
    inner = conditioned(ctx, scope, m, "group")
    scoped = boolean(ctx, inner, m, "scoped", "group", True)
    forwarding = boolean(ctx, inner, m, "forwarding", "group", True)
    keep: dict[str, str] = {}
    for index, item in items(ctx, inner, m, "keep", "group"):
        where = f"group.keep[{index}]"
        if check_keys(ctx, inner, item, "group.keep", where):
            keep[string(ctx, inner, item, "name", where)] = scalar(ctx, inner, item, "value", where)
    if (keep or not forwarding) and not scoped:
        ctx.error(scope, m.line, "group.forwarding", "forwarding and keep need a scoped group")
    namespace = string(ctx, inner, m, "namespace", "group") if "namespace" in m else None
    children = m["children"]
    if not isinstance(children, MarkedList):
        ctx.error(
            scope,
            m.value_lines["children"],
            "group.children",
            f"wrong type: expected a list of actions, got {show(children)}",
        )
        return
    body = inner
    if scoped or not inner.active:
        body = inner.copy()
        if not forwarding:
            body.configurations = dict(keep)
        else:
            body.configurations.update(keep)
    outer_depth = inner.depth
    body.depth = outer_depth + 1  # an unscoped group shares its scope: restored below
    if namespace is not None and body.active:
        body.namespace = join_namespace(ctx, body, body.namespace, namespace, m, "group.namespace")
    try:
        _run_actions(ctx, body, children, "group.children", record)
    finally:
        if body is inner:
            inner.depth = outer_depth


@action("include", nests=True, shorthand=(str, "file"))
def include(ctx: LaunchContext, scope: Scope, m: MarkedMap, record: FileRecord) -> None:
    if not check_keys(ctx, scope, m, "include", "include"):
        return
    inner = conditioned(ctx, scope, m, "include")
    before = ctx.problems
    raw_file = string(ctx, inner, m, "file", "include")
    given: dict[str, tuple[str, int]] = {}
    for index, item in items(ctx, inner, m, "arg", "include"):
        where = f"include.arg[{index}]"
        if check_keys(ctx, inner, item, "include.arg", where):
            name = string(ctx, inner, item, "name", where)
            given[name] = (scalar(ctx, inner, item, "value", where), item.value_lines["name"])
    if not inner.active or ctx.problems > before:
        return
    line = m.value_lines["file"]
    if not raw_file.endswith((".yaml", ".yml")):
        ctx.error(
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
        ctx.error(scope, line, "include.file", f"no such launch file: {path}")
        return
    if resolved in scope.chain or resolved == scope.file.resolve():
        ctx.error(scope, line, "include.file", f"include cycle: {path} is already being included")
        return
    configurations = dict(scope.configurations)
    configurations.update({name: val for name, (val, _) in given.items()})
    included_scope = Scope(
        file=path,
        display=str(path),
        configurations=configurations,
        namespace=scope.namespace,
        chain=(*scope.chain, scope.file.resolve()),
        depth=scope.depth + 1,
    )
    included = run_file(ctx, included_scope)
    for name, (_, arg_line) in given.items():
        if name not in included.declared:
            declared = ", ".join(included.declared) or "none"
            ctx.error(
                scope,
                arg_line,
                "include.arg.name",
                f"{path.name} declares no argument {name!r} (it declares: {declared})",
            )


@action("push_ros_namespace")
def push_ros_namespace(ctx: LaunchContext, scope: Scope, m: MarkedMap, record: FileRecord) -> None:
    if not check_keys(ctx, scope, m, "push_ros_namespace", "push_ros_namespace"):
        return
    before = ctx.problems
    namespace = string(ctx, scope, m, "namespace", "push_ros_namespace")
    if scope.active and ctx.problems == before:
        scope.namespace = join_namespace(ctx, scope, scope.namespace, namespace, m, "push_ros_namespace.namespace")
