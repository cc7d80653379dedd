"""Ego-pose forecasting (thesis §7.3.2): from the current simulated state, the controller drives a copy of
the humanoid for `steps` control steps: the motion the estimator follows goes on (the matched database
motion continues, searched again only where its segment ends, with what the video said at the start held
fixed), and the inverse-dynamics controller tracks it within the residual bound, so the forecast obeys
contacts. Continuing beat searching every 0.2 s (by the forecast's states, with or without the video
estimate) on val at every horizon. Deterministic, so one forecast is one sample."""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from physpose.egopose.matching import MatchingController
from physpose.egopose.models import EgoModels
from physpose.humanoid.env import Environment, Physics, PhysicsState
from physpose.humanoid.kinematics import forward_kinematics
from physpose.humanoid.tasks import FreeTask

__all__ = ["EgoForecast", "EgoForecaster", "ForecastProcess"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class EgoForecast:
    qpos: Array  # (steps, nq), the states after each forecast step
    bodies: Array  # (steps, 15, 3)
    states: Array  # (steps, 67) heading-frame features
    residual_force: float  # mean |force| (N) the forecast took
    residual_torque: float  # mean |torque| (N m)
    failed: bool  # the simulation became unstable; the forecast holds the last good state from there


class EgoForecaster:
    """Owns its own world (a Physics with its own model) and matcher, so it can run on a worker thread."""

    def __init__(self, models: EgoModels, steps: int | None = None) -> None:
        self.models = models
        self.steps = steps or models.card.forecast_steps
        self.physics = Physics(bound=models.card.bound)
        self.env = Environment(self.physics, FreeTask())
        continuing = replace(models.card.match, search_every=1_000_000)  # search only where a segment ends
        self.controller = MatchingController(self.physics, models.database, continuing)

    def forecast(self, start: PhysicsState, row: int, video: Array) -> EgoForecast:
        ph, h = self.physics, self.physics.humanoid
        ph.set_state(start)
        matcher = self.controller.matcher
        # the estimator followed database frame `row` into the body's present state, frame row + 1
        matcher.row, matcher.since = row, 0
        matcher.reference().place(matcher.frame + 1, ph.qpos)
        qpos = np.empty((self.steps, h.nq))
        states = np.empty((self.steps, self.models.card.state_size))
        obs = self.env.task.observation(ph)
        force = torque = 0.0
        failed = False
        for t in range(self.steps):
            if not failed:
                ts = self.env.step(self.controller.act(obs, video).action)
                self.controller.followed()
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


# -- a forecaster in its own process ------------------------------------------------------------------
# Run on a thread, a forecast (about 170 ms of Python and MuJoCo) shares the interpreter lock with the
# 30 Hz estimator and stretches its frames; in a spawned process it shares only the cores.

_WORKER: EgoForecaster | None = None


def _start_worker(folder: str, threads: int, steps: int) -> None:
    global _WORKER
    _WORKER = EgoForecaster(EgoModels(folder, threads), steps)


def _run_worker(start: PhysicsState, row: int, video: Array) -> tuple[EgoForecast, float]:
    assert _WORKER is not None, "forecast process not started"
    t0 = time.perf_counter()
    out = _WORKER.forecast(start, row, video)
    return out, time.perf_counter() - t0


class ForecastProcess:
    """An EgoForecaster in a spawned process of its own (the same model folder and steps); `submit`
    returns a Future of (forecast, seconds it took). The process loads the models once, at start."""

    def __init__(self, folder: str | Path, threads: int, steps: int) -> None:
        self._pool = ProcessPoolExecutor(
            1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start_worker,
            initargs=(str(folder), threads, steps),
        )
        self._pool.submit(int)  # start the process (and load the models) now, not at the first forecast

    def submit(self, start: PhysicsState, row: int, video: Array) -> Future[tuple[EgoForecast, float]]:
        return self._pool.submit(_run_worker, start, row, video)

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
