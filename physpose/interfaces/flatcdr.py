"""Fast CDR for the loanable types (Image, CompressedImage, OpticalFlow, ...): a decoder and a prefix encoder
generated once per type, as rosbags generates its own, but with the nested messages inlined and runs of
numbers read by one struct call. They give the same messages and bytes as rosbags (tests/test_flatcdr.py
checks both ways) in about a third of the time, which is most of a small message's cost on the bus.

A type qualifies when it is "flat and loanable": its last field is a sequence of a primitive of at most 4
bytes, and every other field is a number, a bool, a string or a nested message of such fields (no other
sequences or arrays). Other types, and big-endian CDR, keep rosbags' code.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from functools import cache
from typing import Any

import numpy as np

from physpose.interfaces.loaned import LoanLayout, loan_layout
from physpose.interfaces.typestore import InterfaceError, msg_class, typestore

__all__ = ["flat_decoder", "flat_prefix_encoder", "flat_serializer", "write_prefix"]

_FORMATS = {
    "bool": "?",
    "int8": "b",
    "uint8": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "int64": "q",
    "uint64": "Q",
    "float32": "f",
    "float64": "d",
}

# A flat type as a tree: ("msg", cls, [children]) | ("num", fmt) | ("str",) ; its last field apart
_Tree = tuple[Any, ...]


def _tree(type_name: str, fields: Any = None, depth: int = 0) -> _Tree | None:
    """`type_name` (or just its `fields`) as a tree of numbers, strings and nested messages; None if not flat."""
    if depth > 8:
        return None
    children: list[_Tree] = []
    walk: Any = typestore().fielddefs[type_name][1] if fields is None else fields
    for _name, (node, spec) in walk:
        kind = getattr(node, "name", "")
        if kind == "BASE" and spec[0] in _FORMATS:
            children.append(("num", _FORMATS[spec[0]]))
        elif kind == "BASE" and spec[0] == "string" and not spec[1]:
            children.append(("str",))
        elif kind == "NAME":
            child = _tree(spec, None, depth + 1)
            if child is None:
                return None
            children.append(child)
        else:
            return None
    return ("msg", msg_class(type_name), children)


def _split(type_name: str) -> tuple[_Tree, str, str] | None:
    """The tree of every field but the last, the last field's name and its numpy dtype; None if not flat."""
    layout = loan_layout(type_name)
    if layout is None or layout.element == "byte":  # rosbags reads byte[] as int8, a loan fills uint8
        return None
    tree = _tree(type_name, typestore().fielddefs[type_name][1][:-1])
    return None if tree is None else (tree, layout.field, layout.dtype.str)


class _Writer:
    """Python source, with a running alignment known at generation time (as rosbags tracks it)."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.known = 8  # pos is a multiple of this here
        self.consts: dict[str, Any] = {}
        self._n = 0

    def name(self, prefix: str) -> str:
        self._n += 1
        return f"{prefix}{self._n}"

    def align(self, size: int, indent: str = "    ") -> None:
        if size > 1 and self.known < size:
            self.lines.append(f"{indent}pos = (pos + {size - 1}) & -{size}")
        self.known = size


def _runs(children: list[_Tree]) -> list[list[_Tree] | _Tree]:
    """Consecutive numbers of non-increasing size (no padding between them) grouped together."""
    out: list[list[_Tree] | _Tree] = []
    for child in children:
        if child[0] == "num":
            last = out[-1] if out and isinstance(out[-1], list) else None
            if last is not None and struct.calcsize("<" + child[1]) <= struct.calcsize("<" + last[-1][1]):
                last.append(child)
                continue
            out.append([child])
        else:
            out.append(child)
    return out


def _decode_tree(w: _Writer, tree: _Tree) -> str:
    """Emits the reading of `tree` at `pos` of `b`; returns the expression that builds it."""
    args = []
    for item in _runs(tree[2]):
        if isinstance(item, list):
            fmt = "<" + "".join(c[1] for c in item)
            w.align(struct.calcsize("<" + item[0][1]))
            unpack = w.name("u")
            w.consts[unpack] = struct.Struct(fmt).unpack_from
            names = [w.name("v") for _ in item]
            w.lines.append(f"    {', '.join(names)}{',' if len(names) == 1 else ''} = {unpack}(b, pos)")
            w.lines.append(f"    pos += {struct.calcsize(fmt)}")
            w.known = struct.calcsize("<" + item[-1][1])
            args += names
        elif item[0] == "str":
            w.align(4)
            var = w.name("s")
            w.lines += [
                "    n = U32(b, pos)[0]",
                "    end = pos + 4 + n",
                "    if n < 1 or end > len(b) or b[end - 1] != 0:",
                "        raise ValueError(f'invalid string of {n} bytes at offset {pos}')",
                f"    {var} = str(b[pos + 4 : end - 1], 'utf-8')",
                "    pos = end",
            ]
            w.known = 1
            args.append(var)
        else:
            args.append(_decode_tree(w, item))
    cls = w.name("C")
    w.consts[cls] = tree[1]
    return f"{cls}({', '.join(args)})"


@cache
def flat_decoder(type_name: str) -> Callable[[memoryview], Any] | None:
    """A function from little-endian CDR (with its encapsulation header, as a memoryview) to the message, its
    last array a read-only numpy view of the buffer; raises ValueError/struct.error/UnicodeDecodeError on
    malformed data. None when the type is not flat and loanable."""
    split = _split(type_name)
    if split is None:
        return None
    tree, _field, dtype = split
    w = _Writer()
    body = _decode_tree(w, tree)  # every field but the last: the message is built after the array
    itemsize = np.dtype(dtype).itemsize
    limit = int(getattr(typestore(), "max_sequence_length", 1 << 32))
    w.align(4)
    w.lines += [
        "    count = U32(b, pos)[0]",
        "    pos += 4",
        f"    if pos + count * {itemsize} > len(b) or count > {limit}:",
        "        raise ValueError(f'invalid sequence length {count} at offset {pos}')",
        "    array = frombuffer(b, DTYPE, count, pos)",
        f"    pos += count * {itemsize}",  # bytes after the end are ignored, as rclpy ignores them
    ]
    # the constructor call takes the array as its last argument
    assert body.endswith(")")
    call = body[:-1] + (", array)" if not body.endswith("()") else "array)")
    source = "def decode(data):\n    b = data[4:]\n    pos = 0\n" + "\n".join(w.lines) + f"\n    return {call}\n"
    namespace: dict[str, Any] = {
        "U32": struct.Struct("<I").unpack_from,
        "frombuffer": np.frombuffer,
        "DTYPE": np.dtype(dtype),
        **w.consts,
    }
    exec(compile(source, f"<flatcdr decode {type_name}>", "exec"), namespace)  # our own generated source
    decode: Callable[[memoryview], Any] = namespace["decode"]
    return decode


def _encode_tree(w: _Writer, tree: _Tree, obj: str) -> None:
    """Emits the writing of the fields of `tree` (the object in expression `obj`) at `pos` of `out`."""
    fields = [f for f in tree[1].__dataclass_fields__]
    for name, item in zip(fields, tree[2], strict=False):
        ref = f"{obj}.{name}"
        if item[0] == "num":
            size = struct.calcsize("<" + item[1])
            w.align(size)
            pack = w.name("p")
            w.consts[pack] = struct.Struct("<" + item[1]).pack_into
            w.lines += [f"    {pack}(body, pos, {ref})", f"    pos += {size}"]
            w.known = size
        elif item[0] == "str":
            w.align(4)
            w.lines += [
                f"    s = {ref}.encode()",
                "    n = len(s)",
                "    P32(body, pos, n + 1)",
                "    body[pos + 4 : pos + 4 + n] = s",
                "    pos += 5 + n",
            ]
            w.known = 1
        else:
            var = w.name("m")
            w.lines.append(f"    {var} = {ref}")
            _encode_tree(w, item, var)


@cache
def flat_prefix_encoder(type_name: str) -> Callable[[Any, int], bytearray] | None:
    """A function (message, count) → the CDR of the message up to the first element of its last field (the
    encapsulation header, the other fields, the padding as zeros, and `count` as the sequence's length): what
    rosbags gives for the message with an empty last field, the length patched. None when not flat."""
    split = _split(type_name)
    if split is None:
        return None
    tree, _field, _dtype = split
    w = _Writer()
    _encode_tree(w, tree, "msg")
    w.align(4)
    w.lines += ["    P32(body, pos, count)", "    pos += 4"]
    source = (
        "def encode(msg, count):\n    out = bytearray(SCRATCH)\n    body = memoryview(out)[4:]\n    pos = 0\n"
        + "\n".join(w.lines)
        + "\n    out[1] = 1\n    body.release()\n    del out[pos + 4 :]\n    return out\n"
    )
    namespace: dict[str, Any] = {"P32": struct.Struct("<I").pack_into, "SCRATCH": 4096, **w.consts}
    exec(compile(source, f"<flatcdr encode {type_name}>", "exec"), namespace)  # our own generated source
    encode_raw: Callable[[Any, int], bytearray] = namespace["encode"]

    def encode(msg: Any, count: int) -> bytearray:
        try:
            return encode_raw(msg, count)
        except (struct.error, AttributeError, TypeError, ValueError, IndexError) as err:
            raise InterfaceError(f"cannot serialize {type(msg).__name__} as {type_name}: {err}") from err

    return encode


@cache
def flat_serializer(type_name: str) -> Callable[[Any], bytes | None] | None:
    """A function from a message to its whole CDR (rosbags' bytes: the prefix, then the array's, with no zeroing
    pass over the array's bytes first), or to None when its last field is not a 1-D numpy array of the
    field's dtype (rosbags then takes it). None when the type is not flat."""
    split = _split(type_name)
    encode = flat_prefix_encoder(type_name)
    if split is None or encode is None:
        return None
    _, field, dtype_name = split
    dtype = np.dtype(dtype_name)

    def serialize(msg: Any) -> bytes | None:
        array = getattr(msg, field, None)
        if type(array) is not np.ndarray or array.dtype != dtype or array.ndim != 1:
            return None
        if not array.flags.c_contiguous:
            array = np.ascontiguousarray(array)
        return b"".join((encode(msg, len(array)), array.data))  # one copy of the array, no zeroing pass

    return serialize


def write_prefix(out: Any, msg: Any, layout: LoanLayout, count: int) -> int:
    """Writes the CDR of `msg` up to the first element of its last field (for `count` elements) into `out`, a
    writable uint8 array (a loan), so that it ends right where the array begins (`layout.array_offset()`);
    returns where it starts. `msg`'s last field must already be empty (the loan's array taken out of it).
    Flat types go through the generated encoder, the others through rosbags: the same bytes."""
    encode = flat_prefix_encoder(layout.type_name)
    if encode is not None:
        head = encode(msg, count)
        _check_reserve(layout, len(head))
        with memoryview(out) as whole:
            whole[layout.reserve - len(head) : layout.reserve] = head
        return layout.reserve - len(head)
    store = typestore()
    try:
        msgdef = store.get_msgdef(layout.type_name)
        size = 4 + msgdef.getsize_cdr(0, msg, store)
    except Exception as err:  # rosbags raises several types for a malformed object
        raise InterfaceError(f"cannot serialize {type(msg).__name__} as {layout.type_name}: {err}") from err
    _check_reserve(layout, size)
    start = layout.reserve - size
    view = memoryview(out)[start : layout.reserve]
    view[:] = bytes(size)  # padding must be zeros, as `serialize` makes it
    view[1] = 1  # the encapsulation header: CDR little endian
    try:
        end = msgdef.serialize_cdr_le(view[4:], 0, msg, store)
    except Exception as err:
        raise InterfaceError(f"cannot serialize {type(msg).__name__} as {layout.type_name}: {err}") from err
    finally:
        view.release()
    if end + 4 != size:
        raise InterfaceError(f"serializing {layout.type_name} wrote {end + 4} of {size} bytes")
    struct.pack_into("<I", out, layout.reserve - 4, count)
    return start


def _check_reserve(layout: LoanLayout, size: int) -> None:
    if size > layout.reserve:
        raise InterfaceError(
            f"{layout.type_name}: its fields before {layout.field} take {size} bytes of CDR, "
            f"more than a loan's {layout.reserve}"
        )
