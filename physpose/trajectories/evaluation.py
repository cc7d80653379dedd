"""The evaluation table: this model beside the constant-velocity baselines and the published rows."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from physpose.trajectories.card import read_card
from physpose.trajectories.data import FOLDS, Sample, load_fold
from physpose.trajectories.forecaster import AgentFormerForecaster, ConstantVelocity, Forecaster, model_path
from physpose.trajectories.metrics import Errors, agent_errors, summarize

__all__ = ["PUBLISHED", "evaluate", "model_rows", "table"]

# ADE/FDE (m), best of 20, from /work/shared/data/README.md (AgentFormer's README, Trajectron++'s paper)
PUBLISHED: dict[str, dict[str, tuple[float, float]]] = {
    "AgentFormer (published, corrected code)": {
        "eth": (0.45, 0.75),
        "hotel": (0.14, 0.22),
        "univ": (0.25, 0.45),
        "zara1": (0.18, 0.30),
        "zara2": (0.14, 0.24),
        "mean": (0.23, 0.39),
    },
    "Trajectron++ (published)": {
        "eth": (0.39, 0.83),
        "hotel": (0.12, 0.21),
        "univ": (0.20, 0.44),
        "zara1": (0.15, 0.33),
        "zara2": (0.11, 0.25),
        "mean": (0.19, 0.41),
    },
}


def evaluate(forecaster: Forecaster, samples: Sequence[Sample]) -> Errors:
    """Best-of-K errors over all agents of `samples`; sample i is drawn with seed i (reproducible)."""
    rows = []
    for i, s in enumerate(samples):
        pred, _ = forecaster.forecast(s.past + s.centre, seed=i)
        rows.append(agent_errors(pred - s.centre, s.future))
    return summarize(rows)


def table(
    folds: Sequence[str],
    split: str = "test",
    data: str | Path | None = None,
    models: str | Path | None = None,
    max_group: int = 16,
) -> str:
    """A markdown table: rows are methods, columns the folds and the mean of the fold means."""
    methods: dict[str, dict[str, Errors]] = {
        "AgentFormer, this model": {},
        "constant velocity (K=1)": {},
        "constant velocity + heading noise (K=20)": {},
    }
    base = {
        "constant velocity (K=1)": ConstantVelocity(1),
        "constant velocity + heading noise (K=20)": ConstantVelocity(20),
    }
    counts: dict[str, int] = {}
    for fold in folds:
        samples = load_fold(fold, split, data)
        counts[fold] = len(samples)
        path = model_path(fold, models)
        if path.is_file():
            methods["AgentFormer, this model"][fold] = evaluate(
                AgentFormerForecaster(path, threads=2, max_group=max_group), samples
            )
        for name, f in base.items():
            methods[name][fold] = evaluate(f, samples)
    cols = [*folds, "mean"]
    lines = [
        f"| method ({split}; ADE/FDE in m; best of K=20 unless noted) | " + " | ".join(cols) + " |",
        "|---" * (len(cols) + 1) + "|",
    ]
    for name, per in methods.items():
        cells = [per[f].cell() if f in per else "not trained" for f in folds]
        mean = (
            f"{sum(per[f].ade for f in folds) / len(folds):.2f}/{sum(per[f].fde for f in folds) / len(folds):.2f}"
            if len(per) == len(folds)
            else "–"
        )
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {mean} |")
    if split == "test":
        for name, pub in PUBLISHED.items():
            mean_pub = f"{pub['mean'][0]:.2f}/{pub['mean'][1]:.2f}" if list(folds) == list(FOLDS) else "–"
            lines.append(
                f"| {name} | " + " | ".join(f"{pub[f][0]:.2f}/{pub[f][1]:.2f}" for f in folds) + f" | {mean_pub} |"
            )
    lines.append("")
    lines.extend(model_rows(folds, models))
    lines.append("")
    lines.append(
        "samples (agents) per fold: "
        + ", ".join(f"{f} {counts[f]} ({methods['constant velocity (K=1)'][f].agents})" for f in folds)
        + "; AgentFormer forecasts scenes "
        + (f"in groups of at most {max_group} nearby agents" if max_group > 0 else "as one group")
    )
    return "\n".join(lines)


def model_rows(folds: Sequence[str], models: str | Path | None = None) -> list[str]:
    """What each fold's model card says: size, training time, val numbers."""
    out = ["| model | parameters | ONNX size | training (s) | val ADE/FDE (300 samples) |", "|---|---|---|---|---|"]
    for fold in folds:
        path = model_path(fold, models)
        if not path.is_file():
            out.append(f"| {fold} | not trained | | | |")
            continue
        card = read_card(path)
        size = path.stat().st_size / 1e6
        val = f"{card.get('val_ade', float('nan')):.2f}/{card.get('val_fde', float('nan')):.2f}"
        out.append(
            f"| {fold} | {card.get('parameters', '?')} | {size:.1f} MB | {card.get('train_seconds', '?')} | {val} |"
        )
    return out
