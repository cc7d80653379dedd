"""The z-score normaliser a learned policy applies to its input at run time (`Normalizer`: frozen mean and
standard deviation, stored in a model card) and the running estimate a trainer keeps of them
(`RunningNormalizer`). Numpy only: the run time reads it without torch."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Normalizer", "RunningNormalizer"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Normalizer:
    """z-score with clipping, from frozen running estimates."""

    mean: Array
    std: Array
    clip: float = 5.0

    def __call__(self, x: Array) -> Array:
        return np.clip((np.asarray(x, dtype=np.float64) - self.mean) / self.std, -self.clip, self.clip)

    def to_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist(), "clip": self.clip}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Normalizer:
        return Normalizer(np.asarray(d["mean"], dtype=np.float64), np.asarray(d["std"], dtype=np.float64),
                          float(d.get("clip", 5.0)))  # fmt: skip


class RunningNormalizer:
    """Running mean and variance (Chan's parallel update) of feature batches; `frozen()` for use."""

    def __init__(self, size: int) -> None:
        self.count = 0.0
        self.mean = np.zeros(size)
        self.m2 = np.zeros(size)

    def update(self, x: Array) -> None:
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.mean.size)
        n = float(len(x))
        if n == 0:
            return
        mean, m2 = x.mean(0), ((x - x.mean(0)) ** 2).sum(0)
        total = self.count + n
        delta = mean - self.mean
        self.mean = self.mean + delta * n / total
        self.m2 = self.m2 + m2 + delta**2 * self.count * n / total
        self.count = total

    def frozen(self, floor: float = 1e-3) -> Normalizer:
        std = np.sqrt(self.m2 / max(self.count - 1.0, 1.0))
        return Normalizer(self.mean.copy(), np.maximum(std, floor))
