"""The evaluation table: this model beside the constant-velocity baselines and the published rows.

Sample i of a fold is forecast with sampling seed `offset * len(samples) + i` (the DLow sampler's and
the heading noise's ε), so each seed offset is a reproducible, disjoint draw of the K = 20 samples;
several offsets give the spread of best-of-20 over sampling seeds of one trained model (not over
training seeds). Offset 0 is the committed table's draw.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from physpose.trajectories.baselines import CVM_S_SIGMA_DEG
from physpose.trajectories.card import read_card
from physpose.trajectories.eth_ucy import FOLDS, Sample, load_fold
from physpose.trajectories.forecaster import AgentFormerForecaster, ConstantVelocity, CvmS, Forecaster, model_path
from physpose.trajectories.metrics import Errors, agent_errors, summarize

__all__ = ["CVM_S", "METHODS", "PUBLISHED", "EvalResults", "evaluate", "model_rows", "run", "table", "write_json"]

# ADE/FDE (m), best of 20, from /work/shared/data/README.md (AgentFormer's README, Trajectron++'s paper)
PUBLISHED: dict[str, dict[str, tuple[float, float]]] = {  # fold (or "mean") -> (ADE, FDE)
    "AgentFormer (published, corrected code)": {
        "eth": (0.45, 0.75),
        "hotel": (0.14, 0.22),
        "univ": (0.25, 0.45),
        "zara1": (0.18, 0.30),
        "zara2": (0.14, 0.24),
        "mean": (0.23, 0.39),
    },
    # the mean as issue 27 quotes it (per-fold figures not at hand here); on their own protocol, not
    # AgentFormer's: partial futures of 2-11 steps scored too (physpose.trajectories.protocols)
    "CVM-S (published mean, Schöller et al. 2020, own protocol)": {"mean": (0.28, 0.56)},
    "Trajectron++ (published)": {
        "eth": (0.39, 0.83),
        "hotel": (0.12, 0.21),
        "univ": (0.20, 0.44),
        "zara1": (0.15, 0.33),
        "zara2": (0.11, 0.25),
        "mean": (0.19, 0.41),
    },
}
MODEL = "AgentFormer, this model"
CV = "constant velocity (K=1)"
CV_NOISE = "constant velocity + heading noise (K=20)"
CVM_S = f"CVM-S (Schöller et al. 2020, K=20, sigma {CVM_S_SIGMA_DEG:g} deg chosen on val)"
METHODS = (MODEL, CV, CV_NOISE, CVM_S)


def evaluate(forecaster: Forecaster, samples: Sequence[Sample], seed_offset: int = 0) -> Errors:
    """Best-of-K errors over all agents of `samples`; sample i is drawn with seed offset·len + i (reproducible)."""
    rows = []
    base = seed_offset * len(samples)
    for i, s in enumerate(samples):
        pred, _ = forecaster.forecast(s.past + s.centre, seed=base + i)
        rows.append(agent_errors(pred - s.centre, s.future))
    return summarize(rows)


@dataclass
class EvalResults:
    split: str
    folds: list[str]
    max_group: int
    seed_offsets: list[int]
    errors: dict[str, dict[str, list[Errors]]] = field(default_factory=dict)  # method → fold → per seed offset
    samples: dict[str, int] = field(default_factory=dict)
    models: dict[str, dict[str, Any]] = field(default_factory=dict)  # fold → what its card says

    def fold_mean(self, method: str) -> list[tuple[float, float]] | None:
        """Per seed offset, the mean over the folds of (ADE, FDE); None unless every fold has the method."""
        per = self.errors.get(method, {})
        if len(per) != len(self.folds):
            return None
        n = len(next(iter(per.values())))
        return [
            (float(np.mean([per[f][k].ade for f in self.folds])), float(np.mean([per[f][k].fde for f in self.folds])))
            for k in range(n)
        ]


def run(
    folds: Sequence[str],
    split: str = "test",
    data: str | Path | None = None,
    models: str | Path | None = None,
    max_group: int = 16,
    seed_offsets: Sequence[int] = (0,),
) -> EvalResults:
    """This model (where trained) and the baselines on each fold, once per sampling seed offset."""
    res = EvalResults(split, list(folds), max_group, list(seed_offsets), {m: {} for m in METHODS})
    for fold in folds:
        samples = load_fold(fold, split, data)
        res.samples[fold] = len(samples)
        path = model_path(fold, models)
        if path.is_file():
            model = AgentFormerForecaster(path, threads=2, max_group=max_group)
            res.errors[MODEL][fold] = [evaluate(model, samples, k) for k in seed_offsets]
            card = read_card(path)
            res.models[fold] = {
                "path": str(path),
                "sha256": card.sha256["model"],
                "parameters": card.facts.get("parameters"),
                "size_mb": round(path.stat().st_size / 1e6, 2),
                "train_seconds": card.facts.get("train_seconds"),
                "val_ade": card.facts.get("val_ade"),
                "val_fde": card.facts.get("val_fde"),
            }
        res.errors[CV][fold] = [evaluate(ConstantVelocity(1), samples)]  # deterministic: one draw
        res.errors[CV_NOISE][fold] = [evaluate(ConstantVelocity(20), samples, k) for k in seed_offsets]
        res.errors[CVM_S][fold] = [evaluate(CvmS(20), samples, k) for k in seed_offsets]
    return res


def _cell(pairs: Sequence[tuple[float, float]]) -> str:
    a = np.array(pairs)
    text = f"{a[:, 0].mean():.3f}/{a[:, 1].mean():.3f}"
    if len(a) > 1:
        text += f" ± {a[:, 0].std(ddof=1):.3f}/{a[:, 1].std(ddof=1):.3f}"
    return text


def table(res: EvalResults) -> str:
    """A markdown table: rows are methods, columns the folds and the mean of the fold means."""
    folds, cols = res.folds, [*res.folds, "mean"]
    spread = " (mean ± std over seed offsets)" if len(res.seed_offsets) > 1 else ""
    lines = [
        f"| method ({res.split}; ADE/FDE in m; best of K=20 unless noted){spread} | " + " | ".join(cols) + " |",
        "|---" * (len(cols) + 1) + "|",
    ]
    for name in METHODS:
        per = res.errors[name]
        cells = [_cell([(e.ade, e.fde) for e in per[f]]) if f in per else "not trained" for f in folds]
        mean = res.fold_mean(name)
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {_cell(mean) if mean else '–'} |")
    if res.split == "test":
        for name, pub in PUBLISHED.items():
            mean_pub = f"{pub['mean'][0]:.2f}/{pub['mean'][1]:.2f}" if list(folds) == list(FOLDS) else "–"
            lines.append(
                f"| {name} | "
                + " | ".join(f"{pub[f][0]:.2f}/{pub[f][1]:.2f}" if f in pub else "–" for f in folds)
                + f" | {mean_pub} |"
            )
    lines.append("")
    lines.extend(model_rows(res))
    lines.append("")
    agents = {f: res.errors[CV][f][0].agents for f in folds}
    lines.append(
        "samples (agents) per fold: "
        + ", ".join(f"{f} {res.samples[f]} ({agents[f]})" for f in folds)
        + "; AgentFormer forecasts scenes "
        + (f"in groups of at most {res.max_group} nearby agents" if res.max_group > 0 else "as one group")
        + f"; sampling seed offsets {', '.join(map(str, res.seed_offsets))}"
    )
    return "\n".join(lines)


def model_rows(res: EvalResults) -> list[str]:
    """What each fold's model card says: size, training time, val numbers."""
    out = ["| model | parameters | ONNX size | training (s) | val ADE/FDE (300 samples) |", "|---|---|---|---|---|"]
    for fold in res.folds:
        m = res.models.get(fold)
        if m is None:
            out.append(f"| {fold} | not trained | | | |")
            continue
        val = f"{m.get('val_ade') or float('nan'):.3f}/{m.get('val_fde') or float('nan'):.3f}"
        out.append(f"| {fold} | {m['parameters']} | {m['size_mb']:.1f} MB | {m['train_seconds']} | {val} |")
    return out


def write_json(res: EvalResults, path: str | Path) -> Path:
    """Every number of `res` as JSON: per fold and method the per-offset ADE/FDE, their mean and spread."""

    def stats(pairs: Sequence[tuple[float, float]]) -> dict[str, Any]:
        a = np.array(pairs)
        sd = a.std(axis=0, ddof=1) if len(a) > 1 else np.zeros(2)
        return {
            "ade": [round(float(x), 5) for x in a[:, 0]],
            "fde": [round(float(x), 5) for x in a[:, 1]],
            "ade_mean": round(float(a[:, 0].mean()), 5),
            "fde_mean": round(float(a[:, 1].mean()), 5),
            "ade_std": round(float(sd[0]), 5),
            "fde_std": round(float(sd[1]), 5),
        }

    out: dict[str, Any] = {
        "split": res.split,
        "max_group": res.max_group,
        "seed_offsets": res.seed_offsets,
        "seed_rule": "sample i of a fold is drawn with sampling seed offset * samples + i",
        "folds": {},
        "mean": {},
        "models": res.models,
    }
    for fold in res.folds:
        methods = {n: stats([(e.ade, e.fde) for e in res.errors[n][fold]]) for n in METHODS if fold in res.errors[n]}
        agents = res.errors[CV][fold][0].agents
        out["folds"][fold] = {"samples": res.samples[fold], "agents": agents, "methods": methods}
    for name in METHODS:
        mean = res.fold_mean(name)
        if mean:
            out["mean"][name] = stats(mean)
    if res.split == "test":
        out["published"] = {n: {f: list(v) for f, v in pub.items()} for n, pub in PUBLISHED.items()}
    path = Path(path)
    path.write_text(json.dumps(out, indent=1) + "\n")
    return path
