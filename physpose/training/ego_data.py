"""The data of EgoPose training (physpose.training.egopose, stages 0-2), and the episodes drawn from it.

The rendered egocentric sequences of the training and val splits (physpose.egopose.sequences) with the
fixed normalizers taken from them; windows of flow frames inside reset-free segments (the encoder's
batches) and episode specs from random reset-free starts (the rollouts'); the frozen encoder's phi and
the regressor's estimate of every frame, precomputed for the workers; the motion database.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from physpose.egopose.matching import MotionDatabase
from physpose.egopose.sequences import EGO_SEQUENCES, EgoSequence, generate_sequences, load_sequence
from physpose.training.ego_config import EgoArgs
from physpose.training.ego_nets import FlowEncoder, StateRegressor
from physpose.training.ego_rollouts import EpisodeSpec

__all__ = ["Data", "build_database", "episode_specs", "load_data", "precompute", "windows"]

Array = NDArray[np.float64]


@dataclass
class Data:
    train: list[EgoSequence]
    val: list[EgoSequence]
    train_paths: list[str]
    val_paths: list[str]
    flow_std: NDArray[np.float32]
    state_mean: Array
    state_std: Array


def load_data(a: EgoArgs) -> Data:
    specs = {"train": EGO_SEQUENCES["train"], "val": EGO_SEQUENCES["val"]}
    if a.quick:  # two short sequences: enough to run every stage, not to learn
        specs = {
            "train": (dataclasses.replace(specs["train"][3], name="quick_walk", seconds=4.5),),
            "val": (dataclasses.replace(specs["val"][1], name="quick_turn", seconds=4.5),),
        }
    folder = Path(a.work) / "data"

    def progress(done: int, total: int, path: str) -> None:
        print(f"data: rendered {done}/{total} ({Path(path).stem})", flush=True)

    paths = {
        k: [str(p) for p in generate_sequences(v, folder, data=a.data, jobs=a.jobs, progress=progress)]
        for k, v in specs.items()
    }
    train = [load_sequence(p) for p in paths["train"]]
    val = [load_sequence(p) for p in paths["val"]]
    flows = np.concatenate([s.flow[s.flow_valid] for s in train])
    feats = np.concatenate([s.features for s in train])
    frames = sum(s.num_frames for s in train)
    print(
        f"data: {len(train)} training sequences ({frames} frames, {frames / 30 / 60:.1f} min), "
        f"{len(val)} val ({sum(s.num_frames for s in val)} frames)",
        flush=True,
    )
    return Data(
        train,
        val,
        paths["train"],
        paths["val"],
        flows.reshape(-1, 2).std(0).astype(np.float32),
        feats.mean(0),
        np.maximum(feats.std(0), 1e-3),
    )


def windows(seqs: list[EgoSequence], length: int, count: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """(sequence, first frame) of windows of flow frames inside reset-free segments (flow valid after a)."""
    pool = [(i, a, b) for i, s in enumerate(seqs) for a, b in s.segments if b - a - 1 >= length]
    weights = np.array([b - a - length for _, a, b in pool], dtype=float)
    pick = rng.choice(len(pool), size=count, p=weights / weights.sum())
    out = []
    for j in pick:
        i, a, b = pool[j]
        out.append((i, int(rng.integers(a + 1, b - length + 1))))
    return out


def episode_specs(
    kind: str,
    seqs: list[EgoSequence],
    steps: int,
    horizon: int,
    rng: np.random.Generator,
    look_ahead: int,
    **kw: Any,
) -> list[EpisodeSpec]:
    """Episodes of `horizon` steps from random reset-free starts, about `steps` steps in all."""
    pool = [(i, a, b) for i, s in enumerate(seqs) for a, b in s.segments if b - a > horizon + look_ahead + 12]
    weights = np.array([b - a - horizon for _, a, b in pool], dtype=float)
    out = []
    for _ in range(max(1, steps // horizon)):
        i, a, b = pool[int(rng.choice(len(pool), p=weights / weights.sum()))]
        start = int(rng.integers(a + 10, b - horizon - look_ahead - 1))
        out.append(EpisodeSpec(kind, i, (a, b), start, horizon, int(rng.integers(2**31)), **kw))
    return out


@torch.no_grad()
def precompute(enc: FlowEncoder, reg: StateRegressor, seqs: list[EgoSequence], folder: Path) -> None:
    """phi and the regressor's estimate of every frame, the LSTM run from each segment's first flow (as a
    stream would)."""
    folder.mkdir(parents=True, exist_ok=True)
    enc.eval()
    for s in seqs:
        phi = np.zeros((s.num_frames, enc.hidden), np.float32)
        video = np.tile(s.features.mean(0), (s.num_frames, 1))
        for a_, b in s.segments:
            if b - a_ < 2:
                continue
            p = enc(torch.tensor(s.flow[a_ + 1 : b][None]))[1][0]
            phi[a_ + 1 : b] = p.numpy()
            video[a_ + 1 : b] = reg(p).numpy()
        np.save(folder / f"{s.name}.phi.npy", phi)
        np.save(folder / f"{s.name}.video.npy", video)


def build_database(data: Data, path: Path) -> MotionDatabase:
    rows_q, rows_v, rows_f, starts, stops, names = [], [], [], [], [], []
    n = 0
    for s in data.train:
        for a_, b in s.segments:
            rows_q.append(s.qpos[a_:b])
            rows_v.append(s.qvel[a_:b])
            rows_f.append(s.features[a_:b])
            starts.append(np.full(b - a_, n))
            stops.append(np.full(b - a_, n + b - a_))
            names.append(f"{s.name}[{a_}:{b}]")
            n += b - a_
    db = MotionDatabase(
        np.concatenate(rows_q),
        np.concatenate(rows_v),
        np.concatenate(rows_f),
        np.concatenate(starts),
        np.concatenate(stops),
        data.state_mean,
        data.state_std,
        names,
    )
    db.save(path)
    return MotionDatabase.load(path)  # what the run time will read (float32 on disk)
