"""The model card of a SimPoE policy folder (simpoe.json): the action space, the two input normalisers,
the refinement's iterations and scales, the fail-safe's calibration, the network files and their hashes."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.policies.action import ActionSpace
from physpose.policies.normalizer import Normalizer
from physpose.policies.onnx import PolicyError
from physpose.resources import sha256_file, share_dir
from physpose.simpoe.features import CONTROL_FEATURES, REFINE_FEATURES, REFINE_OUTPUT

__all__ = ["CARD_NAME", "NETWORKS", "SimpoeCard", "default_model_dir", "read_card", "write_card"]

Array = NDArray[np.float64]

CARD_NAME = "simpoe.json"
NETWORKS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "refine": (("z",), ("dq",)),
    "control": (("feature",), ("action",)),
    "value": (("feature",), ("value",)),
}


def default_model_dir() -> Path:
    return share_dir() / "models" / "simpoe"


@dataclass
class SimpoeCard:
    action: ActionSpace
    refine_norm: Normalizer
    control_norm: Normalizer
    iterations: int = 5
    update_scale: Array = field(default_factory=lambda: np.ones(REFINE_OUTPUT))  # dq = U(z) * scale
    value_scale: float = 1.0  # value = V(feature) * scale (returns of rewards in [0, 1])
    fail_safe_kappa: float = 0.0  # value below this for `consecutive` frames resets; 0: off
    fail_safe_consecutive: int = 2
    files: dict[str, str] = field(default_factory=dict)
    sha256: dict[str, str] = field(default_factory=dict)
    training: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "model": "SimPoE (thesis ch. 5): kinematic refinement unit and kinematics-aware control generation "
            "unit over the inverse-dynamics expert; reimplemented from the thesis text",
            "action": self.action.to_dict(),
            "refine": {"iterations": self.iterations, "update_scale": self.update_scale.tolist(),
                       "features": "physpose.simpoe.policy.refine_features", "normalizer": self.refine_norm.to_dict()},
            "control": {"features": "physpose.simpoe.policy.control_features",
                        "normalizer": self.control_norm.to_dict(), "value_scale": self.value_scale},
            "fail_safe": {"kappa": self.fail_safe_kappa, "consecutive": self.fail_safe_consecutive},
            "networks": {k: {"inputs": list(v[0]), "outputs": list(v[1])} for k, v in NETWORKS.items()},
            "files": self.files,
            "sha256": self.sha256,
            "licence": "weights trained by physpose on the shared motion clips (MIT / zlib) in physpose's own "
            "simulation; code written from the thesis text",
            "training": self.training,
            "metrics": self.metrics,
        }  # fmt: skip


def write_card(card: SimpoeCard, folder: str | Path) -> Path:
    folder = Path(folder)
    card.sha256 = {k: sha256_file(folder / f) for k, f in card.files.items()}
    path = folder / CARD_NAME
    path.write_text(json.dumps(card.to_json(), indent=1) + "\n")
    return path


def read_card(folder: str | Path) -> SimpoeCard:
    """The card in `folder`; a missing file, a missing key or a file of another hash is a PolicyError."""
    folder = Path(folder)
    path = folder / CARD_NAME
    if not path.is_file():
        raise PolicyError(f"no SimPoE model card {path} (train one with `physpose train simpoe`)")
    try:
        d = json.loads(path.read_text())
        card = SimpoeCard(
            action=ActionSpace.from_dict(d["action"]),
            refine_norm=Normalizer.from_dict(d["refine"]["normalizer"]),
            control_norm=Normalizer.from_dict(d["control"]["normalizer"]),
            iterations=int(d["refine"]["iterations"]),
            update_scale=np.asarray(d["refine"]["update_scale"], dtype=np.float64),
            value_scale=float(d["control"]["value_scale"]),
            fail_safe_kappa=float(d["fail_safe"]["kappa"]),
            fail_safe_consecutive=int(d["fail_safe"]["consecutive"]),
            files=dict(d["files"]),
            sha256=dict(d["sha256"]),
            training=dict(d.get("training", {})),
            metrics=dict(d.get("metrics", {})),
        )
    except (KeyError, TypeError, ValueError) as err:
        raise PolicyError(f"{path}: not a valid SimPoE card ({err!r})") from err
    missing = [n for n in NETWORKS if n not in card.files]
    if missing:
        raise PolicyError(f"{path}: no file for {', '.join(missing)}")
    if card.refine_norm.mean.size != REFINE_FEATURES or card.control_norm.mean.size != CONTROL_FEATURES:
        raise PolicyError(f"{path}: normalizer sizes do not match this version's features")
    return card
