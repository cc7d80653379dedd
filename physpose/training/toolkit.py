"""Pieces every training script shares: a wall-clock budget with a cosine rate, a progress bar, loss
curves (kept for the model card and drawn as PNG)."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

__all__ = ["Budget", "Curves", "Progress", "loss_curve_png"]


class Budget:
    """A stage's wall-clock budget: whether it is spent, and a cosine learning-rate factor over it."""

    def __init__(self, seconds: float) -> None:
        self.start, self.seconds = time.monotonic(), seconds

    def fraction(self) -> float:
        return min((time.monotonic() - self.start) / self.seconds, 1.0)

    def over(self) -> bool:
        return self.fraction() >= 1.0

    def cosine(self, floor: float = 0.02) -> float:
        return floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * self.fraction()))

    def schedule(self, opt: torch.optim.Optimizer, lr: float) -> None:
        """Sets the optimizer's rate to `lr` times the cosine factor of the time spent."""
        for group in opt.param_groups:
            group["lr"] = lr * self.cosine()


class Progress:
    """A one-line progress bar on stderr (no dependency)."""

    def __init__(self, label: str, total: int) -> None:
        self.label, self.total, self.start = label, total, time.monotonic()

    def update(self, i: int, loss: float) -> None:
        frac = (i + 1) / self.total
        bar = "#" * int(30 * frac)
        sys.stderr.write(
            f"\r{self.label} [{bar:<30}] {i + 1}/{self.total} loss {loss:8.4f} {time.monotonic() - self.start:6.1f}s"
        )
        if i + 1 == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


class Curves:
    """Loss terms averaged over every `every` steps, per stage, and val metrics now and then (card and PNG)."""

    def __init__(self, every: int = 25) -> None:
        self.every = every
        self.series: dict[str, dict[str, list[float]]] = {}
        self._acc: dict[str, dict[str, list[float]]] = {}

    def add(self, stage: str, **terms: float) -> None:
        acc = self._acc.setdefault(stage, {})
        for k, v in terms.items():
            acc.setdefault(k, []).append(v)
        if len(next(iter(acc.values()))) == self.every:
            self.flush(stage)

    def flush(self, stage: str) -> None:
        acc = self._acc.pop(stage, {})
        out = self.series.setdefault(stage, {})
        for k, v in acc.items():
            out.setdefault(k, []).append(round(float(np.mean(v)), 5))

    def point(self, stage: str, name: str, value: float) -> None:
        self.series.setdefault(stage, {}).setdefault(name, []).append(round(value, 5))


def loss_curve_png(
    path: Path,
    curves: dict[str, dict[str, list[float]]],
    every: int,
    title: str,
    *,
    stages: tuple[str, ...] | None = None,
    twin: str = "val",
    twin_label: str = "val",
    ylabel: str = "loss",
    log: bool = True,
) -> None:
    """One panel per stage: each term against the training step (log scale), the `twin` series (a val
    metric measured now and then) on a twin axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = tuple(s for s in (stages or tuple(curves)) if s in curves)
    fig, axes = plt.subplots(1, len(stages), figsize=(6 * len(stages), 4), squeeze=False)
    for ax, stage in zip(axes[0], stages, strict=True):
        val = curves[stage].get(twin, [])
        for name, ys in curves[stage].items():
            if name != twin:
                ax.plot(np.arange(1, len(ys) + 1) * every, ys, label=name)
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("training step (batch)")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{stage} ({title})")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
        if val:
            steps = len(next((ys for n, ys in curves[stage].items() if n != twin), [0])) * every
            axis = ax.twinx()
            axis.plot(np.linspace(steps / len(val), steps, len(val)), val, "ko--", label=twin_label)
            axis.set_ylabel(twin_label)
            axis.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
