"""The one type store of the process, and CDR (de)serialization through it."""

from __future__ import annotations

import ctypes
import struct
from collections.abc import Callable
from functools import cache
from struct import pack_into
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from physpose.errors import PhysposeError
from physpose.resources import share_dir

__all__ = [
    "InterfaceError",
    "MessageType",
    "dds_type_name",
    "deserialize",
    "msg_class",
    "msgdef",
    "serialize",
    "serialize_into",
    "serialized_size",
    "type_hash",
    "type_name",
    "type_name_of",
    "typestore",
]

CUSTOM_PACKAGE = "physpose_msgs"
EXTERNAL_FOLDER = "external"  # msgs/external/<package>/<Name>.msg

# A message class of the type store (a dataclass with a `__msgtype__` attribute) or its name.
MessageType = type | str


class InterfaceError(PhysposeError):
    """An unknown message type, or bytes that are not a valid message of the expected type."""


@cache
def typestore() -> Typestore:
    """ROS 2 Jazzy's standard types, the physpose_msgs types defined in msgs/, and the other packages' types
    that physpose publishes for ROS 2 consumers (msgs/external/<package>/<Name>.msg, upstream verbatim)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    folder = share_dir() / "msgs"
    for path in sorted(folder.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{CUSTOM_PACKAGE}/msg/{path.stem}"))
    for path in sorted(folder.glob(f"{EXTERNAL_FOLDER}/*/*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{path.parent.name}/msg/{path.stem}"))
    store.register(types)
    return store


def type_name(msg_type: MessageType) -> str:
    """The canonical `pkg/msg/Name` of a message class or of a name (`pkg/Name` is accepted)."""
    if isinstance(msg_type, type):
        name = getattr(msg_type, "__msgtype__", None)
        if not isinstance(name, str):
            raise InterfaceError(f"{msg_type!r} is not a message class")
    else:
        name = msg_type
    parts = name.split("/")
    if len(parts) == 2:
        name = f"{parts[0]}/msg/{parts[1]}"
    if name not in typestore().types:
        raise InterfaceError(f"unknown message type {msg_type!r}")
    return name


def type_name_of(msg: object) -> str:
    """The `pkg/msg/Name` of a message instance."""
    name = getattr(msg, "__msgtype__", None)
    if not isinstance(name, str):
        raise InterfaceError(f"{type(msg).__name__} object is not a ROS message")
    return name


def msg_class(msg_type: MessageType) -> type:
    """The dataclass of a message type."""
    cls: type = typestore().types[type_name(msg_type)]
    return cls


@cache
def type_hash(msg_type: str) -> str:
    """The REP-2016 type hash (`RIHS01_<sha256>`), as rmw_zenoh puts it into key expressions."""
    return str(typestore().hash_rihs01(type_name(msg_type)))


def dds_type_name(msg_type: str) -> str:
    """`pkg::msg::dds_::Name_`, the DDS-mangled name ROS 2 middlewares use."""
    pkg, kind, name = type_name(msg_type).split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


@cache
def msgdef(msg_type: str) -> str:
    """The full ros2msg definition text with dependencies, as MCAP `ros2msg` schemas carry it."""
    text, _ = typestore().generate_msgdef(type_name(msg_type), ros_version=2)
    return str(text)


# CPython's documented way to build a bytes object in place: PyBytes_FromStringAndSize(NULL, n) returns
# an uninitialized object that its creator may fill before sharing it. Zenoh keeps a reference to a
# bytes payload but copies a bytearray, so this saves a full copy of every large message published.
_new_bytes = ctypes.pythonapi.PyBytes_FromStringAndSize
_new_bytes.restype = ctypes.py_object
_new_bytes.argtypes = [ctypes.c_void_p, ctypes.c_ssize_t]
_bytes_address = ctypes.pythonapi.PyBytes_AsString
_bytes_address.restype = ctypes.c_void_p
_bytes_address.argtypes = [ctypes.py_object]


def serialize(msg: object, msg_type: str | None = None) -> bytes:
    """CDR bytes (little endian, with the encapsulation header) of a message."""
    name = msg_type or type_name_of(msg)
    fast = _flat_serializer(name)
    if fast is not None and (data := fast(msg)) is not None:  # a flat loanable type, its array a numpy array
        return data
    store = typestore()
    try:
        msgdef = store.get_msgdef(name)
        size = 4 + msgdef.getsize_cdr(0, msg, store)
        out: bytes = _new_bytes(None, size)
        address = _bytes_address(out)
        ctypes.memset(address, 0, size)  # alignment padding must be zeros: identical inputs, identical bytes
        view = memoryview((ctypes.c_char * size).from_address(address)).cast("B")
        pack_into("BB", view, 0, 0, 1)
        end = msgdef.serialize_cdr_le(view[4:], 0, msg, store)
        view.release()
    except Exception as err:  # rosbags raises several types for a malformed object
        raise InterfaceError(f"cannot serialize {type(msg).__name__} as {name}: {err}") from err
    if end + 4 != size:
        raise InterfaceError(f"serializing {name} wrote {end + 4} of {size} bytes")
    return out


def serialized_size(msg: object, msg_type: str | None = None) -> int:
    """Bytes of `msg`'s CDR with the encapsulation header."""
    name = msg_type or type_name_of(msg)
    store = typestore()
    try:
        return 4 + int(store.get_msgdef(name).getsize_cdr(0, msg, store))
    except Exception as err:
        raise InterfaceError(f"cannot serialize {type(msg).__name__} as {name}: {err}") from err


def serialize_into(out: Any, msg: object, msg_type: str | None = None) -> int:
    """Writes `msg`'s CDR (with the encapsulation header) at the start of `out`, a writable uint8 numpy array of
    at least serialized_size bytes (a loan in shared memory); returns the bytes written. The first 64 KiB are
    zeroed first, so the padding of small messages is zeros as `serialize` makes it; past that, the padding
    between the fields of a big message keeps whatever the buffer held (receivers never read it)."""
    name = msg_type or type_name_of(msg)
    store = typestore()
    try:
        msgdef = store.get_msgdef(name)
        size = 4 + msgdef.getsize_cdr(0, msg, store)
        if len(out) < size:
            raise ValueError(f"needs {size} bytes, the buffer has {len(out)}")
        ctypes.memset(out.ctypes.data, 0, min(size, 1 << 16))
        view = memoryview(out)[:size]
        pack_into("BB", view, 0, 0, 1)
        end = msgdef.serialize_cdr_le(view[4:], 0, msg, store)
        view.release()
    except Exception as err:
        raise InterfaceError(f"cannot serialize {type(msg).__name__} as {name}: {err}") from err
    if end + 4 != size:
        raise InterfaceError(f"serializing {name} wrote {end + 4} of {size} bytes")
    return int(size)


_flat: Any = None  # physpose.interfaces.flatcdr, imported on first use (it is generated from this type store)


def _flatcdr() -> Any:
    global _flat
    if _flat is None:
        from physpose.interfaces import flatcdr

        _flat = flatcdr
    return _flat


def _flat_decoder(msg_type: str) -> Callable[[memoryview], Any] | None:
    """flatcdr's decoder of a flat loanable type, or None."""
    decoder: Callable[[memoryview], Any] | None = _flatcdr().flat_decoder(msg_type)
    return decoder


def _flat_serializer(msg_type: str) -> Callable[[Any], bytes | None] | None:
    """flatcdr's serializer of a flat loanable type, or None."""
    serializer: Callable[[Any], bytes | None] | None = _flatcdr().flat_serializer(msg_type)
    return serializer


def deserialize(data: bytes | bytearray | memoryview, msg_type: str) -> Any:
    """A message from CDR bytes; raises InterfaceError on malformed data, never anything else."""
    view = memoryview(data)
    decoder = _flat_decoder(msg_type)
    if decoder is not None and len(view) >= 4 and view[0] == 0 and view[1] == 1:  # little-endian CDR
        try:
            return decoder(view)
        except (struct.error, ValueError, UnicodeDecodeError, IndexError) as err:
            raise InterfaceError(f"malformed {msg_type} ({len(data)} bytes): {err}") from err
    try:
        # a memoryview makes rosbags return numpy views onto `data` instead of copies
        return typestore().deserialize_cdr(view, msg_type)
    except Exception as err:  # truncated or garbage bytes surface as struct/index/value errors
        raise InterfaceError(f"malformed {msg_type} ({len(data)} bytes): {err}") from err
