"""The environment interface every policy drives the humanoid through (dm_control's split).

- `Physics`: the humanoid and its controller, the one thing that steps MuJoCo (one 30 Hz control step of
  15 substeps per `step`, the residual bounded), with named accessors and state save/restore. `copy()`
  gives an independent world (its own model and data) for rollouts on another thread.
- `Task` (physpose.humanoid.tasks): what an episode is about: where it starts, what is observed, the
  reward, and when it has failed.
- `Environment`: `reset()` and `step(action)` over a Physics and a Task, with the random generator
  injected, returning `TimeStep`s.
"""

from __future__ import annotations

import copy as _copy
from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.control import DEFAULT_BOUND, Action, Controller, PDMode, ResidualBound, StepReport
from physpose.humanoid.model import BodySize, Humanoid

__all__ = ["Environment", "Physics", "PhysicsState", "Task", "TimeStep"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PhysicsState:
    qpos: Array
    qvel: Array


class Physics:
    """A Humanoid with its Controller. `step` is the only call in the project that advances MuJoCo."""

    def __init__(
        self,
        humanoid: Humanoid | None = None,
        *,
        bound: ResidualBound = DEFAULT_BOUND,
        mode: PDMode | str = PDMode.POSITION,
        size: BodySize | None = None,
    ) -> None:
        self.humanoid = humanoid if humanoid is not None else Humanoid(size or BodySize())
        self.controller = Controller(self.humanoid, mode, bound)
        self._head = self.humanoid.model.body("head").id
        self.steps = 0

    @property
    def model(self) -> mujoco.MjModel:
        return self.humanoid.model

    @property
    def data(self) -> mujoco.MjData:
        return self.humanoid.data

    @property
    def bound(self) -> ResidualBound:
        return self.controller.bound

    @property
    def qpos(self) -> Array:
        return np.asarray(self.data.qpos)

    @property
    def qvel(self) -> Array:
        return np.asarray(self.data.qvel)

    def step(self, action: Action) -> StepReport:
        self.steps += 1
        return self.controller.step(action)

    def reset(self, qpos: Array, qvel: Array | None = None) -> None:
        self.humanoid.reset(qpos, qvel)

    def state(self) -> PhysicsState:
        return PhysicsState(self.qpos.copy(), self.qvel.copy())

    def set_state(self, state: PhysicsState) -> None:
        self.reset(state.qpos, state.qvel)

    def head_height(self) -> float:
        return float(self.data.xpos[self._head, 2])

    def body_positions(self) -> Array:
        """World positions of the 15 bodies (after the last substep: `step` ends with mj_forward)."""
        return np.asarray(self.data.xpos[self.humanoid.body_ids]).copy()

    def copy(self) -> Physics:
        """An independent world in the same state: its own model (meta-PD edits gains) and data."""
        other = Physics.__new__(Physics)
        h = _copy.copy(self.humanoid)
        h.model = _copy.deepcopy(self.humanoid.model)
        h.data = mujoco.MjData(h.model)
        h.data.qpos[:] = self.data.qpos
        h.data.qvel[:] = self.data.qvel
        mujoco.mj_forward(h.model, h.data)
        other.humanoid = h
        other.controller = Controller(h, self.controller.mode, self.controller.bound)
        other._head = self._head
        other.steps = 0
        return other


@dataclass
class TimeStep:
    """What `reset` and `step` return. `failure` names why the episode failed (None while it has not);
    `last` is true when it ends, failed or at its horizon."""

    observation: Array
    reward: float = 0.0
    failure: str | None = None
    last: bool = False
    report: StepReport | None = None
    info: dict[str, Any] = field(default_factory=dict)


class Task(Protocol):
    """What an episode is about. Implementations live in physpose.humanoid.tasks."""

    def initialize_episode(self, physics: Physics, rng: np.random.Generator) -> None: ...

    def observation(self, physics: Physics) -> Array: ...

    def after_step(self, physics: Physics, report: StepReport) -> tuple[float, str | None, bool, dict[str, Any]]:
        """(reward, failure or None, last, info) of the step just taken."""
        ...


class Environment:
    """reset/step over a Physics and a Task; randomness comes only from the injected generator."""

    def __init__(self, physics: Physics, task: Task, rng: np.random.Generator | None = None) -> None:
        self.physics = physics
        self.task = task
        self.rng = rng if rng is not None else np.random.default_rng(0)

    def reset(self) -> TimeStep:
        self.task.initialize_episode(self.physics, self.rng)
        return TimeStep(self.task.observation(self.physics))

    def step(self, action: Action) -> TimeStep:
        report = self.physics.step(action)
        reward, failure, last, info = self.task.after_step(self.physics, report)
        return TimeStep(self.task.observation(self.physics), reward, failure, last or failure is not None, report, info)
