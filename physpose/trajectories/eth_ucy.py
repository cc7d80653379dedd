"""ETH/UCY leave-one-scene-out folds under AgentFormer's protocol.

A sample is one scene window of 8 observed and 12 future steps (0.4 s each) with the agents present
in all 20 frames. Coordinates are centred on the mean of all past positions of the sample's agents,
never on anything from the future (the first AgentFormer release leaked the future into its centre).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from physpose.resources import data_dir
from physpose.trajectories.errors import TrajectoryDataNotFound, TrajectoryError

__all__ = [
    "DT",
    "FOLDS",
    "FUTURE_STEPS",
    "PAST_STEPS",
    "Sample",
    "fold_dir",
    "load_fold",
    "load_scene",
    "random_rotation",
    "read_table",
    "scene_samples",
]

Array = npt.NDArray[np.float64]

FOLDS = ("eth", "hotel", "univ", "zara1", "zara2")
PAST_STEPS = 8
FUTURE_STEPS = 12
DT = 0.4
FRAME_STEP = 10  # annotation frames per 0.4 s step


@dataclass(frozen=True)
class Sample:
    """One window: `past` (N, 8, 2) and `future` (N, 12, 2) in metres, centred on `centre`."""

    scene: str
    frame: int  # annotation frame of the last observed step
    ids: npt.NDArray[np.int64]
    past: Array
    future: Array
    centre: Array  # (2,) world position of the origin

    @property
    def num_agents(self) -> int:
        return int(self.past.shape[0])


def fold_dir(fold: str, data: str | Path | None = None) -> Path:
    """`<data>/eth_ucy/<fold>`, checked; `data` as physpose.resources.data_dir takes it."""
    if fold not in FOLDS:
        raise TrajectoryError(f"unknown fold {fold!r} (folds: {', '.join(FOLDS)})")
    root = data_dir(data)
    path = root / "eth_ucy" / fold if (root / "eth_ucy").is_dir() else root / fold
    if not path.is_dir():
        raise TrajectoryDataNotFound(f"fold directory {path} not found")
    return path


def read_table(path: str | Path) -> Array:
    """Rows of (frame, id, x, y) from a tab-separated file."""
    table = np.loadtxt(path, dtype=np.float64, ndmin=2)
    if table.shape[1] != 4:
        raise TrajectoryError(f"{path}: expected 4 columns (frame, id, x, y), got {table.shape[1]}")
    return table


def scene_samples(table: Array, scene: str = "", stride: int = 1) -> Iterator[Sample]:
    """Every window of the scene whose 20 frames all exist, with the agents present in all 20."""
    frames = np.unique(table[:, 0]).astype(np.int64)
    by_frame: dict[int, dict[int, Array]] = {}
    for frame, pid, x, y in table:
        by_frame.setdefault(int(frame), {})[int(pid)] = np.array([x, y])
    total = PAST_STEPS + FUTURE_STEPS
    for index in range(0, len(frames), stride):
        last = int(frames[index])
        window = [last + (k - PAST_STEPS + 1) * FRAME_STEP for k in range(total)]
        if any(f not in by_frame for f in window):
            continue
        ids = set(by_frame[window[0]])
        for f in window[1:]:
            ids &= set(by_frame[f])
        if not ids:
            continue
        order = np.array(sorted(ids), dtype=np.int64)
        track = np.array([[by_frame[f][int(i)] for f in window] for i in order])  # (N, 20, 2)
        centre = track[:, :PAST_STEPS].reshape(-1, 2).mean(axis=0)
        track = track - centre
        yield Sample(scene, last, order, track[:, :PAST_STEPS], track[:, PAST_STEPS:], centre)


def load_scene(path: str | Path, stride: int = 1) -> list[Sample]:
    """All samples of one scene file."""
    return list(scene_samples(read_table(path), Path(path).stem, stride))


def load_fold(
    fold: str, split: str, data: str | Path | None = None, stride: int = 1, scenes: Sequence[str] | None = None
) -> list[Sample]:
    """All samples of `<fold>/<split>/*.txt` (split: train, val, test); `scenes` limits the files by stem."""
    if split not in ("train", "val", "test"):
        raise TrajectoryError(f"unknown split {split!r} (train, val, test)")
    files = sorted((fold_dir(fold, data) / split).glob("*.txt"))
    if scenes is not None:
        files = [f for f in files if f.stem in scenes]
    if not files:
        raise TrajectoryDataNotFound(f"no scene files in {fold_dir(fold, data) / split}")
    out: list[Sample] = []
    for f in files:
        out.extend(load_scene(f, stride))
    return out


def random_rotation(sample: Sample, rng: np.random.Generator) -> Sample:
    """The sample rotated about its centre by a uniform random angle (training augmentation)."""
    a = rng.uniform(0.0, 2.0 * np.pi)
    r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return Sample(sample.scene, sample.frame, sample.ids, sample.past @ r.T, sample.future @ r.T, sample.centre)
