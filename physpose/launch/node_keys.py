"""The keys a process is started with: those shared by `node` and `container` (env, output, respawn,
required, sigterm_timeout) and those of each node in it (pkg, exec, name, namespace, param, remap).

Nodes are checked against the registry (`node_index`) when the resolution asks for it, so an unknown
node, an unknown parameter or a value out of its range is reported with its line before anything runs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from physpose.launch.environment import loader_variable_reason
from physpose.launch.errors import LaunchError
from physpose.launch.model import NodeSpec, ParamValue, Respawn
from physpose.launch.node_index import parameter_problems, params_file_values, unknown_node_message
from physpose.launch.resolution import (
    LaunchContext,
    Scope,
    boolean,
    check_keys,
    items,
    join_namespace,
    scalar,
    seconds,
    string,
    text,
    value,
)
from physpose.launch.schema import OUTPUTS, PARAM_NAME, infer, show, to_count, to_retries, typed_list
from physpose.launch.substitutions import has_substitutions
from physpose.launch.yaml_loader import MarkedList, MarkedMap, load_yaml_file
from physpose.names import InvalidNameError, parse_remapping, validate_node_name
from physpose.node import ParameterError

__all__ = ["node_spec", "process_options"]


def process_options(ctx: LaunchContext, scope: Scope, m: MarkedMap, path: str) -> dict[str, Any]:
    """The keys shared by nodes and containers: environment, output, respawn, required, timeout."""
    env: dict[str, str] = {}
    for index, item in items(ctx, scope, m, "env", path):
        where = f"{path}.env[{index}]"
        if not check_keys(ctx, scope, item, "env", where):
            continue
        before = ctx.problems
        name = string(ctx, scope, item, "name", where)
        val = scalar(ctx, scope, item, "value", where)
        if ctx.problems > before or (not name and not scope.active):
            continue
        line = item.value_lines["name"]
        if not name or "=" in name or "\0" in name:
            ctx.error(scope, line, f"{where}.name", f"invalid environment variable name {name!r}")
            continue
        reason = loader_variable_reason(name)
        if reason is not None and not ctx.allow_loader_env:
            ctx.error(
                scope,
                line,
                f"{where}.name",
                f"a launch file cannot set {name}: {reason} (`physpose launch --allow-loader-env` allows it)",
            )
            continue
        env[name] = val
    output = string(ctx, scope, m, "output", path, "screen")
    if output not in OUTPUTS:
        ctx.error(
            scope,
            m.value_lines["output"],
            f"{path}.output",
            f"wrong value {output!r}: expected one of {', '.join(OUTPUTS)}",
        )
    required = boolean(ctx, scope, m, "required", path, False)
    if "on_exit" in m:
        on_exit = string(ctx, scope, m, "on_exit", path, "shutdown")
        if on_exit != "shutdown":
            ctx.error(
                scope,
                m.value_lines["on_exit"],
                f"{path}.on_exit",
                f"wrong value {on_exit!r}: only 'shutdown' is supported",
            )
        required = True
    respawn = boolean(ctx, scope, m, "respawn", path, False)
    policy = _respawn_policy(ctx, scope, m, path)
    if respawn and required:
        ctx.error(
            scope,
            m.key_lines.get("required", m.line),
            f"{path}.required",
            "a process cannot both respawn and be required",
        )
    timeout = seconds(ctx, scope, m, "sigterm_timeout", path, -1.0)
    return {
        "env": env,
        "output": output,
        "respawn": policy if respawn else None,
        "required": required,
        "sigterm_timeout": None if timeout < 0 else timeout,
    }


def _respawn_policy(ctx: LaunchContext, scope: Scope, m: MarkedMap, path: str) -> Respawn:
    """The respawn_* keys (read, and checked, also when respawn is off); defaults from `Respawn`."""
    default = Respawn()
    return Respawn(
        delay=seconds(ctx, scope, m, "respawn_delay", path, default.delay),
        delay_max=seconds(ctx, scope, m, "respawn_delay_max", path, default.delay_max),
        burst=value(ctx, scope, m, "respawn_burst", path, "an integer >= 1", to_count, default.burst),
        interval=seconds(ctx, scope, m, "respawn_interval", path, default.interval),
        max_retries=value(
            ctx,
            scope,
            m,
            "respawn_max_retries",
            path,
            "an integer >= -1 (-1: no limit)",
            to_retries,
            default.max_retries,
        ),
    )


def node_spec(ctx: LaunchContext, scope: Scope, m: MarkedMap, path: str) -> NodeSpec | None:
    """Reads the keys of node and composable_node; None when switched off or in error."""
    before = ctx.problems
    pkg = string(ctx, scope, m, "pkg", path, "physpose")
    executable = string(ctx, scope, m, "exec", path)
    name = string(ctx, scope, m, "name", path) if "name" in m else None
    namespace = string(ctx, scope, m, "namespace", path) if "namespace" in m else None
    where: dict[tuple[str, str], tuple[int, str]] = {}
    parameters, files = _parameters(ctx, scope, m, path, where)
    remappings = _remappings(ctx, scope, m, path)
    if not scope.active or ctx.problems > before:
        return None
    if ctx.check_nodes:
        problem = unknown_node_message(pkg, executable)
        if problem is not None:
            key = "pkg" if problem.startswith("unknown package") and "pkg" in m else "exec"
            ctx.error(scope, m.value_lines[key], f"{path}.{key}", problem)
            return None
        for param_name, part, message in parameter_problems(pkg, executable, parameters):
            line, key = m.value_lines["exec"], f"{path}.exec"
            if param_name is not None and (param_name, part) in where:
                line, key = where[(param_name, part)]
            ctx.error(scope, line, key, message)
    if name is not None:
        try:
            validate_node_name(name)
        except InvalidNameError as err:
            ctx.error(scope, m.value_lines["name"], f"{path}.name", str(err))
            return None
    resolved_ns = scope.namespace
    if namespace is not None:
        resolved_ns = join_namespace(ctx, scope, scope.namespace, namespace, m, f"{path}.namespace")
    if ctx.check_nodes and ctx.problems == before:
        for file in files:
            given = where[(file, "from")]
            _params_file_problems(ctx, scope, pkg, executable, name, resolved_ns, file, given)
    if ctx.problems > before:
        return None
    spec = NodeSpec(
        pkg=pkg,
        exec=executable,
        name=name,
        namespace=resolved_ns,
        parameters=parameters,
        remappings=tuple(remappings),
        params_files=tuple(files),
        location=str(ctx.location(scope, m.line)),
    )
    if name is not None:
        fqn = spec.fully_qualified_name
        if fqn in ctx.node_names:
            ctx.error(
                scope,
                m.value_lines["name"],
                f"{path}.name",
                f"node {fqn} is already launched at {ctx.node_names[fqn]}",
            )
            return None
        ctx.node_names[fqn] = ctx.location(scope, m.line)
    return spec


def _parameters(
    ctx: LaunchContext,
    scope: Scope,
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
    for index, item in items(ctx, scope, m, "param", path):
        where = f"{path}.param[{index}]"
        ctx.count_read(scope, item.line, where)
        if not check_keys(ctx, scope, item, "param", where):
            continue
        if "from" in item:
            if len(item) != 1:
                ctx.error(scope, item.line, where, "a parameter file entry has only the key 'from'")
                continue
            before = ctx.problems
            path_text = string(ctx, scope, item, "from", where)
            if scope.active and ctx.problems == before:
                found = _params_file(ctx, scope, path_text, item.value_lines["from"], f"{where}.from")
                if found is not None:
                    files.append(found)
                    where_given[(found, "from")] = (item.value_lines["from"], f"{where}.from")
            continue
        if "name" not in item:
            ctx.error(scope, item.line, f"{where}.name", "missing key 'name' (or 'from' for a parameter file)")
            continue
        if ("value" in item) == ("param" in item):
            ctx.error(
                scope,
                item.line,
                where,
                "a parameter has exactly one of 'value' or 'param' (nested parameters)",
            )
            continue
        before = ctx.problems
        name = string(ctx, scope, item, "name", where)
        full = f"{prefix}{name}"
        if (
            ctx.problems == before
            and not PARAM_NAME.fullmatch(full)
            and not (has_substitutions(str(item["name"])) and not scope.active)
        ):
            ctx.error(scope, item.value_lines["name"], f"{where}.name", f"invalid parameter name {full!r}")
            continue
        if "param" in item:
            nested, nested_files = _parameters(ctx, scope, item, where, where_given, prefix=f"{full}.")
            values.update(nested)
            files.extend(nested_files)
            continue
        val = _param_value(ctx, scope, item["value"], item.value_lines["value"], f"{where}.value")
        if val is not None:
            values[full] = val
            where_given[(full, "name")] = (item.value_lines["name"], f"{where}.name")
            where_given[(full, "value")] = (item.value_lines["value"], f"{where}.value")
    return values, files


def _params_file(ctx: LaunchContext, scope: Scope, path_text: str, line: int, key: str) -> str | None:
    """Checks a parameter file exists and is a YAML mapping; its contents are the node's to read."""
    path = Path(path_text)
    if not path.is_absolute():
        path = scope.file.parent / path
    if not path.is_file():
        ctx.error(scope, line, key, f"no such parameter file: {path}")
        return None
    try:
        content = load_yaml_file(path)  # bounded nesting, like launch files
    except LaunchError as err:
        ctx.error(scope, line, key, f"unreadable parameter file: {err}")
        return None
    if not isinstance(content, dict):
        ctx.error(scope, line, key, f"parameter file {path} is not a mapping of node names to ros__parameters")
        return None
    return str(path.resolve())


def _params_file_problems(
    ctx: LaunchContext,
    scope: Scope,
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
        ctx.error(scope, line, key, str(err))
        return
    for param_name, _, message in parameter_problems(pkg, executable, values):
        shown = f"{param_name} in {file}" if param_name is not None else file
        ctx.error(scope, line, key, f"{shown}: {message}")


def _param_value(ctx: LaunchContext, scope: Scope, raw: Any, line: int, key: str) -> ParamValue | None:
    """A typed parameter value; strings are read as YAML after substitution, like ROS 2 does."""
    if isinstance(raw, MarkedList):
        ctx.count_read(scope, line, key, len(raw))
        entries: list[Any] = []
        for item in raw:
            if isinstance(item, str):
                item = text(ctx, scope, item, line, key)
                if item is None:
                    return None
            entries.append(item)
        try:
            return typed_list(entries)
        except ValueError as err:
            ctx.error(scope, line, key, f"wrong type: {err}")
            return None
    if isinstance(raw, bool | int | float):
        return raw
    if isinstance(raw, str):
        substituted = text(ctx, scope, raw, line, key)
        return None if substituted is None else infer(substituted)
    kind = "a mapping (nest parameters with 'param:')" if isinstance(raw, MarkedMap) else show(raw)
    ctx.error(scope, line, key, f"wrong type: a parameter value is a boolean, number, string or list, got {kind}")
    return None


def _remappings(ctx: LaunchContext, scope: Scope, m: MarkedMap, path: str) -> list[str]:
    rules: list[str] = []
    for index, item in items(ctx, scope, m, "remap", path):
        where = f"{path}.remap[{index}]"
        if not check_keys(ctx, scope, item, "remap", where):
            continue
        before = ctx.problems
        source = string(ctx, scope, item, "from", where)
        target = string(ctx, scope, item, "to", where)
        if not scope.active or ctx.problems > before:
            continue
        rule = f"{source}:={target}"
        try:
            parse_remapping(rule)
        except InvalidNameError as err:
            ctx.error(scope, item.line, where, str(err))
            continue
        rules.append(rule)
    return rules
