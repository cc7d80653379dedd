"""Draws docs/architecture.png, the layers of physpose, from the package table of docs/architecture.md (the one
place the layers and packages are written): `python docs/layers.py` (needs matplotlib, the `[train]` extra)."""

from __future__ import annotations

import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROW = re.compile(r"^\| ([^|`]+?) \| `([^`]+)` \| (.+) \|$")
NODES_BELOW = "outputs and tools"  # nodes/ sits under this layer: only the outputs and tools import a node


def layers(markdown: str) -> dict[str, list[str]]:
    """Layer → its packages, bottom layer first, as the table lists them."""
    found: dict[str, list[str]] = {}
    for line in markdown.splitlines():
        match = ROW.match(line)
        if match:
            found.setdefault(match.group(1).strip(), []).append(match.group(2))
    return found


def draw(table: dict[str, list[str]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import FancyBboxPatch

    bands = [(name, packages) for name, packages in table.items()]
    index = [name for name, _ in bands].index(NODES_BELOW)
    bands.insert(index, ("nodes", ["nodes/ (physpose.nodes)"]))
    height, gap, width = 0.8, 0.35, 10.0
    fig, ax = plt.subplots(figsize=(11, 0.62 * len(bands) * (height + gap) + 0.8), dpi=110)
    data_path = {"sensors, features", "policy/simulation", "nodes", "outputs and tools"}
    for row, (name, packages) in enumerate(bands):
        y = row * (height + gap)
        colour = "#fde2c8" if name in data_path else "#dde6f3"
        ax.add_patch(FancyBboxPatch((0, y), width, height, boxstyle="round,pad=0.02", fc=colour, ec="#555555"))
        ax.text(0.15, y + height / 2, name, va="center", ha="left", fontsize=10, fontweight="bold")
        ax.text(2.4, y + height / 2, "  ·  ".join(packages), va="center", ha="left", fontsize=9, family="monospace")
        if row:
            ax.annotate(
                "",
                xy=(width + 0.35, y - 0.02),
                xytext=(width + 0.35, y - gap + 0.02),
                arrowprops={"arrowstyle": "<-", "color": "#555555"},
            )
    top = len(bands) * (height + gap) - gap
    start = min(row for row, (name, _) in enumerate(bands) if name in data_path) * (height + gap)
    flow = {"arrowstyle": "->", "color": "#c05000", "lw": 2}
    ax.annotate("", xy=(-0.45, top), xytext=(-0.45, start), arrowprops=flow)
    ax.text(
        -0.65,
        (start + top) / 2,
        "data flows up: sensor → outputs",
        rotation=90,
        va="center",
        ha="center",
        color="#c05000",
        fontsize=9,
    )
    ax.text(
        width + 0.6,
        top / 2,
        "imports point down, never up, never in a cycle",
        rotation=270,
        va="center",
        ha="center",
        color="#555555",
        fontsize=9,
    )
    ax.set_xlim(-1.0, width + 1.0)
    ax.set_ylim(-0.2, top + 0.2)
    ax.axis("off")
    ax.set_title("physpose: packages by layer (bottom to top)", fontsize=11)
    fig.tight_layout()
    fig.savefig(out, metadata={"Software": None})
    plt.close(fig)


def main() -> int:
    table = layers((DOCS / "architecture.md").read_text(encoding="utf-8"))
    draw(table, DOCS / "architecture.png")
    print(f"wrote {DOCS / 'architecture.png'}: {sum(map(len, table.values()))} packages in {len(table)} layers")
    return 0


if __name__ == "__main__":
    sys.exit(main())
