"""The humanoid's bones: parent-child pairs of its bodies, from the MJCF tree (the one definition the
viewers draw)."""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache

__all__ = ["bones"]


@cache
def _parents() -> dict[str, str]:
    from physpose.humanoid.model import Humanoid

    m = Humanoid(scene=False).model
    return {m.body(i).name: m.body(int(m.body_parentid[i])).name for i in range(1, m.nbody)}


def bones(body_names: Sequence[str]) -> list[tuple[int, int]]:
    """(parent index, child index) into `body_names` of every bone whose two bodies are both listed."""
    index = {n: i for i, n in enumerate(body_names)}
    parents = _parents()
    return [(index[parents[n]], i) for n, i in index.items() if parents.get(n) in index]
