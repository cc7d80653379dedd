"""The data of SimPoE training (physpose.training.simpoe, stages 0 and 1), and the episodes drawn from it.

The training split's motions followed physically by the expert and seen by `cameras` randomised
third-person cameras each, the val split's with one camera each (physpose.simpoe.training_data); KinPose
(physpose.simpoe.kinfit) on every view, in the rollout workers; and the episode specs over the sequences'
reset-free segments: random windows for training (and the fail-safe's calibration), every val segment
whole for validation. Each view's keypoint noise has its own seed (`noise_seed`).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.egopose.sequences import EGO_SEQUENCES, SequenceSpec
from physpose.simpoe.training_data import BodySequence, generate_body_sequences, load_body_sequence
from physpose.training.simpoe_config import SimpoeArgs
from physpose.training.simpoe_rollouts import EpisodeSpec, kinpose_fits

__all__ = ["Data", "View", "kinpose_all", "load_data", "noise_seed", "train_specs", "val_specs"]

Array = NDArray[np.float64]


@dataclass
class Data:
    train: list[BodySequence]
    val: list[BodySequence]
    paths: list[str]  # train then val (the workers' indices)

    def index(self, split: str, i: int) -> int:
        return i if split == "train" else len(self.train) + i


def load_data(a: SimpoeArgs) -> Data:
    train_specs: tuple[SequenceSpec, ...] = EGO_SEQUENCES["train"]
    val_specs: tuple[SequenceSpec, ...] = EGO_SEQUENCES["val"]
    if a.quick:
        train_specs = (dataclasses.replace(train_specs[3], name="quick_walk", seconds=4.0),)
        val_specs = (dataclasses.replace(val_specs[1], name="quick_turn", seconds=3.0),)
    folder = Path(a.work) / "data"

    def progress(done: int, total: int, path: str) -> None:
        print(f"data: simulated {done}/{total} ({Path(path).stem})", flush=True)

    train_p = generate_body_sequences(
        train_specs, folder / "train", cameras=a.cameras, seed_offset=5000, data=a.data, jobs=a.jobs, progress=progress
    )
    val_p = generate_body_sequences(
        val_specs, folder / "val", cameras=1, seed_offset=6000, data=a.data, jobs=a.jobs, progress=progress
    )
    train = [load_body_sequence(p) for p in train_p]
    val = [load_body_sequence(p) for p in val_p]
    frames = sum(s.num_frames * len(s.views) for s in train)
    print(
        f"data: {len(train)} training sequences x {a.cameras} cameras x 2 keypoint layouts "
        f"({frames} view-frames), {len(val)} val ({sum(s.num_frames for s in val)} frames)",
        flush=True,
    )
    return Data(train, val, [str(p) for p in (*train_p, *val_p)])


# ----------------------------------------------------------------------------------------------
# 2. KinPose and the refinement unit

View = tuple[str, int, int]  # split, sequence, view


def noise_seed(a: SimpoeArgs, split: str, seq: int, view: int) -> int:
    return (a.seed * 7919 + (0 if split == "train" else 500) + 10 * seq + view) % 1000


def kinpose_all(a: SimpoeArgs, data: Data, pool: Any) -> dict[View, tuple[Array, Array]]:
    tasks, keys = [], []
    for split, seqs in (("train", data.train), ("val", data.val)):
        for i, s in enumerate(seqs):
            for v in range(len(s.views)):
                tasks.append((data.index(split, i), v, noise_seed(a, split, i, v)))
                keys.append((split, i, v))
    out: dict[View, tuple[Array, Array]] = {}
    t0 = time.monotonic()
    for n, (key, (_, _, q, kp)) in enumerate(zip(keys, pool.imap(kinpose_fits, tasks), strict=True), 1):
        out[key] = (q, kp)
        sys.stderr.write(f"\rkinpose: {n}/{len(tasks)} views {time.monotonic() - t0:.0f}s")
        sys.stderr.flush()
    sys.stderr.write("\n")
    return out


def train_specs(
    a: SimpoeArgs,
    data: Data,
    steps: int,
    rng: np.random.Generator,
    std: float = 0.0,
    label: bool = True,
    split: str = "train",
    **extra: Any,
) -> list[EpisodeSpec]:
    """Random windows of `horizon` steps, weighted by length, until `steps` (train, or val for calibration)."""
    seqs = data.train if split == "train" else data.val
    pool = [
        (i, v, s0, s1)
        for i, s in enumerate(seqs)
        for v in range(len(s.views))
        for s0, s1 in s.segments()
        if s1 - s0 > 10
    ]
    weights = np.array([s1 - s0 for _, _, s0, s1 in pool], dtype=float)
    specs, total = [], 0
    while total < steps:
        i, v, s0, s1 = pool[int(rng.choice(len(pool), p=weights / weights.sum()))]
        horizon = min(a.horizon, s1 - s0 - 1)
        start = int(rng.integers(s0, max(s0 + 1, s1 - horizon)))
        seed = int(rng.integers(0, 2**31 - 1000)) // 1000 * 1000 + noise_seed(a, split, i, v)
        specs.append(EpisodeSpec(data.index(split, i), v, start, horizon, seed, std, label, **extra))
        total += horizon
    return specs


def val_specs(a: SimpoeArgs, data: Data, settings: dict[str, Any] | None = None) -> list[EpisodeSpec]:
    out = []
    for i, s in enumerate(data.val):
        for v in range(len(s.views)):  # both keypoint layouts
            for s0, s1 in s.segments():
                if s1 - s0 > 10:
                    out.append(
                        EpisodeSpec(
                            data.index("val", i),
                            v,
                            s0,
                            s1 - s0,
                            noise_seed(a, "val", i, v),
                            0.0,
                            False,
                            dict(settings or {}),
                            stop_on_failure=False,
                        )
                    )
    return out
