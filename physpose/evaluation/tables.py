"""What the evaluations share: the spread over seeds of per-seed results, the `mean ± std` cell of their
tables, the JSON file, and one nominal humanoid for the kinematic metrics."""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MeanStd", "nominal_humanoid", "spread_over_seeds", "write_json"]


def spread_over_seeds(per_seed: Mapping[Any, Mapping[str, Mapping[str, float]]]) -> dict[str, Any]:
    """{seeds, per_seed, mean, std}: each row's metrics averaged over seeds, and their standard deviation."""
    out: dict[str, Any] = {"seeds": sorted(per_seed), "per_seed": dict(per_seed), "mean": {}, "std": {}}
    first = next(iter(per_seed.values()))
    for name, metrics in first.items():
        out["mean"][name] = {k: float(np.mean([per_seed[s][name][k] for s in per_seed])) for k in metrics}
        out["std"][name] = {k: float(np.std([per_seed[s][name][k] for s in per_seed])) for k in metrics}
    return out


class MeanStd:
    """Table cells of a `spread_over_seeds` summary: `mean ± std` (the mean alone for one seed), "-" when
    a row has no such metric."""

    def __init__(self, summary: Mapping[str, Any]) -> None:
        self.mean, self.std = summary["mean"], summary["std"]
        self.seeds = len(summary["seeds"])

    def has(self, name: str, key: str) -> bool:
        return key in self.mean.get(name, {})  # a row left out of this run: not there

    def __call__(self, name: str, key: str, fmt: str) -> str:
        if key not in self.mean[name]:
            return "-"
        m = format(self.mean[name][key], fmt)
        return m if self.seeds < 2 else f"{m} ± {format(self.std[name][key], fmt)}"


@functools.cache
def nominal_humanoid() -> Any:
    """The nominal Humanoid, built once per process (imported on first use: MuJoCo)."""
    from physpose.humanoid.model import Humanoid

    return Humanoid()


def write_json(results: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(results, indent=1) + "\n")
