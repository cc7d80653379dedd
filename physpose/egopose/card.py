"""The EgoPose model card: one JSON beside the ONNX networks that says how to feed them.

Training writes it and the run time reads it, so a node can never feed a network differently from how
it was trained: the flow settings (method, grid), the state features' layout, the action space of the
policy's corrections and its residual bound, the motion matching settings and database, the look-ahead,
and each file's sha256; plus what it was trained on (clips, data hashes, steps, wall time) and its val
metrics.

Control (physpose.egopose.matching): the reference is matched from the training motions by the
humanoid's state and the state regressor's reading of the video, the inverse-dynamics controller tracks
it within the bound, and the policy network corrects that action (PD target offsets, residual wrench,
meta-PD gains: physpose.policies.action), fine-tuned by PPO.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from physpose.egopose.matching import MatchSettings
from physpose.flow import FlowSettings
from physpose.humanoid.control import ResidualBound
from physpose.policies.action import ActionSpace
from physpose.policies.onnx import PolicyError
from physpose.resources import sha256_file, share_dir

__all__ = ["CARD_NAME", "NETWORKS", "EgoCard", "default_model_dir", "read_card", "write_card"]

CARD_NAME = "egopose.json"
# network -> (inputs, outputs); shapes in the card's "networks" entry
NETWORKS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "encoder": (("flow", "h", "c"), ("psi", "phi", "h_out", "c_out")),
    "regressor": (("phi",), ("state",)),
    "policy": (("state", "phi"), ("action",)),
    "value": (("state", "phi"), ("value",)),
    "kinematic_encoder": (("states",), ("h",)),
    "kinematic_step": (("state", "h"), ("next_state", "h_out")),
}


def default_model_dir() -> Path:
    return share_dir() / "models" / "egopose"


@dataclass
class EgoCard:
    flow: FlowSettings
    action: ActionSpace
    match: MatchSettings = field(default_factory=MatchSettings)
    database: str = "database.npz"
    state_size: int = 67
    hidden: int = 128  # LSTM sizes of the encoder, the forecast context and the forecast state encoder
    look_ahead: int = 0  # frames of flow after a step that its action sees (latency look_ahead / fps)
    fps: float = 30.0
    forecast_context_frames: int = 30  # past states the kinematic baseline reads
    forecast_steps: int = 90
    fail_safe_kappa: float = 0.6  # the value fail-safe's threshold and the low frames in a row that fire it,
    fail_safe_consecutive: int = 1  # calibrated on val by training
    files: dict[str, str] = field(default_factory=dict)  # network -> file name

    @property
    def bound(self) -> ResidualBound:
        return self.action.bound

    sha256: dict[str, str] = field(default_factory=dict)
    training: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "model": "EgoPose (thesis ch. 4 and 7): causal flow encoder, state regressor, policy, value, "
            "forecasting policy; reimplemented from the thesis text",
            "flow": asdict(self.flow),
            "action": self.action.to_dict(),
            "match": asdict(self.match),
            "database": self.database,
            "control": "motion matching over `database` (physpose.egopose.matching) tracked by the inverse-dynamics "
            "controller within the residual bound; the policy network's output corrects that action",
            "state_size": self.state_size,
            "state_layout": "physpose.humanoid.features.FEATURE_LAYOUT (heading frame)",
            "hidden": self.hidden,
            "look_ahead": self.look_ahead,
            "fps": self.fps,
            "forecast_context_frames": self.forecast_context_frames,
            "forecast_steps": self.forecast_steps,
            "fail_safe": {"kappa": self.fail_safe_kappa, "consecutive": self.fail_safe_consecutive},
            "networks": {k: {"inputs": list(v[0]), "outputs": list(v[1])} for k, v in NETWORKS.items()},
            "files": self.files,
            "sha256": self.sha256,
            "licence": "weights trained by physpose on the shared motion clips (MIT / zlib) rendered in physpose's "
            "own scenes; code written from the thesis text",
            "training": self.training,
            "metrics": self.metrics,
        }


def write_card(card: EgoCard, folder: str | Path) -> Path:
    folder = Path(folder)
    card.sha256 = {k: sha256_file(folder / f) for k, f in card.files.items()}
    card.sha256["database"] = sha256_file(folder / card.database)
    path = folder / CARD_NAME
    path.write_text(json.dumps(card.to_json(), indent=1) + "\n")
    return path


def read_card(folder: str | Path) -> EgoCard:
    """The card in `folder`, refusing a missing file, a missing key or a file whose hash is not the card's."""
    folder = Path(folder)
    path = folder / CARD_NAME
    if not path.is_file():
        raise PolicyError(f"no EgoPose model card {path} (train one with `physpose train ego`)")
    try:
        d = json.loads(path.read_text())
        card = EgoCard(
            flow=FlowSettings(**d["flow"]),
            action=ActionSpace.from_dict(d["action"]),
            match=MatchSettings(**d["match"]),
            database=str(d["database"]),
            state_size=int(d["state_size"]),
            hidden=int(d["hidden"]),
            look_ahead=int(d["look_ahead"]),
            fps=float(d["fps"]),
            forecast_context_frames=int(d["forecast_context_frames"]),
            forecast_steps=int(d["forecast_steps"]),
            fail_safe_kappa=float(d.get("fail_safe", {}).get("kappa", 0.6)),
            fail_safe_consecutive=int(d.get("fail_safe", {}).get("consecutive", 1)),
            files=dict(d["files"]),
            sha256=dict(d["sha256"]),
            training=dict(d.get("training", {})),
            metrics=dict(d.get("metrics", {})),
        )
    except (KeyError, TypeError, ValueError) as err:
        raise PolicyError(f"{path}: not a valid EgoPose card ({err!r})") from err
    missing = [n for n in NETWORKS if n not in card.files]
    if missing:
        raise PolicyError(f"{path}: no file for {', '.join(missing)}")
    return card
