"""Message definitions carried by bags, taught to the process's type store.

A foreign bag (a real ROS 2 recording) may hold types physpose does not ship. Their `ros2msg` or
`ros2idl` schema text is enough to register them, so such topics can be played, echoed and decoded.
Only names the store lacks are added; existing definitions are never replaced.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from rosbags.typesys import get_types_from_idl, get_types_from_msg

from physpose.bag.model import TopicInfo
from physpose.interfaces import typestore

__all__ = ["definition_types", "register_definitions"]


def definition_types(type_name: str, definition: str, encoding: str) -> dict[str, Any]:
    """The types (the named one and its dependencies) of a `ros2msg` or `ros2idl` schema text.

    Raises ValueError for another encoding; rosbags raises its own errors for a bad text.
    """
    if encoding == "ros2msg":
        return dict(get_types_from_msg(definition, type_name))
    if encoding != "ros2idl":
        raise ValueError(f"no {encoding or 'empty'!r} definitions")
    types: dict[str, Any] = {}
    separator = "=" * 80 + "\n"
    parts = definition.split(separator)[1:] if separator in definition else [definition]
    for part in parts:
        text = part.split("\n", 1)[1] if part.startswith("IDL: ") else part
        types.update(get_types_from_idl(text))
    return types


def register_definitions(topics: Iterable[TopicInfo]) -> tuple[list[str], list[str]]:
    """Registers the unknown types of `topics`; returns (names added, problems as text)."""
    store = typestore()
    added: list[str] = []
    problems: list[str] = []
    for info in topics:
        if not info.type_name or info.type_name in store.types:
            continue
        if not info.msgdef or info.msgdef_encoding not in ("ros2msg", "ros2idl"):
            problems.append(f"{info.topic}: type {info.type_name} is unknown and the bag has no definition")
            continue
        try:
            types = definition_types(info.type_name, info.msgdef, info.msgdef_encoding)
            new = {name: fields for name, fields in types.items() if name not in store.types}
            store.register(new)
        except Exception as err:  # rosbags raises its own parser and typesys errors
            problems.append(f"{info.topic}: cannot use the bag's definition of {info.type_name}: {err}")
            continue
        added.extend(sorted(new))
    return added, problems
