"""NodeSpec: one node to build in a process, as `physpose run`, containers, launch files and lockstep
replay describe it. The one description of a node; a launch file's node is this with its `location`."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import yaml

__all__ = ["NodeSpec", "ParamValue", "format_param_value"]

ParamValue = bool | int | float | str | list[bool] | list[int] | list[float] | list[str]

_KEYS = ("exec", "pkg", "name", "namespace", "parameters", "remappings", "params_files")


@dataclass(frozen=True)
class NodeSpec:
    exec: str
    pkg: str = "physpose"
    name: str | None = None
    namespace: str = ""
    parameters: Mapping[str, Any] = field(default_factory=dict)
    remappings: tuple[str, ...] = ()
    params_files: tuple[str, ...] = ()
    location: str = ""  # where it was declared ("file:line"), for messages; not part of the JSON spec

    @property
    def fully_qualified_name(self) -> str:
        shown = self.name if self.name is not None else f"<{self.exec}>"
        return f"{self.namespace.rstrip('/')}/{shown}"

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> NodeSpec:
        """A spec of `physpose container --spec FILE.json`; ValueError names an unknown or missing key."""
        unknown = set(data) - set(_KEYS)
        if unknown:
            raise ValueError(f"node spec has unknown keys {sorted(unknown)}")
        if not isinstance(data.get("exec"), str):
            raise ValueError("node spec needs an 'exec' string")
        return cls(
            exec=data["exec"],
            pkg=str(data.get("pkg", "physpose")),
            name=data.get("name"),
            namespace=str(data.get("namespace", "")),
            parameters=dict(data.get("parameters", {})),
            remappings=tuple(str(r) for r in data.get("remappings", [])),
            params_files=tuple(str(p) for p in data.get("params_files", [])),
        )

    def to_dict(self) -> dict[str, Any]:
        """The JSON spec (lists, no location)."""
        return {
            "exec": self.exec,
            "pkg": self.pkg,
            "name": self.name,
            "namespace": self.namespace,
            "parameters": dict(self.parameters),
            "remappings": list(self.remappings),
            "params_files": list(self.params_files),
        }

    def run_arguments(self) -> list[str]:
        """The arguments after `physpose run`."""
        args = [self.exec]
        if self.pkg != "physpose":
            args += ["--pkg", self.pkg]
        if self.name is not None:
            args += ["--name", self.name]
        args += ["--namespace", self.namespace]
        for path in self.params_files:
            args += ["--params-file", path]
        for key, value in self.parameters.items():
            args += ["-p", f"{key}:={format_param_value(value)}"]
        for rule in self.remappings:
            args += ["-r", rule]
        return args


def format_param_value(value: ParamValue) -> str:
    """The YAML text of a parameter value, as `-p key:=value` expects (it reads the value as YAML)."""
    if isinstance(value, list):  # strings are quoted in a flow list, where ',' and ']' are syntax
        return "[" + ", ".join(_quoted(i) if isinstance(i, str) else format_param_value(i) for i in value) + "]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        text = repr(value)
        if "." not in text:  # YAML 1.1 floats need a dot: 1e-05 -> 1.0e-05
            mantissa, _, exponent = text.partition("e")
            text = f"{mantissa}.0e{exponent}" if exponent else f"{mantissa}.0"
        return text
    if value and value.isprintable() and value.strip() == value:
        try:
            if yaml.safe_load(value) == value:
                return value
        except yaml.YAMLError:
            pass
    return _quoted(value)


def _quoted(text: str) -> str:
    if text.isprintable():
        return "'" + text.replace("'", "''") + "'"
    return json.dumps(text)  # YAML would fold a newline in single quotes; double quotes keep escapes
