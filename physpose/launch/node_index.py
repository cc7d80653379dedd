"""What the launch parser asks the node registry: which nodes exist and which parameters they take.

The one place the launch package talks to `physpose.node.registry`, so that `unknown node`, unknown
parameters and wrongly typed parameter values are reported before any process starts.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Any

from physpose.node import NodeNotFoundError, ParameterError, load_node_class, params_of
from physpose.node import available_nodes as _registry_nodes
from physpose.node.parameters import coerce_parameter, load_params_file, params_file_names

__all__ = ["available_nodes", "parameter_problems", "params_file_values", "unknown_node_message"]


def available_nodes() -> dict[str, tuple[str, ...]]:
    """Package name → its node executables (read from entry points, without importing any node)."""
    found: dict[str, set[str]] = {}
    for pkg, executable in _registry_nodes():
        found.setdefault(pkg, set()).add(executable)
    return {pkg: tuple(sorted(execs)) for pkg, execs in sorted(found.items())}


def unknown_node_message(pkg: str, executable: str) -> str | None:
    """None when `pkg`/`executable` is a registered node; otherwise what to tell the user."""
    nodes = available_nodes()
    if pkg not in nodes:
        known = ", ".join(nodes) or "none"
        return f"unknown package {pkg!r} (packages with nodes: {known})"
    if executable in nodes[pkg]:
        return None
    hint = difflib.get_close_matches(executable, nodes[pkg], n=1)
    suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
    return f"unknown node {pkg}/{executable} (available: {', '.join(nodes[pkg])}){suggestion}"


def parameter_problems(pkg: str, executable: str, parameters: Mapping[str, Any]) -> list[tuple[str | None, str, str]]:
    """(parameter, "name" or "value", message) for each name the node does not declare and each value of
    the wrong type; parameter None is a problem with the node itself (its module does not import, say).
    """
    try:
        descriptors = {d.name: d for d in params_of(load_node_class(pkg, executable))}
    except NodeNotFoundError as err:
        return [(None, "name", str(err))]
    except Exception as err:  # a node module that fails to import: say so now, not from the child
        return [(None, "name", f"node {pkg}/{executable} cannot be loaded: {type(err).__name__}: {err}")]
    problems: list[tuple[str | None, str, str]] = []
    for name, value in parameters.items():
        descriptor = descriptors.get(name)
        if descriptor is None:
            hint = difflib.get_close_matches(name, descriptors, n=1)
            suggestion = f"; did you mean {hint[0]!r}?" if hint else ""
            known = ", ".join(sorted(descriptors))
            problems.append((name, "name", f"unknown parameter of {pkg}/{executable}{suggestion} (it has: {known})"))
            continue
        try:
            coerce_parameter(descriptor, value)
        except ParameterError as err:
            if "must be" in str(err):  # a range or a choice: the descriptor says which
                message = f"out of range: {pkg}/{executable} {err}"
            else:
                message = f"wrong type: {pkg}/{executable} parameter {name} is {descriptor.type_name}, got {value!r}"
            problems.append((name, "value", message))
    return problems


def params_file_values(path: str, name: str, namespace: str) -> dict[str, Any]:
    """The parameters a ROS 2 params file gives node `name` in `namespace`; ParameterError if unreadable."""
    return load_params_file(path, params_file_names(name, namespace))
