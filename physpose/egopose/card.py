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

EgoCard is a physpose.cards.ModelCard: reading, writing, the files' hashes and the error
(PolicyCardError: a ModelCardError and a PolicyError) come from there.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from physpose.cards import ModelCard
from physpose.egopose.matching import MatchSettings
from physpose.errors import PolicyCardError
from physpose.flow import FlowSettings
from physpose.humanoid.control import ResidualBound
from physpose.policies.action import ActionSpace
from physpose.policies.failsafe import THESIS_CONSECUTIVE, THESIS_KAPPA

__all__ = ["CARD_NAME", "NETWORKS", "OPTIONAL_NETWORKS", "EgoCard", "default_model_dir", "read_card", "write_card"]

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
# networks a card may have: the tracked mode's learned forecaster (the kinematic baseline's architecture,
# trained on the tracked estimates of the training sequences: physpose.training.ego_forecaster)
OPTIONAL_NETWORKS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "forecaster_encoder": (("states",), ("h",)),
    "forecaster_step": (("state", "h"), ("next_state", "h_out")),
}
LICENCE = (
    "weights trained by physpose on the shared motion clips (MIT / zlib) rendered in physpose's "
    "own scenes; code written from the thesis text"
)


@dataclass
class EgoCard(ModelCard, kind="egopose"):
    title: ClassVar[str] = "EgoPose"
    card_name: ClassVar[str] = CARD_NAME
    hint: ClassVar[str] = "train one with `physpose train ego`"
    networks = NETWORKS
    error = PolicyCardError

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
    fail_safe_kappa: float = THESIS_KAPPA  # the value fail-safe's threshold and the low frames in a row that
    fail_safe_consecutive: int = THESIS_CONSECUTIVE  # fire it, calibrated on val by training
    licence: str = field(default=LICENCE, kw_only=True)

    @property
    def bound(self) -> ResidualBound:
        return self.action.bound

    @property
    def has_forecaster(self) -> bool:
        """The card names the tracked mode's learned forecaster (both of its networks)."""
        return all(n in self.files for n in OPTIONAL_NETWORKS)

    def networks_entry(self) -> dict[str, dict[str, list[str]]]:
        present = {k: v for k, v in OPTIONAL_NETWORKS.items() if k in self.files}
        return {k: {"inputs": list(v[0]), "outputs": list(v[1])} for k, v in {**self.networks, **present}.items()}

    def check(self) -> None:
        partial = [n for n in OPTIONAL_NETWORKS if n in self.files]
        if partial and not self.has_forecaster:
            self.fail(f"names {', '.join(partial)} but not all of {', '.join(OPTIONAL_NETWORKS)}")

    def named_files(self) -> dict[str, str]:
        return {**self.files, "database": self.database}

    def to_dict(self) -> dict[str, Any]:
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
            "networks": self.networks_entry(),
            **self.shared_entries(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], path: Path) -> EgoCard:
        return cls(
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
            fail_safe_kappa=float(d.get("fail_safe", {}).get("kappa", THESIS_KAPPA)),
            fail_safe_consecutive=int(d.get("fail_safe", {}).get("consecutive", THESIS_CONSECUTIVE)),
            **cls.shared_fields(d),
        )


default_model_dir = EgoCard.default_dir


def write_card(card: EgoCard, folder: str | Path) -> Path:
    """Hashes the networks and the database in `folder` and writes `egopose.json` there."""
    return card.save(folder)


def read_card(folder: str | Path) -> EgoCard:
    """The card in `folder`, refusing a missing file, a missing key or a file whose hash is not the card's."""
    return EgoCard.from_file(folder)
