"""Model cards of the trajectory forecasters: a JSON file beside each ONNX model, checked at load.

TrajectoryCard is a physpose.cards.ModelCard (files: {"model": the .onnx beside it}): reading, writing,
the model's hash and the error (TrajectoryCardError, a TrajectoryError) come from there. What training
adds beyond the interface (arguments, curves, val metrics, data hashes, where it was written) is kept in
`facts`, in the card's order.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from physpose.cards import ModelCard
from physpose.errors import ModelCardError
from physpose.resources import sha256_file
from physpose.trajectories.errors import TrajectoryError
from physpose.trajectories.eth_ucy import fold_dir

__all__ = ["CARD_KEYS", "TrajectoryCard", "TrajectoryCardError", "data_hashes", "read_card", "write_card"]

CARD_KEYS = ("model", "fold", "sha256", "inputs", "outputs", "past_steps", "future_steps", "dt", "samples", "dz")
MODEL = "AgentFormer CVAE with DLow trajectory sampler (reimplemented from the thesis, ch. 9-10)"
LICENCE = "weights trained by physpose on ETH/UCY (research use); code written from the thesis text"
INPUTS = {
    "past": "agents x 8 x 2 float32, metres, centred on the mean of all past positions",
    "eps": "K x agents x dz float32, standard normal noise (the DLow sampler reads eps[0]; latent mean: times 0)",
}
OUTPUTS = {"samples": "K x agents x 12 x 2 float32, same frame as past"}


class TrajectoryCardError(ModelCardError, TrajectoryError):
    """A missing or mismatched trajectory model card or model file."""


@dataclass
class TrajectoryCard(ModelCard, kind="agentformer"):
    title: ClassVar[str] = "AgentFormer"
    hint: ClassVar[str] = "train one with `physpose train trajectories`"
    required: ClassVar[tuple[str, ...]] = ("model",)
    error: ClassVar[type[ModelCardError]] = TrajectoryCardError

    fold: str | None
    model: str = MODEL
    inputs: dict[str, str] = field(default_factory=lambda: dict(INPUTS))
    outputs: dict[str, str] = field(default_factory=lambda: dict(OUTPUTS))
    past_steps: int = 8
    future_steps: int = 12
    dt: float = 0.4
    samples: int = 20
    dz: int | None = None
    licence: str = field(default=LICENCE, kw_only=True)
    facts: dict[str, Any] = field(default_factory=dict)  # the card's other keys, in order

    @classmethod
    def locate(cls, where: str | os.PathLike[str]) -> Path:
        """`<model>.json` beside the model (or the card itself)."""
        return Path(where).with_suffix(".json")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: Path) -> TrajectoryCard:
        missing = [k for k in CARD_KEYS if k not in d]
        if missing:
            raise cls.error(f"model card {path}: missing keys {missing}")
        known = (*CARD_KEYS, "licence")
        return cls(
            files={"model": path.with_suffix(".onnx").name},
            sha256={"model": str(d["sha256"])},
            model=str(d["model"]),
            fold=None if d["fold"] is None else str(d["fold"]),
            inputs=dict(d["inputs"]),
            outputs=dict(d["outputs"]),
            past_steps=int(d["past_steps"]),
            future_steps=int(d["future_steps"]),
            dt=float(d["dt"]),
            samples=int(d["samples"]),
            dz=int(d["dz"]),  # the forecaster draws eps of this size
            licence=str(d.get("licence", LICENCE)),
            facts={k: v for k, v in d.items() if k not in known},
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "fold": self.fold,
            "sha256": self.sha256.get("model"),
            "inputs": self.inputs,
            "outputs": self.outputs,
            "past_steps": self.past_steps,
            "future_steps": self.future_steps,
            "dt": self.dt,
            "samples": self.samples,
            "dz": self.dz,
            "licence": self.licence,
            **self.facts,
        }


def data_hashes(fold: str, data: str | Path | None = None) -> dict[str, str]:
    """sha256 of every scene file of a fold, `<split>/<file>` → hash (train, val and test)."""
    root = fold_dir(fold, data)
    splits = ("train", "val", "test")
    return {f"{split}/{f.name}": sha256_file(f) for split in splits for f in sorted((root / split).glob("*.txt"))}


def write_card(onnx_path: str | Path, extra: dict[str, Any]) -> Path:
    """`<model>.json` beside `onnx_path`, with its hash and interface; `extra` adds training facts (and
    overrides the interface's keys it has).

    Unless `extra` has them: `output`, where the model was written (`trained_into`, absolute; a card copied
    into models/ unchanged keeps it), and `data_sha256`, the hashes of the fold's scene files
    (`data_hashes`) when the data is there.
    """
    onnx_path = Path(onnx_path)
    args = extra.get("arguments", {})
    extra = {"output": {"trained_into": str(onnx_path.resolve())}, **extra}
    if "data_sha256" not in extra and extra.get("fold"):
        with contextlib.suppress(FileNotFoundError, ValueError):  # no data here: the card says nothing of it
            extra["data_sha256"] = data_hashes(str(extra["fold"]), args.get("data"))
    interface = ("model", "inputs", "outputs", "past_steps", "future_steps", "dt", "samples", "dz", "licence")
    card = TrajectoryCard(
        files={"model": onnx_path.name},
        fold=extra.get("fold"),
        samples=args.get("k", 20),
        dz=args.get("dz"),
        facts={k: v for k, v in extra.items() if k not in ("fold", "sha256", *interface)},
    )
    for key in interface:
        if key in extra:
            setattr(card, key, extra[key])
    return card.save(onnx_path)


def read_card(onnx_path: str | Path) -> TrajectoryCard:
    """The card of `onnx_path`, refusing a missing key or a hash that does not match the model file."""
    return TrajectoryCard.from_file(onnx_path)
