"""`physpose eval motion`: diverse body-motion forecasts on held-out clips (thesis Tables 9.1/9.2's shape).

Windows of 0.5 s past / 2 s future (physpose.forecasting.windows) of the test split's clips (or of any motion
file given), every `stride`-th frame. Each model folder (`physpose train motion --out`) gives rows at its K:

* `cVAE` (random sampling: K codes from the prior), `DSF` (K of its N codes by greedy DPP MAP) and `DLow`
  (K mappings of one eps), from a folder trained with the full DLow objective;
* `DLow w/o E_d`, `DLow w/o E_r` and `DLow w/o E_d, E_r` (the KL term alone) from folders trained with
  lambda_d = 0, lambda_r = 0 or both (their card's arguments say which): only their DLow row;
* `DLow, legs alike` from a folder trained with lambda_s > 0 (controllable forecasts, §9.4.2): diverse upper
  bodies over similar legs; the APD of the legs' and of the upper body's coordinates show it.

Metrics (physpose.forecasting.metrics, metres): APD (diversity, higher is more diverse), ADE, FDE (best of K),
MMADE, MMFDE (against the futures of every window whose last past pose lies within `mm_threshold` of its
own: the multi-modal ground truth of §9.5), and the APD of the legs' and of the upper body's coordinates
apart. Rows with the same name and K from several folders (seeds) give mean ± std over them; cVAE's prior
draws are seeded per folder.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.forecasting import metrics
from physpose.forecasting.card import read_card
from physpose.forecasting.forecaster import MotionForecaster
from physpose.forecasting.metrics import ForecastError
from physpose.forecasting.tracked import fit_positions, track_sample
from physpose.forecasting.windows import LEG_COLUMNS, POSE_DIM, MotionWindows, load_windows
from physpose.humanoid.model import Humanoid

__all__ = ["MotionEvalOptions", "evaluate", "markdown", "model_rows"]

F32 = NDArray[np.float32]
METRICS = ("apd", "ade", "fde", "mmade", "mmfde", "apd_legs", "apd_upper")
UPPER = np.setdiff1d(np.arange(POSE_DIM), LEG_COLUMNS)


@dataclass(frozen=True)
class MotionEvalOptions:
    models: Sequence[str]
    motions: Sequence[str] = ()  # motion files; empty: the split's clips
    split: str = "test"
    data: str | None = None
    stride: int = 5
    mm_threshold: float = 0.2  # chosen on val (mean group 3.2 windows at stride 10; 0.5 groups 55)
    seed: int = 0
    rows: Sequence[str] = field(default_factory=tuple)  # empty: all
    tracked: int = 0  # windows whose DLow samples (first model) are also followed by the simulated humanoid


def model_rows(folder: str | Path) -> list[str]:
    """The rows a model folder gives, from its card's training arguments."""
    card = read_card(folder)
    args = card.training.get("arguments", {})
    if float(args.get("lambda_s", 0.0)) > 0.0:
        return ["DLow, legs alike"]
    if float(args.get("lambda_d", 1.0)) == 0.0 and float(args.get("lambda_r", 1.0)) == 0.0:
        return ["DLow w/o E_d, E_r"]  # the KL term alone (Table 9.2's last row)
    if float(args.get("lambda_d", 1.0)) == 0.0:
        return ["DLow w/o E_d"]
    if float(args.get("lambda_r", 1.0)) == 0.0:
        return ["DLow w/o E_r"]
    return ["cVAE", "DSF", "DLow"]


def _sets(f: MotionForecaster, sampler: str, past: F32, rng: np.random.Generator, batch: int = 64) -> F32:
    """K futures (n, K, T, V) of normalised pasts (n, H, V) with `f`'s sampler, `batch` pasts at a time."""
    assert sampler == f.sampler
    return np.concatenate([f.sample_normalised(past[i : i + batch], rng) for i in range(0, len(past), batch)])


def _score(sets: F32, past: F32, future: F32, groups: list[NDArray[np.intp]]) -> dict[str, float]:
    s, gt = sets.astype(np.float64), future.astype(np.float64)
    return {
        "apd": float(np.mean([metrics.apd(x) for x in s])),
        "ade": float(np.mean([metrics.ade(x, y) for x, y in zip(s, gt, strict=True)])),
        "fde": float(np.mean([metrics.fde(x, y) for x, y in zip(s, gt, strict=True)])),
        "mmade": metrics.mmade(s, gt, groups),
        "mmfde": metrics.mmfde(s, gt, groups),
        "apd_legs": float(np.mean([metrics.apd(x[..., LEG_COLUMNS]) for x in s])),  # §9.4.2: legs alike,
        "apd_upper": float(np.mean([metrics.apd(x[..., UPPER]) for x in s])),  # the upper body diverse
    }


def _windows(o: MotionEvalOptions) -> MotionWindows:
    h = Humanoid()
    if o.motions:
        return load_windows("files", h, data=o.data, keys=[], files=list(o.motions), stride=o.stride)
    return load_windows(o.split, h, data=o.data, stride=o.stride)


def evaluate(o: MotionEvalOptions) -> dict[str, Any]:
    if not o.models:
        raise ForecastError("no model folders given (--models: folders written by `physpose train motion`)")
    windows = _windows(o)
    past, future, _ = windows.take()
    groups = metrics.multimodal_groups(past, o.mm_threshold, window="last")
    per_row: dict[str, dict[str, dict[str, float]]] = {}  # "name|K" -> folder -> metrics
    for i, folder in enumerate(o.models):
        for row in model_rows(folder):
            if o.rows and row not in o.rows:
                continue
            sampler = {"cVAE": "cvae", "DSF": "dsf"}.get(row, "dlow")
            f = MotionForecaster(folder, sampler)  # the card's K
            rng = np.random.default_rng([o.seed, i])
            per_row.setdefault(f"{row}|{f.k}", {})[str(folder)] = _score(
                _sets(f, sampler, past, rng), past, future, groups
            )
    summary = {}
    for key, by_folder in per_row.items():
        vals = {m: np.array([r[m] for r in by_folder.values()]) for m in METRICS}
        summary[key] = {
            "models": list(by_folder),
            "mean": {m: float(v.mean()) for m, v in vals.items()},
            "std": {m: float(v.std()) for m, v in vals.items()},
            "per_model": by_folder,
        }
    tracked = _tracked(o, windows) if o.tracked > 0 else None
    return {
        "tracked": tracked,
        "windows": len(past),
        "sequences": windows.names,
        "split": "files" if o.motions else o.split,
        "stride": o.stride,
        "mm_threshold": o.mm_threshold,
        "mm_mean_group_size": float(np.mean([len(g) for g in groups])),
        "rows": summary,
    }


def _tracked(o: MotionEvalOptions, windows: MotionWindows) -> dict[str, Any]:
    """Foot sliding and ground penetration of kinematic against physically tracked samples (§3 of issue 13)."""
    h = Humanoid()
    f = MotionForecaster(o.models[0], "dlow")
    rows = np.linspace(0, len(windows) - 1, o.tracked).round().astype(int)
    keys = (
        "fs_kinematic",
        "gp_kinematic",
        "fs_tracked",
        "gp_tracked",
        "residual_force",
        "residual_torque",
        "resets",
        "ik_ms",
        "track_ms",
    )
    per: dict[str, list[float]] = {k: [] for k in (*keys, "deviation_mm")}
    for n, r in enumerate(rows):
        s, a = windows.index[r]
        pos = windows.positions[s][a : a + f.past_frames]
        heading = float(windows.yaws[s][a + f.past_frames - 1])
        q0 = h.model.qpos0.copy()
        q0[:3] = pos[-1, 0]
        q0[3:7] = [np.cos(heading / 2), 0.0, 0.0, np.sin(heading / 2)]
        q_now = fit_positions(h, pos, q0, iterations=10)[-1]  # the person's pose now, from its bodies
        forecast = f.forecast(pos, heading, np.random.default_rng([o.seed, n]))
        for sample in forecast.positions:
            t = track_sample(h, sample, q_now)
            for k in keys:
                per[k].append(float(getattr(t, k)))
            per["deviation_mm"].append(float(1e3 * np.linalg.norm(t.tracked - t.kinematic, axis=-1).mean()))
        sys.stderr.write(f"\rtracked forecasts: window {n + 1}/{len(rows)}")
    sys.stderr.write("\n")
    return {
        "model": str(o.models[0]),
        "windows": len(rows),
        "samples": len(per["ik_ms"]),
        "mean": {k: float(np.mean(v)) for k, v in per.items()},
        "median_ms": {k: float(np.median(per[k])) for k in ("ik_ms", "track_ms")},
    }


ORDER = ("cVAE", "DSF", "DLow", "DLow w/o E_d", "DLow w/o E_r", "DLow w/o E_d, E_r", "DLow, legs alike")


def markdown(results: dict[str, Any]) -> str:
    rows = results["rows"]
    ks = sorted({int(k.split("|")[1]) for k in rows})
    lines = [
        f"Motion forecasts on {results['windows']} windows ({results['split']}, stride {results['stride']}, "
        f"{len(results['sequences'])} sequences); MMADE/MMFDE groups: last past pose within "
        f"{results['mm_threshold']} m (mean {results['mm_mean_group_size']:.1f} windows); metres, mean ± std over "
        "models (seeds); APD higher is more diverse, the others lower is better:",
        "",
        "| method | K | APD | ADE | FDE | MMADE | MMFDE | APD legs | APD upper body | models |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for k in ks:
        for name in ORDER:
            r = rows.get(f"{name}|{k}")
            if r is None:
                continue
            cells = [f"{r['mean'][m]:.3f} ± {r['std'][m]:.3f}" for m in METRICS]
            lines.append(f"| {name} | {k} | " + " | ".join(cells) + f" | {len(r['models'])} |")
    t = results.get("tracked")
    if t:
        m = t["mean"]
        lines += [
            "",
            f"Physically tracked DLow samples ({t['samples']} samples of {t['windows']} windows, {t['model']}): the "
            "inverse-dynamics expert follows each kinematic sample (its IK qpos) in a world of its own:",
            "",
            "| samples | foot sliding (mm) | ground penetration (mm) | residual force (N) | residual torque (N m) | "
            "resets per sample | tracked vs kinematic (mm) | ms per sample (IK + tracking, median) |",
            "|---|---|---|---|---|---|---|---|",
            f"| kinematic | {m['fs_kinematic']:.1f} | {m['gp_kinematic']:.1f} | - | - | - | - | - |",
            f"| tracked | {m['fs_tracked']:.1f} | {m['gp_tracked']:.1f} | {m['residual_force']:.0f} | "
            f"{m['residual_torque']:.0f} | "
            f"{m['resets']:.2f} | {m['deviation_mm']:.0f} | {t['median_ms']['ik_ms']:.0f} + "
            f"{t['median_ms']['track_ms']:.0f} |",
        ]
    return "\n".join(lines)
