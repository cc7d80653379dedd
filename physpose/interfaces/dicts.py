"""Messages to and from plain dicts (YAML for `topic echo` and `topic pub`), by the type's field definitions."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from rosbags.typesys.base import Nodetype  # type: ignore[attr-defined]

from physpose.interfaces.typestore import InterfaceError, msg_class, type_name, typestore

__all__ = ["message_from_dict", "message_to_dict"]

_DTYPES = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}


def _default(node: tuple[Any, Any]) -> Any:
    kind, detail = node
    if kind is Nodetype.BASE:
        return "" if detail[0] in ("string", "wstring") else _DTYPES[detail[0]](0).item()
    if kind is Nodetype.NAME:
        return message_from_dict(detail, {})
    inner, length = detail
    if inner[0] is Nodetype.BASE and inner[1][0] in _DTYPES:
        return np.zeros(length if kind is Nodetype.ARRAY else 0, dtype=_DTYPES[inner[1][0]])
    return [_default(inner) for _ in range(length if kind is Nodetype.ARRAY else 0)]


def _value(node: tuple[Any, Any], value: Any, where: str) -> Any:
    kind, detail = node
    if kind is Nodetype.BASE:
        base = detail[0]
        if base in ("string", "wstring"):
            if not isinstance(value, str):
                raise InterfaceError(f"{where} must be a string, not {value!r}")
            if detail[1] and len(value) > detail[1]:
                raise InterfaceError(
                    f"{where} must be at most {detail[1]} characters ({base}<={detail[1]}), not {len(value)}"
                )
            return value
        if base == "bool":
            if not isinstance(value, bool):
                raise InterfaceError(f"{where} must be true or false, not {value!r}")
            return value
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise InterfaceError(f"{where} must be a number, not {value!r}")
        if base.startswith(("int", "uint")) or base in ("byte", "char"):
            if isinstance(value, float) and not value.is_integer():
                raise InterfaceError(f"{where} must be an integer, not {value!r}")
            limits = np.iinfo(_DTYPES[base])
            if not limits.min <= value <= limits.max:
                raise InterfaceError(
                    f"{where} must be an integer in [{limits.min}, {limits.max}] ({base}), not {value!r}"
                )
            return int(value)
        if base == "float32" and math.isfinite(value) and abs(value) > float(np.finfo(np.float32).max):
            raise InterfaceError(f"{where} is out of the range of a float32, not {value!r}")
        return float(value)
    if kind is Nodetype.NAME:
        if not isinstance(value, Mapping):
            raise InterfaceError(f"{where} must be a mapping of {detail}'s fields, not {value!r}")
        return message_from_dict(detail, value, where)
    inner, length = detail
    if not isinstance(value, list | tuple | np.ndarray):
        raise InterfaceError(f"{where} must be a list, not {value!r}")
    if kind is Nodetype.ARRAY and len(value) != length:
        raise InterfaceError(f"{where} must have {length} elements, not {len(value)}")
    if kind is Nodetype.SEQUENCE and length and len(value) > length:
        raise InterfaceError(f"{where} must have at most {length} elements, not {len(value)}")
    items = [_value(inner, v, f"{where}[{i}]") for i, v in enumerate(value)]
    if inner[0] is Nodetype.BASE and inner[1][0] in _DTYPES:
        return np.array(items, dtype=_DTYPES[inner[1][0]])
    return items


def message_from_dict(msg_type: str, data: Mapping[str, Any], where: str = "") -> Any:
    """A message of `msg_type` with the fields in `data`; missing fields take their zero values."""
    name = type_name(msg_type)
    _, fields = typestore().fielddefs[name]
    known = {f for f, _ in fields}
    unknown = set(data) - known
    if unknown:
        raise InterfaceError(f"{where or name}: no field {', '.join(sorted(unknown))} (fields: {', '.join(known)})")
    values = {}
    for field, node in fields:
        path = f"{where}.{field}" if where else field
        values[field] = _value(node, data[field], path) if field in data else _default(node)
    return msg_class(name)(**values)


def message_to_dict(msg: Any, max_items: int | None = 16) -> Any:
    """Plain data for YAML; arrays longer than `max_items` are summarized (None keeps them whole)."""
    if hasattr(msg, "__msgtype__"):
        return {f: message_to_dict(getattr(msg, f), max_items) for f in msg.__dataclass_fields__ if f != "__msgtype__"}
    if isinstance(msg, np.ndarray):
        if max_items is not None and msg.size > max_items:
            head = ", ".join(str(v) for v in msg.reshape(-1)[:max_items].tolist())
            return f"<{msg.dtype}[{msg.size}]: {head}, ...>"
        return msg.tolist()
    if isinstance(msg, list):
        if max_items is not None and len(msg) > max_items:
            return [message_to_dict(m, max_items) for m in msg[:max_items]] + [f"... ({len(msg)} items)"]
        return [message_to_dict(m, max_items) for m in msg]
    return msg
