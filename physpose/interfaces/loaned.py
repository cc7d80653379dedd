"""Where a loanable message's CDR goes in a loaned buffer, so that its big array is written in place.

A type is loanable when its last field is a sequence of a primitive of at most 4 bytes (sensor_msgs Image and
CompressedImage, physpose OpticalFlow): its CDR is then a small prefix (the encapsulation header, the other
fields, the sequence's length) followed by the array's elements, with nothing after them. A loan reserves
`reserve` bytes for the prefix and puts the array right after; at publish the prefix is serialised (the message
with an empty array, its length patched) straight into the buffer, just before the array
(physpose.interfaces.flatcdr.write_prefix), so the whole CDR is one contiguous slice of the buffer and the
array was never copied. CDR aligns relative to the message's start, and the elements follow a 4-byte length,
so they are aligned whatever the prefix's length.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from physpose.interfaces.typestore import InterfaceError, msg_class, typestore

__all__ = ["RESERVE", "LoanLayout", "loan_layout"]

RESERVE = 512  # bytes kept for the prefix: the header's frame_id, an encoding or format string, a few numbers
_PRIMITIVES = {
    "uint8": "u1",
    "int8": "i1",
    "byte": "u1",
    "char": "u1",
    "uint16": "<u2",
    "int16": "<i2",
    "uint32": "<u4",
    "int32": "<i4",
    "float32": "<f4",
}
_NUMPY = {**_PRIMITIVES, "bool": "?", "int64": "<i8", "uint64": "<u8", "float64": "<f8"}  # rosbags' array dtypes


@dataclass(frozen=True)
class LoanLayout:
    type_name: str
    field: str  # the last field, the array written in place
    dtype: np.dtype[Any]
    reserve: int = RESERVE
    element: str = ""  # the array's ROS type (uint8, float32, ...)

    def array_offset(self) -> int:
        return self.reserve

    def buffer_bytes(self, count: int) -> int:
        return self.reserve + count * self.dtype.itemsize

    def new_message(self, array: Any) -> Any:
        """A message of this type with every other field at its zero value and `array` as its last field."""
        return _blank(self.type_name, self.field, array)


@cache
def loan_layout(type_name: str) -> LoanLayout | None:
    """The layout of a loanable type, or None when its last field is not a primitive sequence of <= 4 bytes."""
    try:
        fields = typestore().fielddefs[type_name][1]
    except KeyError:
        return None
    if not fields:
        return None
    name, (node, spec) = fields[-1]
    if getattr(node, "name", "") != "SEQUENCE":
        return None
    spec_: Any = spec
    (inner_node, inner), _bound = spec_
    if getattr(inner_node, "name", "") != "BASE" or inner[0] not in _PRIMITIVES:
        return None
    return LoanLayout(type_name, name, np.dtype(_PRIMITIVES[inner[0]]), element=inner[0])


def _blank(type_name: str, field: str, array: Any) -> Any:
    """A message with every field at its zero value and `array` in `field`."""
    return _factory(type_name, field)(array)


@cache
def _factory(type_name: str, field: str = "") -> Any:
    """A function making `type_name` with zero fields (and its argument in `field`): the field walk done once."""
    cls = msg_class(type_name)
    makers = [
        (name, _zero_maker(node, spec)) for name, (node, spec) in typestore().fielddefs[type_name][1] if name != field
    ]

    def make(array: Any = None) -> Any:
        values = {name: maker() for name, maker in makers}
        if field:
            values[field] = array
        return cls(**values)

    return make


def _zero_maker(node: Any, spec: Any) -> Any:
    kind = getattr(node, "name", "")
    if kind == "BASE":
        base = spec[0]
        value = "" if base in ("string", "wstring") else (False if base == "bool" else (0.0 if "float" in base else 0))
        return lambda: value
    if kind == "NAME":
        return _factory(spec)
    if kind == "SEQUENCE":
        (inner_node, inner), _bound = spec
        if getattr(inner_node, "name", "") == "BASE" and inner[0] in _NUMPY:  # rosbags wants numpy arrays
            dtype = np.dtype(_NUMPY[inner[0]])
            return lambda: np.empty(0, dtype)
        return list
    if kind == "ARRAY":
        (inner_node, inner), length = spec
        if getattr(inner_node, "name", "") == "BASE" and inner[0] in _NUMPY:
            dtype = np.dtype(_NUMPY[inner[0]])
            return lambda: np.zeros(length, dtype)
        inner_maker = _zero_maker(inner_node, inner)
        return lambda: [inner_maker() for _ in range(length)]
    raise InterfaceError(f"cannot make a zero value of {kind} {spec}")
