"""Ego-pose forecasting (thesis §7.3.2): from the current simulated state, the forecasting policy drives
a copy of the humanoid for `steps` control steps, with the visual context of the past frames held
fixed and a recurrent encoding of the forecast states so far. Deterministic (mean actions), so one
forecast is one sample."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from physpose.egopose.models import EgoModels
from physpose.humanoid.env import Environment, Physics, PhysicsState
from physpose.humanoid.kinematics import forward_kinematics
from physpose.humanoid.tasks import FreeTask

__all__ = ["EgoForecast", "EgoForecaster"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class EgoForecast:
    qpos: Array  # (steps, nq), the states after each forecast step
    bodies: Array  # (steps, 15, 3)
    states: Array  # (steps, 67) heading-frame features
    residual_force: float  # mean |force| (N) the forecast took
    residual_torque: float  # mean |torque| (N m)
    failed: bool  # the simulation became unstable; the forecast stops holding the last state


class EgoForecaster:
    """Owns its own world (a Physics with its own model), so it can run on a worker thread."""

    def __init__(self, models: EgoModels, steps: int | None = None) -> None:
        self.models = models
        self.space = models.card.action
        self.steps = steps or models.card.forecast_steps
        self.physics = Physics(bound=self.space.bound)
        self.env = Environment(self.physics, FreeTask())

    def forecast(self, start: PhysicsState, psi_seq: NDArray[np.float32]) -> EgoForecast:
        ph, h = self.physics, self.physics.humanoid
        ph.set_state(start)
        context = self.models.forecast_context(np.asarray(psi_seq, np.float32))
        hc = self.models.zero_state()
        qpos = np.empty((self.steps, h.nq))
        states = np.empty((self.steps, self.models.card.state_size))
        obs = self.env.task.observation(ph)
        force = torque = 0.0
        failed = False
        for t in range(self.steps):
            if not failed:
                a, hh, cc = self.models.forecast_policy(obs, context, *hc)
                hc = (hh, cc)
                ts = self.env.step(self.space.decode(a, ph.qpos[h.actuator_qpos]))
                if ts.failure == "unstable":
                    failed = True
                    ph.set_state(PhysicsState(qpos[t - 1] if t else start.qpos, np.zeros(h.nv)))
                else:
                    obs = ts.observation
                    if ts.report is not None:
                        force += float(np.linalg.norm(ts.report.residual[:3]))
                        torque += float(np.linalg.norm(ts.report.residual[3:]))
            qpos[t] = ph.qpos
            states[t] = obs
        bodies = forward_kinematics(h, qpos)[0]
        return EgoForecast(qpos, bodies, states, force / self.steps, torque / self.steps, failed)
