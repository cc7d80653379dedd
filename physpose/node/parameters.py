"""Typed node parameters: declared with a default and a description, overridden from launch files,
`-p key:=value` and ROS 2 parameter YAML files, and checked against the default's type and range.

Every number has a range (`param(30.0, "frames per second", above=0.0)`, `low=1`, `low=0.0, high=1.0`);
NaN and infinity lie in none. A value with a meaning of its own is a special value, stated in the
descriptor and allowed outside the range: `special={0.0: OFF}` (a period or limit of 0 turns the feature
off) or `special={0: CARD}` (0 stands for the value the model card gives). `physpose run NODE --help`
shows each parameter's range, choices and special values; tests/test_parameter_ranges.py holds every
node to this."""

from __future__ import annotations

import dataclasses
import fnmatch
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from physpose.errors import PhysposeError

__all__ = [
    "CARD",
    "OFF",
    "ParameterDescriptor",
    "ParameterError",
    "coerce_parameter",
    "describe_parameters",
    "load_params_file",
    "param",
    "params_file_names",
    "parse_assignment",
]

ParameterValue = bool | int | float | str | list[bool] | list[int] | list[float] | list[str]


class ParameterError(PhysposeError, ValueError):
    """A parameter value of the wrong type, outside its range or choices, an unknown parameter, parameters
    that do not fit together (raised by a node naming them), or an unreadable params file."""


OFF = "off"  # the meaning of a special value that turns a feature off (a period, a limit, a rate)
CARD = "the model card's value"  # ... that stands for the value the model (its card) was made with

Special = tuple[tuple[Any, str], ...]


@dataclass(frozen=True)
class ParameterDescriptor:
    """A parameter: its default (which gives its type), what it means, and for a number the range it must
    lie in (rclpy's FloatingPointRange / IntegerRange, with open ends as well), or for a string the values
    it may take. A special value (`0: off`, `0: the model card's value`) is allowed outside the range and
    carries its own meaning, stated here, so that no node gives 0 a meaning nobody wrote down."""

    name: str
    default: Any
    description: str
    low: float | None = None  # a number's (or each list item's) least value; None: unbounded below
    high: float | None = None  # its greatest; None: unbounded above
    low_open: bool = False  # low itself is outside the range (a rate > 0)
    high_open: bool = False
    special: Special = ()  # (value, meaning) pairs allowed whatever the range
    choices: tuple[str, ...] = ()  # a string's allowed values (empty: any string)

    @property
    def range_text(self) -> str:
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        left = "(" if self.low is None or self.low_open else "["
        right = ")" if self.high is None or self.high_open else "]"
        return f"{left}{lo}, {hi}{right}"

    @property
    def has_range(self) -> bool:
        return self.low is not None or self.high is not None

    @property
    def constraint_text(self) -> str:
        """The range, the choices and each special value's meaning, as `run --help` shows them."""
        parts = []
        if self.choices:
            parts.append(f"one of {', '.join(self.choices)}")
        if self.has_range:
            parts.append(f"within {self.range_text}")
        parts += [f"{value!r}: {meaning}" for value, meaning in self.special]
        return "; ".join(parts)

    @property
    def type_name(self) -> str:
        if isinstance(self.default, list):
            inner = type(self.default[0]).__name__ if self.default else "any"
            return f"list[{inner}]"
        return type(self.default).__name__

    def meaning(self, value: Any) -> str | None:
        """The meaning of a special value (None: an ordinary one)."""
        for special, meaning in self.special:
            if value == special and type(value) is type(special):
                return meaning
        return None


def param(
    default: Any,
    description: str,
    *,
    low: float | None = None,
    high: float | None = None,
    above: float | None = None,
    below: float | None = None,
    special: Mapping[Any, str] | None = None,
    choices: Iterable[str] | None = None,
) -> Any:
    """A field of a node's Params dataclass: its default, what it means, and for a number the range it must
    lie in: low/high inclusive, above/below exclusive (`above=0`: a rate); `special` maps values allowed
    outside the range to their meaning (`{0: OFF}`); `choices` lists a string's allowed values. Checked
    wherever a value comes from: a launch file before any process starts, `run -p`, a params file, the
    node itself."""
    if (low is not None and above is not None) or (high is not None and below is not None):
        raise TypeError("give low or above, high or below, not both")
    meta = {
        "description": description,
        "low": above if above is not None else low,
        "high": below if below is not None else high,
        "low_open": above is not None,
        "high_open": below is not None,
        "special": tuple((special or {}).items()),
        "choices": tuple(choices or ()),
    }
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def describe_parameters(params_class: type) -> list[ParameterDescriptor]:
    """The descriptors of a Params dataclass, without building a node (for --help and launch checks)."""
    found = []
    for f in dataclasses.fields(params_class):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            raise ParameterError(f"parameter {f.name} of {params_class.__name__} has no default")
        meta = f.metadata
        found.append(
            ParameterDescriptor(
                f.name,
                default,
                str(meta.get("description", "")),
                meta.get("low"),
                meta.get("high"),
                bool(meta.get("low_open", False)),
                bool(meta.get("high_open", False)),
                tuple(meta.get("special", ())),
                tuple(meta.get("choices", ())),
            )
        )
    return found


def _check_scalar(name: str, value: Any, like: Any) -> Any:
    if isinstance(like, bool):
        if isinstance(value, bool):
            return value
    elif isinstance(like, int):
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif isinstance(like, float):
        if isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
    elif isinstance(like, str):
        if isinstance(value, str):
            return value
        if isinstance(value, int | float) and not isinstance(value, bool):
            return str(value)  # `-p name:=007` reads as a number; a string was meant
    else:
        raise ParameterError(f"parameter {name}: unsupported default type {type(like).__name__}")
    raise ParameterError(f"parameter {name} expects {type(like).__name__}, got {value!r} ({type(value).__name__})")


def coerce_parameter(descriptor: ParameterDescriptor, value: Any) -> Any:
    """`value` converted to the descriptor's type (int → float allowed) and within its range, or
    ParameterError."""
    default = descriptor.default
    if isinstance(default, list):
        if not isinstance(value, list | tuple):
            raise ParameterError(f"parameter {descriptor.name} expects a list, got {value!r}")
        if not default:
            return list(value)
        items = [_check_scalar(f"{descriptor.name}[{i}]", v, default[0]) for i, v in enumerate(value)]
        for i, v in enumerate(items):
            _check_range(descriptor, v, f"{descriptor.name}[{i}]")
        return items
    out = _check_scalar(descriptor.name, value, default)
    _check_range(descriptor, out, descriptor.name)
    if descriptor.choices and out not in descriptor.choices and descriptor.meaning(out) is None:
        raise ParameterError(
            f"parameter {descriptor.name} must be one of {', '.join(descriptor.choices)}"
            + "".join(f" or {v!r} ({m})" for v, m in descriptor.special)
            + f", got {out!r}"
        )
    return out


def _check_range(descriptor: ParameterDescriptor, value: Any, label: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or descriptor.meaning(value) is not None:
        return
    lo, hi = descriptor.low, descriptor.high
    below = lo is not None and (value <= lo if descriptor.low_open else value < lo)
    above = hi is not None and (value >= hi if descriptor.high_open else value > hi)
    infinite = descriptor.has_range and not math.isfinite(value)  # NaN and ±inf lie in no range
    if below or above or infinite:
        specials = "".join(f" or {v!r} ({m})" for v, m in descriptor.special)
        raise ParameterError(
            f"parameter {label} must be within {descriptor.range_text}{specials}, got {value!r}"
            + (" (not a finite number)" if infinite else "")
        )


def parse_assignment(text: str) -> tuple[str, Any]:
    """`key:=value` with the value read as YAML, as `ros2 run -p` does."""
    if ":=" not in text:
        raise ParameterError(f"parameter assignment {text!r} must have the form key:=value")
    key, raw = text.split(":=", 1)
    if not key:
        raise ParameterError(f"parameter assignment {text!r} has no name")
    try:
        value = yaml.safe_load(raw) if raw != "" else ""
    except yaml.YAMLError as err:
        raise ParameterError(f"parameter {key}: cannot read value {raw!r}: {err}") from err
    return key, value


def _flatten(prefix: str, values: Mapping[str, Any], out: dict[str, Any]) -> None:
    for key, value in values.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            _flatten(f"{name}.", value, out)
        else:
            out[name] = value


def params_file_names(name: str, namespace: str) -> list[str]:
    """The names node `name` in `namespace` answers to in a params file: `/ns/name`, `ns/name`, `name`."""
    fqn = f"{namespace.rstrip('/')}/{name}" if namespace else f"/{name}"
    return [fqn, fqn.lstrip("/"), name]


def load_params_file(path: str | Path, node_names: Iterable[str]) -> dict[str, Any]:
    """Parameters for a node from a ROS 2 params YAML (`<node>: {ros__parameters: {...}}`, `/**` wildcards).

    node_names: the names the node answers to (its fully qualified name and its plain name).
    """
    path = Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        raise ParameterError(f"cannot read parameters file {path}: {err}") from err
    except RecursionError as err:  # PyYAML composes nested collections recursively
        raise ParameterError(f"cannot read parameters file {path}: nested too deeply") from err
    if document is None:
        return {}
    if not isinstance(document, Mapping):
        raise ParameterError(f"parameters file {path}: the top level must be a mapping of node names")
    names = list(node_names)
    found: dict[str, Any] = {}
    for pattern, section in document.items():
        if not any(fnmatch.fnmatchcase(n, str(pattern)) or str(pattern) in ("/**", "**") for n in names):
            continue
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ParameterError(f"parameters file {path}: section {pattern!r} needs a 'ros__parameters' mapping")
        params = section["ros__parameters"]
        if not isinstance(params, Mapping):
            raise ParameterError(f"parameters file {path}: {pattern}.ros__parameters must be a mapping")
        _flatten("", params, found)
    return found
