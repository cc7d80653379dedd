"""The motion forecasting model card: one JSON beside the ONNX networks that says how to feed them.

`physpose train motion` writes it and the run time reads it, so samples are never drawn differently from
how the networks were trained. The networks (all float32, batch dimension free):

* ``past_encoder``: past (B, H, V) -> context (B, C), the CVAE's GRU encoding of the past motion;
* ``decoder``: context (B, C), last (B, V) = the last past pose, z (B, n_z) -> future (B, T, V);
* ``dlow``: past (B, H, V), eps (B, n_z) -> z (B, K, n_z), DLow's K latent codes from one shared eps;
* ``dsf``: past (B, H, V) -> z (B, N, n_z), the DSF's N latent codes (greedy DPP MAP picks fewer).

Random CVAE sampling is ``decoder(past_encoder(past), past[:, -1], z)`` with z ~ N(0, I). Poses are the
root-relative joint positions of physpose.forecasting.windows (V = 3 * len(joints)), in metres, heading-
normalised; the networks normalise internally (the card's `normaliser` is what they use).

MotionCard is a physpose.cards.ModelCard: reading, writing, the files' hashes and the error come from there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from physpose.cards import ModelCard
from physpose.errors import ModelCardError

__all__ = ["CARD_NAME", "NETWORKS", "MotionCard", "MotionCardError", "default_model_dir", "read_card", "write_card"]

CARD_NAME = "motion.json"
# network -> (inputs, outputs)
NETWORKS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "past_encoder": (("past",), ("context",)),
    "decoder": (("context", "last", "z"), ("future",)),
    "dlow": (("past", "eps"), ("z",)),
    "dsf": (("past",), ("z",)),
}
LICENCE = "weights trained by physpose on the shared motion clips (MIT / zlib); code written from the thesis text"


class MotionCardError(ModelCardError):
    """A missing or mismatched motion model card or network file."""


@dataclass
class MotionCard(ModelCard, kind="motion"):
    title: ClassVar[str] = "motion"
    card_name: ClassVar[str] = CARD_NAME
    hint: ClassVar[str] = "train one with `physpose train motion`"
    networks = NETWORKS
    error: ClassVar[type[ModelCardError]] = MotionCardError

    joints: list[str]
    fps: float = 30.0
    past_frames: int = 15
    future_frames: int = 60
    nz: int = 32
    context_size: int = 128
    k: int = 10  # DLow's samples per eps
    dsf_n: int = 20  # DSF's ground set size
    dsf: dict[str, float] = field(default_factory=dict)  # similarity scale k, quality omega, radius R
    normaliser: dict[str, list[float]] = field(default_factory=dict)  # mean, std (V,)
    licence: str = field(default=LICENCE, kw_only=True)
    clips: dict[str, list[dict[str, Any]]] = field(default_factory=dict)  # split -> ClipEntry.to_json rows

    @property
    def pose_dim(self) -> int:
        return 3 * len(self.joints)

    def shapes(self) -> dict[str, dict[str, list[str | int]]]:
        """Each network's tensors and their shapes, "B" the free batch dimension."""
        h, t, v, nz, c = self.past_frames, self.future_frames, self.pose_dim, self.nz, self.context_size
        past: list[str | int] = ["B", h, v]
        return {
            "past_encoder": {"past": past, "context": ["B", c]},
            "decoder": {"context": ["B", c], "last": ["B", v], "z": ["B", nz], "future": ["B", t, v]},
            "dlow": {"past": past, "eps": ["B", nz], "z": ["B", self.k, nz]},
            "dsf": {"past": past, "z": ["B", self.dsf_n, nz]},
        }

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": "CVAE of future root-relative joint positions given the past (thesis §9.4) with the DLow "
            "(§9.3-9.4.1) and DSF (ch. 8) samplers; reimplemented from the thesis text",
            "pose": "physpose.forecasting.windows: joints relative to the pelvis, heading-normalised (the last past "
            "frame faces +x), metres",
            "joints": self.joints,
            "fps": self.fps,
            "past_frames": self.past_frames,
            "future_frames": self.future_frames,
            "pose_dim": self.pose_dim,
            "nz": self.nz,
            "context_size": self.context_size,
            "k": self.k,
            "dsf_n": self.dsf_n,
            "dsf": self.dsf,
            "normaliser": self.normaliser,
            "networks": self.networks_entry(),
            "shapes": self.shapes(),  # per network: tensor -> shape
            "files": self.files,
            "sha256": self.sha256,
            "clips": self.clips,
            "licence": self.licence,
            "training": self.training,
            "metrics": self.metrics,
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: Path) -> MotionCard:
        return cls(
            joints=[str(j) for j in d["joints"]],
            fps=float(d["fps"]),
            past_frames=int(d["past_frames"]),
            future_frames=int(d["future_frames"]),
            nz=int(d["nz"]),
            context_size=int(d["context_size"]),
            k=int(d["k"]),
            dsf_n=int(d["dsf_n"]),
            dsf={str(k): float(v) for k, v in d["dsf"].items()},
            normaliser={str(k): [float(x) for x in v] for k, v in d["normaliser"].items()},
            clips=dict(d.get("clips", {})),
            **cls.shared_fields(d),
        )

    def check(self) -> None:
        for key in ("mean", "std"):
            if len(self.normaliser.get(key, [])) != self.pose_dim:
                self.fail(f"normaliser {key!r} must have {self.pose_dim} values")


default_model_dir = MotionCard.default_dir


def write_card(card: MotionCard, folder: str | Path) -> Path:
    """Hashes the networks in `folder` and writes `motion.json` there."""
    return card.save(folder)


def read_card(folder: str | Path) -> MotionCard:
    """The card in `folder`, refusing a missing card or key, a missing network file, or one whose sha256 is not
    the card's."""
    return MotionCard.from_file(folder)
