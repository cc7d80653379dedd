"""Ego-pose forecasting (thesis §7.3.2), two forecasters (`forecaster_for` picks); deterministic, so one forecast
is one sample.

- `LearnedForecaster` (the default in the policy and tracked modes): the card's learned forecaster (GRUs
  trained on the tracked estimates of the training sequences and on noisy ground truth, toward the ground
  truth: physpose.training.ego_forecaster) reads the estimator's last second of states and rolls the future
  out; the root is placed by integrating the forecast's heading-frame velocities from the present. With
  `physical`, a body tracker of its own (physpose.simpoe.estimator.BodyEstimator.follower, the tracked
  mode's settings without its filters) follows that forecast from the present, so the forecast obeys
  contacts and the residual bound (its force and teleports reported).
- `EgoForecaster` (the policy mode's `match`): from the current simulated state, the controller drives a copy
  of the humanoid for `steps` control steps: the motion the estimator follows goes on (the matched database
  motion continues, searched again only where its segment ends, with what the video said at the start held
  fixed), and the inverse-dynamics controller tracks it within the residual bound. Continuing beat searching
  every 0.2 s on val at every horizon; the learned forecaster beats both (models/egopose/README.md)."""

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
from physpose.humanoid import quat
from physpose.humanoid.env import Environment, Physics, PhysicsState
from physpose.humanoid.features import state_features, state_from_features
from physpose.humanoid.kinematics import forward_kinematics
from physpose.humanoid.model import Humanoid
from physpose.humanoid.tasks import FreeTask
from physpose.simpoe.estimator import BodyEstimator, BodySettings

__all__ = [
    "FORECASTERS",
    "EgoForecast",
    "EgoForecaster",
    "ForecastProcess",
    "ForecastStart",
    "LearnedForecaster",
    "forecaster_for",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class EgoForecast:
    qpos: Array  # (steps, nq), the states after each forecast step
    bodies: Array  # (steps, 15, 3)
    states: Array  # (steps, 67) heading-frame features
    residual_force: float  # mean |force| (N) the forecast took
    residual_torque: float  # mean |torque| (N m)
    failed: bool  # the simulation became unstable; the forecast holds the last good state from there
    resets: int = 0  # teleports of a physically followed learned forecast (0 for the others)


@dataclass(frozen=True)
class ForecastStart:
    """What a forecast starts from (EgoEstimator.snapshot): the estimator's last states (P, 67) and present
    qpos; in the policy mode also the simulation's state, the matched database frame and the video's
    estimate."""

    past: Array
    qpos: Array
    state: PhysicsState | None = None
    row: int = -1
    video: Array | None = None


class EgoForecaster:
    """Owns its own world (a Physics with its own model) and matcher, so it can run on a worker thread."""

    def __init__(self, models: EgoModels, steps: int | None = None) -> None:
        self.models = models
        self.steps = steps or models.card.forecast_steps
        self.physics = Physics(bound=models.card.bound)
        self.env = Environment(self.physics, FreeTask())
        continuing = replace(models.card.match, search_every=1_000_000)  # search only where a segment ends
        self.controller = MatchingController(self.physics, models.database, continuing)

    def forecast(self, at: ForecastStart) -> EgoForecast:
        if at.state is None or at.video is None or at.row < 0:
            raise ValueError("the policy mode's forecast starts from a simulated state, a database frame and a video")
        start, row, video = at.state, at.row, at.video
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


class LearnedForecaster:
    """The card's learned forecaster's forecast (the tracked and policy modes), followed physically when
    `physical`."""

    def __init__(self, models: EgoModels, steps: int | None = None, *, physical: bool, settings: BodySettings) -> None:
        if not models.has_forecaster:
            raise ValueError(f"the EgoPose model in {models.folder} has no forecaster (physpose train ego-forecaster)")
        self.models = models
        self.steps = steps or models.card.forecast_steps
        self.physical = physical
        self.settings = settings
        self.humanoid = Humanoid()  # for kinematics and features; each forecast's follower simulates its own
        self.dt = 1.0 / models.card.fps

    def forecast(self, at: ForecastStart) -> EgoForecast:
        h = self.humanoid
        states = self.models.learned_forecast(at.past, self.steps).astype(np.float64)
        xy, yaw = at.qpos[:2].copy(), float(quat.yaw(at.qpos[3:7]))
        qpos = np.empty((self.steps, h.nq))
        for t, z in enumerate(states):  # the root placed by the forecast's own heading-frame velocities
            xy = xy + self.dt * (quat.rotate_z(yaw) @ z[33:36])[:2]
            yaw = yaw + self.dt * float(z[38])
            qpos[t] = state_from_features(h, z, xy, yaw)[0]
        if not self.physical:
            return EgoForecast(qpos, forward_kinematics(h, qpos)[0], states, 0.0, 0.0, False)
        return self._followed(at, qpos)

    def _followed(self, at: ForecastStart, targets: Array) -> EgoForecast:
        """`targets` followed by a body tracker of its own, primed on the last estimated states."""
        h = self.humanoid
        follower = BodyEstimator.follower(self.settings)
        step_ns = round(self.dt * 1e9)
        xy, yaw = at.qpos[:2].copy(), float(quat.yaw(at.qpos[3:7]))
        prime: list[Array] = []  # their poses, placed back from the present by their own velocities (newest first)
        for z in at.past[-3:][::-1]:
            prime.insert(0, state_from_features(h, z, xy, yaw)[0])
            yaw = yaw - self.dt * float(z[38])
            xy = xy - self.dt * (quat.rotate_z(yaw) @ z[33:36])[:2]
        stamp, primed = 0, 0
        for q in prime:
            e = follower.follow(stamp, {0: q}).get(0)
            primed = e.resets if e is not None else primed
            stamp += step_ns
        qpos, states = np.empty_like(targets), np.empty((len(targets), self.models.card.state_size))
        force = torque = 0.0
        resets = primed
        for t, q in enumerate(targets):
            e = follower.follow(stamp, {0: q})[0]
            stamp += step_ns
            resets = e.resets
            qpos[t], states[t] = e.qpos, state_features(h, e.qpos, e.qvel)
            force += float(np.linalg.norm(e.residual[:3]))
            torque += float(np.linalg.norm(e.residual[3:]))
        n = len(targets)
        bodies = forward_kinematics(h, qpos)[0]
        return EgoForecast(qpos, bodies, states, force / n, torque / n, False, resets - primed)  # its teleports


FORECASTERS = ("learned", "match")  # the card's learned forecaster; the policy mode's motion-match continuation


def forecaster_for(
    models: EgoModels, mode: str, steps: int, *, kind: str = "learned", physical: bool, settings: BodySettings | None
) -> EgoForecaster | LearnedForecaster | None:
    """The forecaster of an estimator mode: the card's learned forecaster (`kind` "learned"; `settings`: its
    follower's, EgoEstimator.forecast_settings) in the tracked and policy modes when the card has one; the
    policy's motion-match continuation ("match", or a card without a learned one); none for posereg (and for
    the tracked mode of a card without one)."""
    if kind not in FORECASTERS:
        raise ValueError(f"forecaster {kind!r} is not one of {', '.join(FORECASTERS)}")
    if mode not in ("policy", "tracked"):
        return None
    if models.has_forecaster and (kind == "learned" or mode == "tracked"):
        if settings is None:
            raise ValueError("the learned forecaster needs its follower's settings")
        return LearnedForecaster(models, steps, physical=physical, settings=settings)
    return EgoForecaster(models, steps) if mode == "policy" else None


# -- a forecaster in its own process ------------------------------------------------------------------
# Run on a thread, a forecast (about 170 ms of Python and MuJoCo) shares the interpreter lock with the
# 30 Hz estimator and stretches its frames; in a spawned process it shares only the cores.

_WORKER: EgoForecaster | LearnedForecaster | None = None


def _start_worker(
    folder: str, threads: int, steps: int, mode: str, kind: str, physical: bool, settings: BodySettings | None
) -> None:
    global _WORKER
    models = EgoModels(folder, threads)
    _WORKER = forecaster_for(models, mode, steps, kind=kind, physical=physical, settings=settings)


def _run_worker(at: ForecastStart) -> tuple[EgoForecast, float]:
    assert _WORKER is not None, "forecast process not started"
    t0 = time.perf_counter()
    out = _WORKER.forecast(at)
    return out, time.perf_counter() - t0


class ForecastProcess:
    """The forecaster of `mode` (forecaster_for) in a spawned process of its own (the same model folder and
    steps); `submit` returns a Future of (forecast, seconds it took). The process loads the models once, at
    start."""

    def __init__(
        self,
        folder: str | Path,
        threads: int,
        steps: int,
        mode: str = "policy",
        *,
        kind: str = "learned",
        physical: bool = True,
        settings: BodySettings | None = None,
    ) -> None:
        self._pool = ProcessPoolExecutor(
            1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start_worker,
            initargs=(str(folder), threads, steps, mode, kind, physical, settings),
        )
        self._pool.submit(int)  # start the process (and load the models) now, not at the first forecast

    def submit(self, at: ForecastStart) -> Future[tuple[EgoForecast, float]]:
        return self._pool.submit(_run_worker, at)

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
