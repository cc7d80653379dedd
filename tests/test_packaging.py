"""The installed layout: everything under `physpose`, every package listed in pyproject.toml."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_pyproject_lists_every_package() -> None:
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "physpose").rglob("__init__.py")}
    found |= {
        "physpose.nodes." + ".".join(p.parent.relative_to(ROOT / "nodes").parts)
        for p in (ROOT / "nodes").rglob("__init__.py")
        if p.parent != ROOT / "nodes"
    }
    found.add("physpose.nodes")
    assert found == listed


def test_no_bare_top_level_modules() -> None:
    mapping = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]
    assert all(name.startswith("physpose") for name in mapping)


def test_package_xml_names_the_runtime_dependencies() -> None:
    text = (ROOT / "package.xml").read_text()
    assert '<package format="3">' in text and "<name>physpose</name>" in text
    assert "<build_type>ament_python</build_type>" in text
    for dep in ("eclipse-zenoh", "rosbags", "mcap", "mujoco", "onnxruntime", "depthai", "python3-serial"):
        assert f"<exec_depend>{dep}</exec_depend>" in text


def test_the_package_ships_py_typed() -> None:
    """PEP 561: type checkers of projects that use physpose read its annotations."""
    assert (ROOT / "physpose" / "py.typed").is_file()
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert "py.typed" in data["physpose"]


def _physpose_imports(path: Path) -> set[str]:
    import ast

    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("physpose"):
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("physpose")}
    return found


def test_storage_sits_below_the_runtime() -> None:
    """physpose.bag (storage) and physpose.interfaces (messages) import nothing of the runtime, the launch
    system or the replay above them; lockstep replay lives in physpose.replay, which may import both."""
    above = ("physpose.node", "physpose.bus", "physpose.launch", "physpose.replay", "physpose.cli", "physpose.nodes")
    for package in ("bag", "interfaces"):
        for path in (ROOT / "physpose" / package).rglob("*.py"):
            upward = {m for m in _physpose_imports(path) if m.startswith(above)}
            assert not upward, f"{path.relative_to(ROOT)} imports {sorted(upward)}"


def test_test_modules_have_unique_names() -> None:
    """pytest imports test modules by basename (rootdir-relative, no packages): two of a name break collection."""
    from collections import Counter

    names = Counter(p.name for p in (ROOT / "tests").rglob("test_*.py"))
    assert [n for n, k in names.items() if k > 1] == []
