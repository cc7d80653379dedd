"""The learned tracker at run time: `physpose train tracker`'s policy (tracker.onnx) and its card (tracker.json).

The policy maps physpose.simpoe.features.control_features of the simulated state and the next reference frame
to servo-target offsets (`action_scale` rad per unit) on top of its base: PD toward the reference's joint
angles (`base: reference`, no residual force) or the inverse-dynamics expert's plan at `expert_cost` with
its residual bounded by `bound_bw` / `bound_nm` (`base: expert`), planned toward the next frame as in training
(physpose.training.tracker_env). `TrackerPolicy.act(expert, reference, k)` is the action for step k -> k+1;
physpose.humanoid.expert.track takes the policy (`physpose motion track --tracker DIR`). Numpy and onnxruntime
only.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import NDArray

from physpose.cards import ModelCard, default_model_dir
from physpose.errors import ModelCardError
from physpose.humanoid.control import Action, ResidualBound
from physpose.humanoid.env import Physics
from physpose.humanoid.expert import Expert, ExpertSettings
from physpose.humanoid.reference import Reference
from physpose.policies.onnx import OnnxNet
from physpose.simpoe.features import control_features

__all__ = ["TrackerCard", "TrackerCardError", "TrackerPolicy"]

Array = NDArray[np.float64]
BASES = ("reference", "expert")


class TrackerCardError(ModelCardError):
    """A tracker model card that cannot be used."""


@dataclass(kw_only=True)
class TrackerCard(ModelCard, kind="tracker"):
    title: ClassVar[str] = "tracker"
    card_name: ClassVar[str] = "tracker.json"
    hint: ClassVar[str] = "train one with physpose train tracker"
    networks: ClassVar[Mapping[str, tuple[tuple[str, ...], tuple[str, ...]]]] = {"tracker": (("feature",), ("action",))}
    error: ClassVar[type[ModelCardError]] = TrackerCardError

    base: str = "reference"
    expert_cost: float = 30.0
    yaw_omega: float = 2.0  # the expert base's heading and horizontal gains (rad/s), as trained (cards before
    xy_omega: float = 1.0  # these fields: ExpertSettings' defaults, what they were trained with)
    bound_bw: float = 0.05
    bound_nm: float = 10.0
    action_scale: float = 0.25
    feature_size: int = 168

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], path: Path) -> Self:
        return cls(
            base=str(data["base"]),
            expert_cost=float(data["expert_cost"]),
            yaw_omega=float(data.get("yaw_omega", 2.0)),
            xy_omega=float(data.get("xy_omega", 1.0)),
            bound_bw=float(data["bound_bw"]),
            bound_nm=float(data["bound_nm"]),
            action_scale=float(data["action_scale"]),
            feature_size=int(data["feature_size"]),
            path=path,
            **cls.shared_fields(data),
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "base": self.base,
            "expert_cost": self.expert_cost,
            "yaw_omega": self.yaw_omega,
            "xy_omega": self.xy_omega,
            "bound_bw": self.bound_bw,
            "bound_nm": self.bound_nm,
            "action_scale": self.action_scale,
            "feature_size": self.feature_size,
            "networks": self.networks_entry(),
            **self.shared_entries(),
        }

    def check(self) -> None:
        if self.base not in BASES:
            self.fail(f"base must be one of {', '.join(BASES)}, not {self.base!r}")
        positive = (self.action_scale, self.bound_bw, self.bound_nm, self.expert_cost, self.yaw_omega, self.xy_omega)
        if not all(v > 0 for v in positive):
            self.fail("action_scale, bound_bw, bound_nm, expert_cost, yaw_omega and xy_omega must be positive")

    @property
    def bound(self) -> ResidualBound:
        """The expert base's residual bound (the reference base applies no residual)."""
        return ResidualBound(self.bound_bw, self.bound_nm)


class TrackerPolicy:
    """A trained tracker: `act(expert, reference, k)` is its action for step k -> k+1."""

    def __init__(self, folder: str | Path | None = None, threads: int = 1) -> None:
        self.card = TrackerCard.from_file(default_model_dir("tracker") if folder is None else folder)
        self.net = OnnxNet(self.card.file_path("tracker"), self.card.sha256["tracker"], threads)

    def offsets(self, physics: Physics, q_next: Array, v_next: Array) -> Array:
        """The servo-target offsets (nu,) rad for the step toward (q_next, v_next) from the physics' state."""
        f = control_features(physics.humanoid, physics.qpos, physics.qvel, q_next, v_next)
        if f.size != self.card.feature_size:
            raise TrackerCardError(f"model card {self.card.path}: feature of {self.card.feature_size}, got {f.size}")
        a = self.net.run(feature=f[None].astype(np.float32))["action"][0]
        return np.asarray(a, dtype=np.float64) * self.card.action_scale

    @property
    def expert_settings(self) -> ExpertSettings:
        """The expert it was trained on top of (its base `expert`; its residual priced at `expert_cost`, its root's
        heading and place held with the card's gains)."""
        c = self.card
        return ExpertSettings(residual_cost=c.expert_cost, yaw_omega=c.yaw_omega, xy_omega=c.xy_omega)

    def act_to(self, expert: Expert, q_next: Array, v_next: Array, a_ff: Array | None = None) -> Action:
        """The action over the next control step toward (q_next, v_next) from the expert's physics' current
        state: the base (PD toward q_next, or the expert's plan toward it, fed `a_ff` forward) plus the
        policy's offsets. The expert should be built with `expert_settings`."""
        physics = expert.physics
        h = physics.humanoid
        if self.card.base == "reference":
            targets, residual = np.asarray(q_next, dtype=np.float64)[h.actuator_qpos].copy(), np.zeros(6)
        else:
            base = expert.act_to(q_next, v_next, a_ff).action
            targets = np.asarray(base.targets, dtype=np.float64).copy()
            residual = np.zeros(6) if base.residual is None else np.asarray(base.residual, dtype=np.float64)
            residual, _ = self.card.bound.clip(residual, h.weight)
        return Action(targets=targets + self.offsets(physics, q_next, v_next), residual=residual)

    def act(self, expert: Expert, reference: Reference, k: int) -> Action:
        """The action over [k, k+1] toward the reference's frame k+1 (`act_to`)."""
        return self.act_to(expert, reference.qpos(k + 1), reference.qvel(k + 1), reference.qacc(k))
