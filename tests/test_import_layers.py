"""The import graph of the physpose package, read statically: no module imports itself back through others,
and no package imports one of a higher layer.

Every import counts: at the top of a module, inside a function, and under `if TYPE_CHECKING:` (a cycle that
only type checking sees is still a cycle of knowledge, and a function-level import does not make one go
away). A lower module that needs something of a higher one names it as a Protocol instead.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from functools import cache
from pathlib import Path

import physpose

ROOT = Path(physpose.__file__).resolve().parent

# From the bottom up: a package may import its own layer and those below it, never one above.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("physpose", "errors", "resources", "names", "qos", "cards"),  # foundations
    ("interfaces",),  # message types and CDR
    ("bus", "bag", "serial_bridge", "calibration"),  # transport, storage, camera geometry
    ("node", "launch", "replay", "testing"),  # the node runtime
    ("camera", "flow", "humanoid", "keypoints"),  # sensors and features
    ("policies", "sim", "forecasting", "trajectories", "egopose", "simpoe"),  # policies and simulation
    ("evaluation", "training", "viewer", "cli", "fuzz", "__main__"),  # outputs and tools
)


def _module_name(path: Path) -> str:
    parts = ["physpose", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@cache
def _modules() -> dict[str, Path]:
    return {_module_name(path): path for path in sorted(ROOT.rglob("*.py"))}


def _target(name: str) -> str | None:
    """The physpose module an import of `name` loads: the longest prefix of it that is a module."""
    modules = _modules()
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def _imports(module: str, path: Path) -> Iterator[str]:
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            # `from a import b` loads a.b when b is a submodule, else a
            names = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in _modules() else base for alias in node.names]
        else:
            continue
        for name in names:
            if name == "physpose" or name.startswith("physpose."):
                target = _target(name)
                if target is not None and target != module:
                    yield target


@cache
def _graph() -> dict[str, frozenset[str]]:
    return {module: frozenset(_imports(module, path)) for module, path in _modules().items()}


def _cycles(graph: dict[str, frozenset[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm, iteratively)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    found.append(sorted(component))
    return found


def _path_around(component: list[str], graph: dict[str, frozenset[str]]) -> str:
    """One cycle through the component's first module, as `a -> b -> a` (breadth first: the shortest)."""
    members, start = set(component), component[0]
    came_from: dict[str, str] = {}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for child in sorted(graph[node] & members):
                if child == start:
                    path = [node]
                    while path[-1] != start:
                        path.append(came_from[path[-1]])
                    return " -> ".join([*reversed(path), start])
                if child not in came_from:
                    came_from[child] = node
                    following.append(child)
        frontier = following
    return " <-> ".join(component)


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def test_the_graph_sees_the_imports_it_must() -> None:
    graph = _graph()
    assert "physpose.bus.bus" in graph["physpose.bus"]  # from physpose.bus.bus import ... (a package's own)
    assert "physpose.bus.router" in graph["physpose.bus.publisher"]
    assert "physpose.interfaces" in graph["physpose.bus.same_host"]  # from physpose.interfaces import type_hash
    assert "physpose.launch.actions" in graph["physpose.launch.parser"]
    cycle = {"a": frozenset({"b"}), "b": frozenset({"c"}), "c": frozenset({"a"}), "d": frozenset({"a"})}
    assert _cycles(cycle) == [["a", "b", "c"]]
    assert _path_around(["a", "b", "c"], cycle) == "a -> b -> c -> a"


def test_no_module_imports_itself_back() -> None:
    graph = _graph()
    cycles = [_path_around(component, graph) for component in _cycles(graph)]
    assert not cycles, "import cycles (move what both need below them, or name it as a Protocol):\n" + "\n".join(cycles)


def test_no_package_imports_a_higher_layer() -> None:
    layer = {package: n for n, packages in enumerate(LAYERS) for package in packages}
    graph = _graph()
    unplaced = sorted({_package(module) for module in graph} - set(layer))
    assert not unplaced, f"packages in no layer (add them to LAYERS in {Path(__file__).name}): {unplaced}"
    upward = sorted(
        f"{module} ({_package(module)}, layer {layer[_package(module)]}) imports {target} "
        f"({_package(target)}, layer {layer[_package(target)]})"
        for module, targets in graph.items()
        for target in targets
        if layer[_package(target)] > layer[_package(module)]
    )
    assert not upward, "imports from a lower layer to a higher one:\n" + "\n".join(upward)
