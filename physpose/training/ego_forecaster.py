"""The tracked mode's learned forecaster (issue 25 item 4): what the head camera's wearer does next, from
what the estimator has said of them so far.

One readable script, after an EgoPose model folder exists (`physpose train ego` runs it as its last stage;
`physpose train ego-forecaster` runs it alone on a folder):
0. data: the rendered training and val sequences (physpose.egopose.sequences, reused from --work) streamed
   through the folder's own estimator in the tracked mode, restarted at each reset-free segment as a stream
   would be: per frame, the estimate the forecaster will read at run time beside the ground truth;
1. members: GRU forecasters of the kinematic baseline's architecture (physpose.training.ego_nets:
   a GRU over the last second of states, a GRU cell rolling 3 s out), each on its own seed and kind of past:
   the tracked estimates themselves, or the ground truth with Gaussian noise; loss: the thesis's pose error
   (the norm of the heading-frame pose difference, per frame) plus a tenth of the normalized MSE of the
   whole state; Adam, the learning rate cut tenfold for the last fifth of each member's budget;
2. the ensemble (the members' mean forecast) scored on val's tracked pasts against the constant pose and the
   card's kinematic baseline, within the thesis's horizons; exported as two ONNX graphs
   (`forecaster_encoder`, `forecaster_step`: physpose.egopose.card.OPTIONAL_NETWORKS), checked against
   PyTorch, and the card rewritten with them and this stage's record.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from physpose.egopose.card import OPTIONAL_NETWORKS, read_card, write_card
from physpose.egopose.sequences import EGO_SEQUENCES, EgoSequence, generate_sequences, load_sequence
from physpose.evaluation.ego import HORIZONS_S, within_horizons
from physpose.humanoid.features import POSE_DIMS
from physpose.training.ego_config import (
    ForecasterArgs,
    add_forecaster_arguments,
    check_forecaster_args,
    forecaster_from_namespace,
)
from physpose.training.ego_nets import KinematicBaseline, state_normalizer
from physpose.training.toolkit import Curves, export_onnx, loss_curve_png, onnx_error

__all__ = ["ForecastEnsemble", "main", "tracked_pasts", "train_forecaster"]

Array = NDArray[np.float64]


# ----------------------------------------------------------------------------------------------
# 0. Data: the estimator's own pasts


def tracked_pasts(folder: str | Path, seqs: Sequence[EgoSequence]) -> list[Array]:
    """Per sequence (T, state): the tracked-mode estimate of each frame, as the ego_pose node would stream it
    (the estimator restarted at each reset-free segment); NaN where there is none."""
    from physpose.egopose.estimator import EgoEstimator
    from physpose.egopose.models import EgoModels
    from physpose.humanoid.features import state_features

    models = EgoModels(folder)
    out = []
    for s in seqs:
        est = EgoEstimator(models, mode="tracked")
        states = np.full_like(s.features, np.nan)
        for a, b in s.segments:
            est.reset_stream()
            base = est.frames
            for k in range(a + 1, b):
                e = est.step(s.flow[k], round(k * 1e9 / models.card.fps))
                if e is not None:
                    states[a + 1 + e.frame - base] = state_features(est.h, e.qpos, e.qvel)
        out.append(states)
    return out


def _windows(pasts: Sequence[Array], past: int, future: int) -> list[tuple[int, int]]:
    """(sequence, present frame + 1) of every window of `past` + `future` frames inside one reset-free segment
    (where the estimate exists: the estimator streams each segment on its own)."""
    out = []
    n = past + future
    for i, p in enumerate(pasts):
        ok = ~np.isnan(p).any(axis=1)
        run = np.convolve(ok.astype(float), np.ones(n), mode="valid") >= n - 0.5  # run[j]: ok[j : j + n]
        out += [(i, int(j) + past) for j in np.flatnonzero(run)]
    return out


# ----------------------------------------------------------------------------------------------
# 1. Members and the ensemble


class ForecastEnsemble(nn.Module):
    """M kinematic-baseline GRUs; the forecast is their mean. Graph interface (the kinematic baseline's with
    M rows): encoder states (1, P, S) -> h (1, M, H); step state (M, S), h (1, M, H) -> next (M, S), h'."""

    def __init__(self, members: Sequence[KinematicBaseline]) -> None:
        super().__init__()
        self.members = nn.ModuleList(members)  # registered (parameters, eval); `nets` typed
        self.nets: list[KinematicBaseline] = list(members)
        self.hidden = int(self.nets[0].cell.hidden_size)

    def encode(self, states: Tensor) -> Tensor:
        return torch.stack([m.encode(states)[0] for m in self.nets])[None]

    def step(self, state: Tensor, h: Tensor) -> tuple[Tensor, Tensor]:
        nexts, hs = [], []
        for i, m in enumerate(self.nets):
            z, h2 = m.step_normalized(m.norm(state[i : i + 1]), h[0, i : i + 1])
            nexts.append(m.norm.inverse(z)[0])
            hs.append(h2[0])
        return torch.stack(nexts), torch.stack(hs)[None]

    @torch.no_grad()
    def forecast(self, past: Tensor, steps: int) -> Tensor:
        """The mean forecast (B, steps, S), raw units, after raw pasts (B, P, S)."""
        outs = []
        for m in self.nets:
            outs.append(m.norm.inverse(m.rollout(past, steps)))
        return torch.stack(outs).mean(0)


class _Graph(nn.Module):
    def __init__(self, owner: ForecastEnsemble, method: str) -> None:
        super().__init__()
        self.owner, self.method = owner, method

    def forward(self, *args: Tensor) -> object:
        if self.method == "encode":
            return self.owner.encode(args[0])
        return self.owner.step(args[0], args[1])


def train_member(
    a: ForecasterArgs,
    kind: str,
    seed: int,
    minutes: float,
    gt: Sequence[Array],
    tracked: Sequence[Array],
    pool: list[tuple[int, int]],
    mean: Array,
    std: Array,
    curves: Curves,
) -> KinematicBaseline:
    """One GRU on `kind` pasts ("tracked": the estimates; "truth": the ground truth plus noise)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = KinematicBaseline(state_normalizer(mean, std), hidden=a.hidden, state=mean.shape[0])
    opt = torch.optim.Adam(net.parameters(), lr=a.lr)
    std_t, mean_t = torch.tensor(std, dtype=torch.float32), torch.tensor(mean, dtype=torch.float32)
    P, T = a.context_frames, a.steps
    start = time.monotonic()
    budget = 60.0 * minutes
    name = f"member {seed} ({kind})"
    while (spent := time.monotonic() - start) < budget:
        pick = rng.integers(0, len(pool), a.batch)
        src = tracked if kind == "tracked" else gt
        past = torch.tensor(np.stack([src[i][j - P : j] for i, j in (pool[k] for k in pick)]), dtype=torch.float32)
        fut = torch.tensor(np.stack([gt[i][j : j + T] for i, j in (pool[k] for k in pick)]), dtype=torch.float32)
        if kind == "truth":
            past = past + a.truth_noise * torch.randn_like(past) * std_t
        for g in opt.param_groups:
            g["lr"] = a.lr * (0.1 if spent > 0.8 * budget else 1.0)
        pred = net.rollout(past, T)
        mse = ((pred - net.norm(fut)) ** 2).mean()
        raw = pred[..., :POSE_DIMS] * std_t[:POSE_DIMS] + mean_t[:POSE_DIMS]
        pose = torch.sqrt(((raw - fut[..., :POSE_DIMS]) ** 2).sum(-1) + 1e-8).mean()
        loss = pose + 0.1 * mse
        opt.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        opt.step()
        curves.add(name, pose_error=pose.item())
    curves.flush(name)
    return net.eval()


# ----------------------------------------------------------------------------------------------
# 2. Val, export, card


def horizon_errors(
    predict: Any,
    gt: Sequence[Array],
    pasts: Sequence[Array],
    failing: Sequence[NDArray[np.bool_]],
    context: int,
    steps: int,
    every: int,
) -> dict[str, float]:
    """Mean E_pose within each horizon (the thesis's: per frame the norm of the pose difference) of
    `predict(past (P, S)) -> (steps, S)` over windows every `every` frames whose past exists and whose
    future is ground truth."""
    sums, n = np.zeros(len(HORIZONS_S)), 0
    for g, p, bad in zip(gt, pasts, failing, strict=True):
        for j in range(context, len(g) - steps, every):
            past = p[j - context : j]
            if np.isnan(past).any() or bad[j - 1 : j + steps].any():
                continue
            err = np.linalg.norm(predict(past)[:, :POSE_DIMS] - g[j : j + steps, :POSE_DIMS], axis=1)
            sums += within_horizons(err)
            n += 1
    return {f"{h:.2f}s": float(v / max(n, 1)) for h, v in zip(HORIZONS_S, sums, strict=True)} | {"windows": float(n)}


def export(folder: Path, ensemble: ForecastEnsemble, context: int, state: int) -> dict[str, str]:
    m, hd = len(ensemble.nets), ensemble.hidden
    examples = {
        "forecaster_encoder": (_Graph(ensemble, "encode"), (torch.randn(1, context, state),)),
        "forecaster_step": (_Graph(ensemble, "step"), (torch.randn(m, state), torch.randn(1, m, hd))),
    }
    return {
        name: export_onnx(
            module,
            args,
            folder / f"{name}.onnx",
            *OPTIONAL_NETWORKS[name],
            dynamic_axes={"states": {1: "frames"}} if name == "forecaster_encoder" else None,
        )
        for name, (module, args) in examples.items()
    }


@torch.no_grad()
def check_export(folder: Path, ensemble: ForecastEnsemble, mean: Array, context: int) -> dict[str, float]:
    from physpose.egopose.models import EgoModels

    onnx = EgoModels(folder).nets
    g = torch.Generator().manual_seed(0)
    m = len(ensemble.nets)
    states = torch.tensor(mean, dtype=torch.float32)[None, None] + 0.1 * torch.randn(1, context, len(mean), generator=g)
    h = ensemble.encode(states)
    state = states[0, -m:].contiguous() if context >= m else states[0, :1].expand(m, -1).contiguous()
    nxt, h2 = ensemble.step(state, h)
    return {
        "forecaster_encoder": onnx_error(onnx["forecaster_encoder"], {"states": states}, {"h": h}),
        "forecaster_step": onnx_error(
            onnx["forecaster_step"], {"state": state, "h": h}, {"next_state": nxt, "h_out": h2}
        ),
    }


def train_forecaster(a: ForecasterArgs, train: Sequence[EgoSequence], val: Sequence[EgoSequence]) -> dict[str, Any]:
    """Stages 0-2 on a model folder (a.models): writes the forecaster's graphs and rewrites its card."""
    folder = Path(a.models)
    card = read_card(folder)  # a missing or damaged folder fails here, before any work
    torch.set_num_threads(max(1, a.threads))
    t0 = time.monotonic()
    print(f"forecaster: the tracked estimates of {len(train)} training and {len(val)} val sequences", flush=True)
    tracked = tracked_pasts(folder, train)
    val_tracked = tracked_pasts(folder, val)
    gt = [s.features for s in train]
    feats = np.concatenate(gt)
    mean, std = feats.mean(0), np.maximum(feats.std(0), 1e-3)
    P, T = card.forecast_context_frames, card.forecast_steps
    a = dataclasses.replace(a, context_frames=P, steps=T)
    pool = _windows(tracked, P, T)
    if not pool:
        raise ValueError(f"no training window of {P} + {T} frames in {len(train)} sequences")
    data_s = time.monotonic() - t0
    curves = Curves(every=25)
    check_forecaster_args(a)
    order = a.kinds.split(",")
    kinds = [order[i % len(order)] for i in range(a.members)]
    members = []
    for i, kind in enumerate(kinds):
        print(f"forecaster: member {i + 1}/{a.members} ({kind} pasts, {a.minutes / a.members:.1f} min)", flush=True)
        members.append(train_member(a, kind, a.seed + i, a.minutes / a.members, gt, tracked, pool, mean, std, curves))
    ensemble = ForecastEnsemble(members).eval()

    from physpose.egopose.models import EgoModels, with_kinematic

    models = EgoModels(folder)
    val_gt = [s.features for s in val]
    failing = [s.failing | s.resets for s in val]

    def ours(past: Array) -> Array:  # what the node publishes: the ensemble joined by the kinematic baseline
        learned = ensemble.forecast(torch.tensor(past[None], dtype=torch.float32), T)[0].numpy()
        return with_kinematic(learned, models.kinematic_forecast(past, T), card.forecast_steps).astype(np.float64)

    rows = {
        "learned forecaster": ours,
        "kinematic recurrent": lambda p: models.kinematic_forecast(p, T),
        "constant pose": lambda p: np.repeat(p[-1:], T, axis=0),
    }
    scores = {k: horizon_errors(f, val_gt, val_tracked, failing, P, T, a.val_every) for k, f in rows.items()}
    for k, v in scores.items():
        print(f"forecaster: val {k}: " + " ".join(f"{h} {e:.3f}" for h, e in v.items() if h != "windows"), flush=True)
    files = export(folder, ensemble, P, len(mean))
    card.files.update(files)
    card.training["forecaster"] = {
        "arguments": dataclasses.asdict(a),
        "members": [{"kind": k, "seed": a.seed + i} for i, k in enumerate(kinds)],
        "windows": len(pool),
        "seconds": {"data": round(data_s, 1), "total": round(time.monotonic() - t0, 1)},
        "val_tracked_pasts": scores,
        "curves": curves.series,
        "curve_every": curves.every,
    }
    write_card(card, folder)
    errors = check_export(folder, ensemble, mean, P)
    card.training["forecaster"]["onnx_max_abs_error"] = errors
    write_card(card, folder)
    if max(errors.values()) > 1e-4:
        raise RuntimeError(f"the forecaster's ONNX graphs differ from PyTorch: {errors}")
    loss_curve_png(
        folder / "forecaster_curves.png", curves.series, curves.every, "learned forecaster", ylabel="pose error"
    )
    record: dict[str, Any] = card.training["forecaster"]
    return record


def main(argv: list[str] | None = None, args: ForecasterArgs | None = None) -> dict[str, Any]:
    if args is None:
        p = argparse.ArgumentParser(prog="physpose train ego-forecaster", description=__doc__)
        add_forecaster_arguments(p)
        args = forecaster_from_namespace(p.parse_args(argv))
    a = args
    read_card(a.models)  # a missing or damaged model folder fails before anything is rendered
    folder = Path(a.work) / "data"

    def progress(done: int, total: int, path: str) -> None:
        print(f"data: rendered {done}/{total} ({Path(path).stem})", flush=True)

    seqs = {
        k: [
            load_sequence(p)
            for p in generate_sequences(EGO_SEQUENCES[k], folder, data=a.data, jobs=a.jobs, progress=progress)
        ]
        for k in ("train", "val")
    }
    out = train_forecaster(a, seqs["train"], seqs["val"])
    print(
        f"forecaster: wrote {a.models} in {out['seconds']['total']:.0f} s; val "
        f"{json.dumps(out['val_tracked_pasts']['learned forecaster'])}",
        flush=True,
    )
    return out
