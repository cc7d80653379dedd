"""Which node classes exist: entry points of group `physpose.nodes` (name = executable, dist = package)."""

from __future__ import annotations

import os
import sys
from importlib.metadata import EntryPoint, entry_points

from physpose.errors import PhysposeError
from physpose.node.node import Node

__all__ = ["NodeNotFoundError", "available_nodes", "load_node_class"]

GROUP = "physpose.nodes"


class NodeNotFoundError(PhysposeError, LookupError):
    """No installed package provides that executable."""


# Reading every installed distribution's metadata takes tens of milliseconds, and a launch file asks once per
# node. The scan is kept until sys.path or one of its folders changes (installing a package touches its
# site-packages folder).
_scanned: tuple[tuple[tuple[str, int], ...], dict[tuple[str, str], EntryPoint]] | None = None


def _path_state() -> tuple[tuple[str, int], ...]:
    state = []
    for entry in sys.path:
        try:
            state.append((entry, os.stat(entry or ".").st_mtime_ns))
        except OSError:
            state.append((entry, -1))
    return tuple(state)


def available_nodes() -> dict[tuple[str, str], EntryPoint]:
    """(package, executable) → entry point, for every installed node."""
    global _scanned
    state = _path_state()
    if _scanned is None or _scanned[0] != state:
        found = {}
        for ep in entry_points(group=GROUP):
            pkg = ep.dist.name if ep.dist is not None else "physpose"
            found[(pkg, ep.name)] = ep
        _scanned = (state, found)
    return dict(_scanned[1])


def load_node_class(pkg: str, executable: str) -> type[Node]:
    nodes = available_nodes()
    ep = nodes.get((pkg, executable))
    if ep is None:
        known = ", ".join(sorted(e for p, e in nodes if p == pkg)) or "none"
        raise NodeNotFoundError(f"package {pkg!r} has no node {executable!r} (it has: {known})")
    cls = ep.load()
    if not (isinstance(cls, type) and issubclass(cls, Node)):
        raise NodeNotFoundError(f"{pkg}/{executable} ({ep.value}) is not a Node subclass")
    return cls
