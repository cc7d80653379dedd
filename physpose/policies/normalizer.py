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
        return Normalizer(
            np.asarray(d["mean"], dtype=np.float64), np.asarray(d["std"], dtype=np.float64), float(d.get("clip", 5.0))
        )


class RunningNormalizer:
    """Running mean and variance of feature batches (Chan et al.'s parallel update, exact for any split of
    the data into batches); `frozen()` for use.

    The variance is the sample variance (m2 / (n - 1), numpy's ddof=1): the unbiased estimate, and the one
    the committed SimPoE card's standard deviations were frozen from. (The other copy, in
    physpose.humanoid.features, divided by n and was used by no trainer; with thousands of frames the two
    differ in the fourth digit.) A frozen Normalizer stores the standard deviation itself, so the run time
    never re-derives it: what a card holds is applied as it is."""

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

    @property
    def var(self) -> Array:
        """The sample variance of everything seen (ones before two samples)."""
        return self.m2 / (self.count - 1.0) if self.count > 1 else np.ones_like(self.mean)

    def frozen(self, floor: float = 1e-3, clip: float = 5.0) -> Normalizer:
        """The z-score of the estimates so far, the standard deviation floored at `floor`."""
        return Normalizer(self.mean.copy(), np.maximum(np.sqrt(self.var), floor), clip)
