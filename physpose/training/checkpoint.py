"""Training that stops and resumes: one file with a run's whole state, written now and then.

A trainer builds a `Checkpointer` from its arguments, calls `step()` after each optimiser step, writes its
state with `save(state)` when `due()` (every `every_s` seconds of wall clock) and at the end of a stage, and
stops the sitting, state saved, when `sitting_over()` (after `sitting_s` seconds or `stop_after_steps`
steps: 0 is no limit). `load()` gives the state back for `--resume`. The state is what torch.save writes of
tensors, numbers, strings, lists and dicts only, and is read back with `weights_only=True` (nothing in it is
unpickled as code); `rng_state` / `set_rng_state` carry a numpy Generator's state through it.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from physpose.errors import CheckpointError

__all__ = ["Checkpointer", "rng_state", "set_rng_state"]


@dataclass
class Checkpointer:
    path: Path
    every_s: float = 300.0
    sitting_s: float = 0.0  # 0: no limit
    stop_after_steps: int = 0  # 0: no limit
    steps: int = 0  # optimiser steps this sitting
    _started: float = field(default_factory=time.monotonic)
    _last: float = field(default_factory=time.monotonic)

    def step(self) -> None:
        self.steps += 1

    def due(self) -> bool:
        return time.monotonic() - self._last >= self.every_s

    def sitting_over(self) -> bool:
        by_time = self.sitting_s > 0 and time.monotonic() - self._started >= self.sitting_s
        return by_time or (self.stop_after_steps > 0 and self.steps >= self.stop_after_steps)

    def save(self, state: dict[str, Any]) -> Path:
        """Writes `state` (a new file, then renamed over the old one: a crash leaves the previous one)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        torch.save(state, tmp)
        os.replace(tmp, self.path)
        self._last = time.monotonic()
        return self.path

    def load(self, run: dict[str, Any] | None = None, defaults: dict[str, Any] | None = None) -> dict[str, Any]:
        """The saved state; with `run`, its "run" entry must equal it (the same arguments that shape the run).
        With `defaults` (every argument that shapes a run, with its default), only those are compared, and one
        the saved run lacks (written before the argument existed) is taken at its default."""
        if not self.path.is_file():
            raise CheckpointError(f"{self.path}: no checkpoint to resume from")
        try:
            state = torch.load(self.path, weights_only=True)
        except Exception as err:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for a bad file
            raise CheckpointError(f"{self.path}: not a readable checkpoint ({type(err).__name__}: {err})") from err
        if not isinstance(state, dict) or "stage" not in state:
            raise CheckpointError(f"{self.path}: not a physpose training checkpoint")
        if run is not None:
            was = state.get("run") or {}
            if defaults is not None:
                was = {k: was.get(k, v) for k, v in defaults.items()}
            if was != run:
                diff = sorted(k for k in set(run) | set(was) if run.get(k) != was.get(k))
                raise CheckpointError(f"{self.path}: written by a run with other arguments ({', '.join(diff)})")
        return state


def rng_state(rng: np.random.Generator) -> dict[str, Any]:
    return dict(rng.bit_generator.state)


def set_rng_state(rng: np.random.Generator, state: dict[str, Any]) -> None:
    rng.bit_generator.state = state
