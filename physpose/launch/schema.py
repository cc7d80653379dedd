"""What a launch file may say: the keys of each action, the limits, and how literal values are read.

The data the parser checks against (allowed and required keys, ROS 2 keys physpose refuses with a
reason) and the conversions of YAML values into what an action takes (strings, booleans, seconds,
counts, typed parameter values), each raising TypeError/ValueError for the reader to report.
"""

from __future__ import annotations

import math
import re
from typing import Any

import yaml

from physpose.launch.model import Output, ParamValue
from physpose.launch.yaml_loader import MarkedList, MarkedMap

__all__ = [
    "ALIASES",
    "ARG_NAME",
    "CONDITION_KEYS",
    "DEFAULT_MAX_PROCESSES",
    "MAX_ACTIONS",
    "MAX_NESTING",
    "OUTPUTS",
    "PARAM_NAME",
    "REQUIRED",
    "SCHEMAS",
    "UNSUPPORTED",
    "infer",
    "scalar_text",
    "show",
    "to_bool",
    "to_count",
    "to_retries",
    "to_seconds",
    "to_string",
    "typed_list",
]

DEFAULT_MAX_PROCESSES = 64  # processes one launch may start (`physpose launch --max-processes N`)
MAX_NESTING = 64  # groups and includes nested in each other, counted together across files
MAX_ACTIONS = 10_000  # actions, parameters and parameter list items read in all, switched off or not

ARG_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*")
PARAM_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
OUTPUTS: tuple[Output, ...] = ("screen", "log", "both")

CONDITION_KEYS = ("if", "unless")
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
    *CONDITION_KEYS,
)
_NODE_KEYS = ("pkg", "exec", "name", "namespace", "param", "remap")
SCHEMAS: dict[str, tuple[str, ...]] = {
    "arg": ("name", "default", "description"),
    "let": ("name", "value"),
    "push_ros_namespace": ("namespace",),
    "group": ("children", "namespace", "scoped", "forwarding", "keep", *CONDITION_KEYS),
    "include": ("file", "arg", *CONDITION_KEYS),
    "node": (*_NODE_KEYS, *_PROCESS_KEYS),
    "container": ("name", "composable_node", *_PROCESS_KEYS),
    "composable_node": (*_NODE_KEYS, *CONDITION_KEYS),
    "param": ("name", "value", "param", "from"),
    "remap": ("from", "to"),
    "env": ("name", "value"),
    "include.arg": ("name", "value"),
    "group.keep": ("name", "value"),
}
REQUIRED: dict[str, tuple[str, ...]] = {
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
ALIASES = {"push-ros-namespace": "push_ros_namespace"}
# ROS 2 keys physpose does not take, with the reason, so the error says more than "unknown key".
UNSUPPORTED = {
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


def show(value: Any) -> str:
    """A YAML value as an error message names it: its kind, and a literal cut short."""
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


def to_string(value: Any) -> str:
    if not isinstance(value, str):
        raise TypeError("_")
    return value


def scalar_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float | str):
        return str(value)
    raise TypeError("_")


def to_bool(value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
        return value.strip().lower() in ("true", "1")
    raise ValueError("_")


def to_seconds(value: Any) -> float:
    if isinstance(value, bool):
        raise TypeError("_")
    number = float(value) if isinstance(value, int | float | str) else math.nan
    if not math.isfinite(number) or number < 0:
        raise ValueError("_")
    return number


def to_count(value: Any) -> int:
    if isinstance(value, bool | float) or not isinstance(value, int | str):
        raise TypeError("_")
    number = int(value)
    if number < 1:
        raise ValueError("_")
    return number


def to_retries(value: Any) -> int:
    if isinstance(value, bool | float) or not isinstance(value, int | str):
        raise TypeError("_")
    number = int(value)
    if number < -1:
        raise ValueError("_")
    return number


def infer(text: str) -> ParamValue:
    """ROS 2 reads a parameter string as YAML; anything that is not a parameter type stays a string."""
    try:
        loaded = yaml.load(text, Loader=_SCALAR_LOADER)
    except (yaml.YAMLError, ValueError, TypeError, OverflowError, RecursionError):
        return text
    if isinstance(loaded, bool | int | float | str):
        return loaded
    if isinstance(loaded, list) and loaded:
        try:
            return typed_list(loaded)
        except ValueError:
            return text
    return text


_SCALAR_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def typed_list(items: list[Any]) -> ParamValue:
    if all(isinstance(i, bool) for i in items):
        return [bool(i) for i in items]
    if all(isinstance(i, int) and not isinstance(i, bool) for i in items):
        return [int(i) for i in items]
    if all(isinstance(i, int | float) and not isinstance(i, bool) for i in items):
        return [float(i) for i in items]
    if all(isinstance(i, str) for i in items):
        return [str(i) for i in items]
    raise ValueError("list items must all be booleans, all numbers or all strings")
