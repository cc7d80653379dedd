"""The docs say what the code does: docs/runtime.md's Python runs as written, and docs/architecture.md's table
names every package of physpose/, each in the layer tests/test_import_layers.py enforces."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

from test_import_layers import LAYERS

import physpose

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
_spec = importlib.util.spec_from_file_location("docs_layers", DOCS / "layers.py")
assert _spec is not None and _spec.loader is not None
_layers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_layers)
layers = _layers.layers  # docs/layers.py reads the table it draws the picture from

LAYER_NAMES = (  # LAYERS' order, bottom first, as architecture.md names them
    "foundations",
    "messages",
    "transport, storage",
    "node runtime",
    "sensors, features",
    "policy/simulation",
    "outputs and tools",
)


def python_blocks(markdown: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", markdown, re.M | re.S)


def test_the_runtime_page_examples_run_as_written(tmp_path: Path) -> None:
    blocks = python_blocks((DOCS / "runtime.md").read_text(encoding="utf-8"))
    assert len(blocks) >= 2, "docs/runtime.md lost its node example"
    script = tmp_path / "runtime_example.py"
    script.write_text("\n\n".join(blocks), encoding="utf-8")
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr


def test_the_architecture_table_names_every_package_in_its_layer() -> None:
    table = layers((DOCS / "architecture.md").read_text(encoding="utf-8"))
    assert tuple(table) == LAYER_NAMES
    package = Path(physpose.__file__).resolve().parent
    on_disk = {p.name for p in package.iterdir() if (p / "__init__.py").is_file()}
    on_disk |= {p.stem for p in package.glob("*.py") if p.stem != "__init__"}
    documented = [name for names in table.values() for name in names]
    assert sorted(documented) == sorted(on_disk), "docs/architecture.md's table and physpose/ differ"
    assert len(LAYERS) == len(LAYER_NAMES)
    for name, expected in zip(LAYER_NAMES, LAYERS, strict=True):
        assert set(table[name]) == set(expected) - {"physpose"}, name


def test_the_architecture_picture_is_committed() -> None:
    assert (DOCS / "architecture.png").stat().st_size > 10_000  # redrawn by `python docs/layers.py`
