"""Tasks of the humanoid environment: following a reference (training, the expert, evaluation), and
running free of one (a deployed estimator: no reward, only the naive fall check).

Failure causes (the `failure` of a TimeStep, and the reset causes the tables report):
- `head`: the head more than `head_drop` (0.4 m) below the reference's head: a fall;
- `unstable`: MuJoCo's instability check fired (it resets the data, teleporting the root) or the state is
  no longer finite;
- `low_head`: (no reference) the head below an absolute height, the naive fail-safe's rule.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.control import StepReport
from physpose.humanoid.env import Physics
from physpose.humanoid.features import state_features
from physpose.humanoid.reference import Reference
from physpose.humanoid.rewards import (
    ESTIMATION_WEIGHTS,
    heading_frame_terms,
    residual_reward,
    reward_from_terms,
)

__all__ = ["FAILURES", "FreeTask", "TrackingTask"]

Array = NDArray[np.float64]

FAILURES = {
    "head": "the head fell more than 0.4 m below the reference's",
    "unstable": "MuJoCo's instability check reset the simulation, or the state became non-finite",
    "low_head": "the head went below the naive fail-safe's height",
}


@dataclass
class TrackingTask:
    """Follow `reference` from frame `start` for `horizon` steps (None: to its end).

    reward: EgoPose's (weights) + residual_weight * exp(-residual_k ||eta / bound||^2) (RFC-implicit).
    The anchor follows the body after every step (physpose.humanoid.reference). `init_noise` perturbs the
    start state: joint angles by N(0, init_noise) rad, velocities by N(0, 2 init_noise).
    """

    reference: Reference
    start: int = 0
    horizon: int | None = None
    weights: tuple[float, float, float, float] = ESTIMATION_WEIGHTS
    residual_weight: float = 0.1
    residual_k: float = 1.0
    head_drop: float = 0.4
    init_noise: float = 0.0
    place: bool = False  # start where the body is (anchor the start frame on it) instead of on the clip
    frame: int = field(default=0, init=False)

    @property
    def end(self) -> int:
        last = self.reference.num_frames - 1
        return last if self.horizon is None else min(last, self.start + self.horizon)

    def initialize_episode(self, physics: Physics, rng: np.random.Generator) -> None:
        if self.place:
            self.reference.place(self.start, physics.qpos)
        self.frame = self.start
        qpos = self.reference.qpos(self.start)
        qvel = self.reference.qvel(self.start)
        if self.init_noise > 0:
            h = physics.humanoid
            qpos[h.actuator_qpos] += rng.normal(0.0, self.init_noise, h.model.nu)
            qvel = qvel + rng.normal(0.0, 2 * self.init_noise, qvel.shape)
        physics.reset(qpos, qvel)

    def observation(self, physics: Physics) -> Array:
        return state_features(physics.humanoid, physics.qpos, physics.qvel)

    def reward(self, physics: Physics, report: StepReport | None) -> tuple[float, dict[str, float]]:
        """The reward of the current state against frame `self.frame`, and its terms."""
        kin = self.reference.kinematics
        k = self.frame
        sim = heading_frame_terms(physics.humanoid, physics.data, physics.qpos, physics.qvel)
        terms = reward_from_terms(sim, kin.terms(k), self.weights)
        reg = 1.0
        if report is not None:
            reg = residual_reward(physics.bound.normalized(report.residual, physics.humanoid.weight), self.residual_k)
        info = {
            "pose": terms.pose,
            "end_effector": terms.end_effector,
            "root_pose": terms.root_pose,
            "root_velocity": terms.root_velocity,
            "residual": reg,
        }
        return terms.total + self.residual_weight * reg, info

    def failure(self, physics: Physics, report: StepReport | None) -> str | None:
        if report is not None and report.unstable:
            return "unstable"
        if physics.head_height() < float(self.reference.kinematics.head_height[self.frame]) - self.head_drop:
            return "head"
        return None

    def after_step(self, physics: Physics, report: StepReport) -> tuple[float, str | None, bool, dict[str, Any]]:
        self.frame += 1
        failure = self.failure(physics, report)
        if failure == "unstable":
            return 0.0, failure, True, {}
        self.reference.follow(self.frame, physics.qpos)
        reward, info = self.reward(physics, report)
        return reward, failure, self.frame >= self.end, info


@dataclass
class FreeTask:
    """No reference: what a deployed estimator runs. Observation only; fails on instability, and on a
    head below `min_head_height` when that is set (the naive fail-safe)."""

    min_head_height: float | None = None
    start_state: tuple[Array, Array] | None = None

    def initialize_episode(self, physics: Physics, rng: np.random.Generator) -> None:
        if self.start_state is not None:
            physics.reset(*self.start_state)

    def observation(self, physics: Physics) -> Array:
        return state_features(physics.humanoid, physics.qpos, physics.qvel)

    def after_step(self, physics: Physics, report: StepReport) -> tuple[float, str | None, bool, dict[str, Any]]:
        if report.unstable:
            return 0.0, "unstable", True, {}
        if self.min_head_height is not None and physics.head_height() < self.min_head_height:
            return 0.0, "low_head", True, {}
        return 0.0, None, False, {}
