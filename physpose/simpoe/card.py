"""The model card of a SimPoE policy folder (simpoe.json): the action space, the two input normalisers,
the refinement's iterations and scales, the fail-safe's calibration, the network files and their hashes.

SimpoeCard is a physpose.cards.ModelCard: reading, writing, the files' hashes and PolicyCardError (a
PolicyError) come from there."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from physpose.cards import ModelCard
from physpose.errors import PolicyCardError
from physpose.policies.action import ActionSpace
from physpose.policies.normalizer import Normalizer
from physpose.simpoe.features import CONTROL_FEATURES, REFINE_FEATURES, REFINE_OUTPUT

__all__ = ["CARD_NAME", "NETWORKS", "SimpoeCard", "default_model_dir", "read_card", "write_card"]

Array = NDArray[np.float64]

CARD_NAME = "simpoe.json"
NETWORKS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "refine": (("z",), ("dq",)),
    "control": (("feature",), ("action",)),
    "value": (("feature",), ("value",)),
}
LICENCE = (
    "weights trained by physpose on the shared motion clips (MIT / zlib) in physpose's own "
    "simulation; code written from the thesis text"
)


@dataclass
class SimpoeCard(ModelCard, kind="simpoe"):
    title: ClassVar[str] = "SimPoE"
    card_name: ClassVar[str] = CARD_NAME
    hint: ClassVar[str] = "train one with `physpose train simpoe`"
    networks = NETWORKS
    error = PolicyCardError

    action: ActionSpace
    refine_norm: Normalizer
    control_norm: Normalizer
    iterations: int = 5
    update_scale: Array = field(default_factory=lambda: np.ones(REFINE_OUTPUT))  # dq = U(z) * scale
    value_scale: float = 1.0  # value = V(feature) * scale (returns of rewards in [0, 1])
    fail_safe_kappa: float = 0.0  # value below this for `consecutive` frames resets; 0: off
    fail_safe_consecutive: int = 2
    licence: str = field(default=LICENCE, kw_only=True)

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": "SimPoE (thesis ch. 5): kinematic refinement unit and kinematics-aware control generation "
            "unit over the inverse-dynamics expert; reimplemented from the thesis text",
            "action": self.action.to_dict(),
            "refine": {
                "iterations": self.iterations,
                "update_scale": self.update_scale.tolist(),
                "features": "physpose.simpoe.policy.refine_features",
                "normalizer": self.refine_norm.to_dict(),
            },
            "control": {
                "features": "physpose.simpoe.policy.control_features",
                "normalizer": self.control_norm.to_dict(),
                "value_scale": self.value_scale,
            },
            "fail_safe": {"kappa": self.fail_safe_kappa, "consecutive": self.fail_safe_consecutive},
            "networks": self.networks_entry(),
            **self.shared_entries(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: Path) -> SimpoeCard:
        return cls(
            action=ActionSpace.from_dict(d["action"]),
            refine_norm=Normalizer.from_dict(d["refine"]["normalizer"]),
            control_norm=Normalizer.from_dict(d["control"]["normalizer"]),
            iterations=int(d["refine"]["iterations"]),
            update_scale=np.asarray(d["refine"]["update_scale"], dtype=np.float64),
            value_scale=float(d["control"]["value_scale"]),
            fail_safe_kappa=float(d["fail_safe"]["kappa"]),
            fail_safe_consecutive=int(d["fail_safe"]["consecutive"]),
            **cls.shared_fields(d),
        )

    def check(self) -> None:
        if self.refine_norm.mean.size != REFINE_FEATURES or self.control_norm.mean.size != CONTROL_FEATURES:
            self.fail("normalizer sizes do not match this version's features")


default_model_dir = SimpoeCard.default_dir


def write_card(card: SimpoeCard, folder: str | Path) -> Path:
    """Hashes the networks in `folder` and writes `simpoe.json` there."""
    return card.save(folder)


def read_card(folder: str | Path) -> SimpoeCard:
    """The card in `folder`; a missing file, a missing key or a file of another hash is a PolicyCardError."""
    return SimpoeCard.from_file(folder)
