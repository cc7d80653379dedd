"""Model cards of the trajectory forecasters: a JSON file beside each ONNX model, checked at load."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

from physpose.resources import sha256_file
from physpose.trajectories.data import fold_dir
from physpose.trajectories.errors import TrajectoryDataNotFound, TrajectoryError

__all__ = ["CARD_KEYS", "data_hashes", "read_card", "write_card"]

CARD_KEYS = ("model", "fold", "sha256", "inputs", "outputs", "past_steps", "future_steps", "dt", "samples", "dz")


def data_hashes(fold: str, data: str | Path | None = None) -> dict[str, str]:
    """sha256 of every scene file of a fold, `<split>/<file>` → hash (train, val and test)."""
    root = fold_dir(fold, data)
    splits = ("train", "val", "test")
    return {f"{split}/{f.name}": sha256_file(f) for split in splits for f in sorted((root / split).glob("*.txt"))}


def write_card(onnx_path: str | Path, extra: dict[str, Any]) -> Path:
    """`<model>.json` beside `onnx_path`, with its hash and interface; `extra` adds training facts.

    Unless `extra` has them: `output`, where the model was written (absolute), and `data_sha256`,
    the hashes of the fold's scene files (`data_hashes`) when the data is there.
    """
    onnx_path = Path(onnx_path)
    args = extra.get("arguments", {})
    extra = {"output": str(onnx_path.resolve()), **extra}
    if "data_sha256" not in extra and extra.get("fold"):
        with contextlib.suppress(FileNotFoundError, ValueError):  # no data here: the card says nothing of it
            extra["data_sha256"] = data_hashes(str(extra["fold"]), args.get("data"))
    card: dict[str, Any] = {
        "model": "AgentFormer CVAE with DLow trajectory sampler (reimplemented from the thesis, ch. 9-10)",
        "fold": extra.get("fold"),
        "sha256": sha256_file(onnx_path),
        "inputs": {
            "past": "agents x 8 x 2 float32, metres, centred on the mean of all past positions",
            "eps": "K x agents x dz float32, standard normal noise (the DLow sampler reads eps[0])",
        },
        "outputs": {"samples": "K x agents x 12 x 2 float32, same frame as past"},
        "past_steps": 8,
        "future_steps": 12,
        "dt": 0.4,
        "samples": args.get("k", 20),
        "dz": args.get("dz"),
        "licence": "weights trained by physpose on ETH/UCY (research use); code written from the thesis text",
        **{k: v for k, v in extra.items() if k not in ("fold",)},
    }
    path = onnx_path.with_suffix(".json")
    path.write_text(json.dumps(card, indent=1) + "\n")
    return path


def read_card(onnx_path: str | Path) -> dict[str, Any]:
    """The card of `onnx_path`, refusing a missing key or a hash that does not match the model file."""
    onnx_path = Path(onnx_path)
    path = onnx_path.with_suffix(".json")
    if not path.is_file():
        raise TrajectoryDataNotFound(f"model card {path} not found beside {onnx_path}")
    card: dict[str, Any] = json.loads(path.read_text())
    missing = [k for k in CARD_KEYS if k not in card]
    if missing:
        raise TrajectoryError(f"{path}: missing keys {missing}")
    if card["sha256"] != sha256_file(onnx_path):
        raise TrajectoryError(f"{onnx_path}: sha256 does not match its card {path}")
    return card
