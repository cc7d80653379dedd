"""The one type store of the process, and CDR (de)serialization through it."""

from __future__ import annotations

import struct
from collections.abc import Iterator, Mapping
from functools import cache
from importlib import import_module
from typing import Any, cast

from rosbags.interfaces import Msgdef, Nodetype
from rosbags.serde import SerdeError
from rosbags.serde.cdr import generate_deserialize_cdr, generate_getsize_cdr, generate_serialize_cdr
from rosbags.serde.ros1 import (
    generate_cdr_to_ros1,
    generate_deserialize_ros1,
    generate_getsize_ros1,
    generate_ros1_to_cdr,
    generate_serialize_ros1,
)
from rosbags.typesys import Stores, get_types_from_msg
from rosbags.typesys.base import normalize_fieldname
from rosbags.typesys.store import Typestore

import physpose.interfaces.messages as generated
from physpose.errors import PhysposeError
from physpose.resources import share_dir

__all__ = [
    "InterfaceError",
    "MessageType",
    "Ros2Typestore",
    "dds_type_name",
    "decode_cdr",
    "msg_class",
    "msgdef",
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


def _retyped(desc: Any, old: str, new: str) -> Any:
    """A field description with the primitive type `old` (also as array or sequence element) made `new`."""
    kind, rest = desc
    if kind == Nodetype.BASE:
        return (kind, (new, rest[1])) if rest[0] == old else desc
    if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        return (kind, (_retyped(rest[0], old, new), rest[1]))
    return desc


class _CharAsUint8(Mapping[str, Any]):
    """A type store's field definitions with `char` read as `uint8` (what ROS 2's type description says)."""

    def __init__(self, fielddefs: Mapping[str, Any]) -> None:
        self._fielddefs = fielddefs

    def __getitem__(self, typename: str) -> Any:
        consts, fields = self._fielddefs[typename]
        return consts, [(name, _retyped(desc, "char", "uint8")) for name, desc in fields]

    def __iter__(self) -> Iterator[str]:
        return iter(self._fielddefs)

    def __len__(self) -> int:
        return len(self._fielddefs)


class _HashView:
    fielddefs: Mapping[str, Any]


class Ros2Typestore(Typestore):
    """rosbags' type store with ROS 2's meaning of two primitive types (the definitions stay as written):

    - `byte` (an IDL octet) is 0-255 in CDR both ways, as in rclpy; rosbags reads and writes it as int8;
    - `char` is hashed as uint8 in RIHS01 type hashes, as ROS 2's type descriptions have it; rosbags hashes it
      as char, so that std_msgs/Char's hash was not ROS 2's.
    """

    def get_msgdef(self, typename: str) -> Msgdef[object]:
        if typename in self.cache:
            return self.cache[typename]
        fields = self.fielddefs[typename][1]
        entries = [(normalize_fieldname(name), _retyped(desc, "byte", "uint8")) for name, desc in fields]
        getsize_cdr, size_cdr = generate_getsize_cdr(entries, self)
        getsize_ros1, size_ros1 = generate_getsize_ros1(entries, self)
        self.cache[typename] = Msgdef(
            typename,
            entries,
            self.types[typename],
            size_cdr,
            getsize_cdr,
            generate_serialize_cdr(entries, self, "le"),
            generate_serialize_cdr(entries, self, "be"),
            generate_deserialize_cdr(entries, self, "le"),
            generate_deserialize_cdr(entries, self, "be"),
            size_ros1,
            getsize_ros1,
            generate_serialize_ros1(entries, self),
            generate_deserialize_ros1(entries, self),
            cast(Any, generate_ros1_to_cdr(entries, typename, self, copy=False)),
            cast(Any, generate_ros1_to_cdr(entries, typename, self, copy=True)),
            cast(Any, generate_cdr_to_ros1(entries, typename, self, copy=False)),
            cast(Any, generate_cdr_to_ros1(entries, typename, self, copy=True)),
        )
        return self.cache[typename]

    def hash_rihs01(self, typ: str) -> str:
        view = _HashView()
        view.fielddefs = _CharAsUint8(self.fielddefs)
        return str(Typestore.hash_rihs01(cast(Any, view), typ))


def decode_cdr(store: Typestore, data: bytes | bytearray | memoryview, typename: str) -> Any:
    """A message from CDR bytes (with the encapsulation header) through `store`. Bytes after the message's end
    are ignored, as rclpy ignores them (its serializer pads an empty float64 sequence to 8 bytes and reports
    a size up to 8 bytes past the content); rosbags refuses more than 3. Raises what rosbags raises."""
    view = memoryview(data)
    if len(view) < 4 or bytes(view[:2]) not in (b"\x00\x00", b"\x00\x01"):
        raise SerdeError("invalid or unsupported CDR encapsulation")
    msgdef = store.get_msgdef(typename)
    func = msgdef.deserialize_cdr_le if view[1] else msgdef.deserialize_cdr_be
    try:
        message, _ = func(view[4:], 0, msgdef.cls, store)
    except (struct.error, UnicodeDecodeError, ValueError) as exc:
        raise SerdeError(f"could not deserialize {typename!r}: {exc}") from exc
    return message


@cache
def typestore() -> Typestore:
    """ROS 2 Jazzy's standard types, the physpose_msgs types defined in msgs/, and the other packages' types
    that physpose publishes for ROS 2 consumers (msgs/external/<package>/<Name>.msg, upstream verbatim);
    `byte` and `char` as ROS 2 has them (see Ros2Typestore)."""
    store = Ros2Typestore(import_module(f"rosbags.typesys.stores.{Stores.ROS2_JAZZY.value}"))
    types: dict[str, Any] = {}
    folder = share_dir() / "msgs"
    for path in sorted(folder.glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{CUSTOM_PACKAGE}/msg/{path.stem}"))
    for path in sorted(folder.glob(f"{EXTERNAL_FOLDER}/*/*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{path.parent.name}/msg/{path.stem}"))
    store.register(types)
    _use_generated_classes(store)
    return store


def _use_generated_classes(store: Typestore) -> None:
    """The store decodes into physpose.interfaces.messages' typed classes (generated from the same msgs/);
    a definition that differs from the generated one is an InterfaceError naming the command that fixes it."""
    for name, fielddefs in generated.FIELDDEFS.items():
        if tuple(store.fielddefs.get(name, ())) != tuple(fielddefs):
            raise InterfaceError(
                f"physpose/interfaces/messages/ is stale for {name} (msgs/ changed): "
                "run python -m physpose.interfaces.generate"
            )
        store.types[name] = getattr(generated, name.replace("/", "__"))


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
