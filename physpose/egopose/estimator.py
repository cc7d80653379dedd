"""The streaming ego-pose estimator: one flow grid in, one physically simulated pose out.

Per frame k (flow from frame k-1 to k): the encoder steps once (psi_k, phi_k) and the state regressor reads
the video's state estimate from phi; the controller (physpose.egopose.matching) advances its motion match by
the humanoid's state for frame k-1 and that estimate, and the inverse-dynamics controller's action toward the
matched frame, corrected by the policy network (PD target offsets, residual wrench, meta-PD gains, from
(z_{k-1}, phi_{k+L})), drives the humanoid through the environment (30 Hz control, 450 Hz MuJoCo, the
residual bounded) to frame k's estimate. With a look-ahead of L frames the estimate of frame k comes out when
frame k+L arrives. The value of the new state feeds the fail-safe (physpose.policies.failsafe); when it
fires, or MuJoCo becomes unstable, the humanoid is reset to the regressor's state at its current position
and heading. The first frame, and the first after `reset_stream()` (a gap in the stream), start from the
regressor too.

`mode="posereg"` is the PoseReg baseline of thesis Table 7.1: the regressor's state every frame, with the
root's heading-frame velocities integrated for position and heading; no physics.

`mode="tracked"`: that kinematic estimate followed physically by the body tracker of the third-person
estimator (physpose.simpoe.estimator.BodyEstimator.follower: the same expert, filters, residual bound and
failure checks as SimPoE's physics; issue 25's "physical estimate from the kinematic one"); a failing step
resets the humanoid onto the kinematic estimate (a teleport, counted in `resets`).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from physpose.egopose.forecast import ForecastStart
from physpose.egopose.matching import MatchingController
from physpose.egopose.models import EgoModels
from physpose.humanoid import quat
from physpose.humanoid.env import Environment, Physics
from physpose.humanoid.features import state_features, state_from_features
from physpose.humanoid.tasks import FreeTask
from physpose.policies.failsafe import FailSafe
from physpose.simpoe.estimator import BodyEstimator, BodySettings

__all__ = ["ESTIMATOR_MODES", "TRACKED", "TRACKED_FORECAST", "EgoEstimate", "EgoEstimator", "StageTimes"]

Array = NDArray[np.float64]
ESTIMATOR_MODES = ("policy", "posereg", "tracked")
# the body tracker's settings in tracked mode: PoseReg's joint angles filtered at 0.5 before the body follows
# them, and the root's heading and place followed at 4 and 2 rad/s instead of the third-person estimator's 8:
# PoseReg's place and heading are dead reckoning (its velocities integrated), not a measurement the body
# should be pulled to. Chosen on val (seeds 0 1 2; models/egopose/README.md): MPJPE 87.8 mm and 4.1 teleports
# a minute, against 108.9 and 16.3 with the third-person gains (8 8 8) and 91.8 and 4.8 with the clip
# tracker's (8 2 1). The body follows PoseReg's own regressed velocities, not the finite differences of its
# poses (val, 2026-12-25: teleports 4.1 -> 2.2 a minute, A_accl 6.94 -> 4.60, E_pose 0.945 -> 0.927); and
# its contact points are held still harder (the expert's `stance` 0.5 instead of 0.3; val: teleports 2.2 -> 0.4
# a minute, MPJPE 86.7 -> 81.7 mm, residual torque 7.1 -> 5.6 N m, force 0.202 -> 0.217 BW); and the joint filter
# carries its last angles forward by PoseReg's joint velocities before the blend (`joint_prediction`, a
# complementary filter without the exponential filter's lag), the velocities filtered at 0.5 instead of 0.7
# (val, 2026-12-25: MPJPE 81.7 -> 78.2 mm, E_pose 0.928 -> 0.916, teleports 0.4 a minute either way)
TRACKED = BodySettings(
    joint_smoothing=0.5,
    joint_prediction=True,
    smoothing=0.5,
    expert=replace(BodySettings().expert.with_root_gains((8.0, 4.0, 2.0)), stance=0.5),
)
# ... and the body that follows a learned forecast (physpose.egopose.forecast.LearnedForecaster): the same
# without the filters of the joints and velocities, since the forecast is smooth already and filtering only
# lags it (val, 2026-12-24: E_pose +0.01 over the kinematic forecast at every horizon, against +0.04-0.05
# filtered)
TRACKED_FORECAST = replace(TRACKED, joint_smoothing=0.0, smoothing=0.0)


@dataclass(frozen=True)
class EgoEstimate:
    frame: int  # index of the flow frame this estimate is for (0: the first flow received)
    stamp_ns: int
    qpos: Array
    qvel: Array
    value: float
    fail_safe: bool  # the fail-safe reset the humanoid on this frame
    resets: int
    residual: Array  # (6,) the residual of the step into this state
    failing: bool  # the value is below the fail-safe's threshold (the state looks like a fall)
    initialized: bool  # this frame (re)started from the regressor
    bodies: Array  # (15, 3) world positions of the estimate's bodies (HUMANOID_BODIES order)


@dataclass
class StageTimes:
    """Seconds of the last frames per stage (what benchmarks/ego.py reports)."""

    encoder: deque[float] = field(default_factory=lambda: deque(maxlen=10_000))  # CNN + LSTM + regressor
    policy: deque[float] = field(default_factory=lambda: deque(maxlen=10_000))  # matching, controller, network
    simulation: deque[float] = field(default_factory=lambda: deque(maxlen=10_000))
    value: deque[float] = field(default_factory=lambda: deque(maxlen=10_000))


class EgoEstimator:
    def __init__(
        self,
        models: EgoModels,
        fail_safe: FailSafe | None = None,
        *,
        mode: str = "policy",
        physics: Physics | None = None,
    ) -> None:
        if mode not in ESTIMATOR_MODES:
            raise ValueError(f"estimator mode {mode!r} is not one of {', '.join(ESTIMATOR_MODES)}")
        self.models = models
        self.card = models.card
        self.mode = mode
        self.fail_safe = fail_safe or FailSafe(
            "value", self.card.fail_safe_kappa, consecutive=self.card.fail_safe_consecutive
        )
        self.physics = physics or Physics(bound=self.card.bound)
        self.env = Environment(self.physics, FreeTask())
        self.controller = MatchingController(self.physics, models.database, self.card.match)
        self.h = self.physics.humanoid
        self.resets = 0
        self.frames = 0
        self.video_state: Array | None = None  # the regressor's estimate of the newest frame
        self.state_history: deque[Array] = deque(maxlen=self.card.forecast_context_frames)
        self._pending: deque[tuple[int, int, NDArray[np.float32], Array]] = deque()
        self.times = StageTimes()
        self.follower: BodyEstimator | None = None  # tracked: the body tracker (its own humanoid and world)
        self.tracked_settings = replace(TRACKED, bound=self.card.bound)  # its settings
        self.forecast_settings = replace(TRACKED_FORECAST, bound=self.card.bound)  # a learned forecast's follower
        self._present = np.zeros(self.h.nq)  # tracked: the newest estimate's qpos
        if mode == "tracked":
            self.follower = BodyEstimator.follower(self.tracked_settings)
        self.reset_stream()

    def reset_stream(self) -> None:
        """Forget the video so far (a gap): the encoder starts over, the next estimate from the regressor."""
        self._hc = self.models.zero_state()
        self._pending.clear()
        self.state_history.clear()
        self._initialized = False
        self.stream_frames = 0  # frames since the stream (re)started
        if self.follower is not None:
            self.follower.clear()

    def _place(self) -> tuple[Array, float]:
        q = self.physics.qpos
        xy, yaw = q[:2].copy(), float(quat.yaw(q[3:7]))
        if not (np.isfinite(xy).all() and np.isfinite(yaw)):
            return np.zeros(2), 0.0
        return xy, yaw

    def step(self, flow: NDArray[np.float32], stamp_ns: int) -> EgoEstimate | None:
        """Feeds one flow grid (gh, gw, 2, pixels); the estimate of the frame look_ahead frames back."""
        t0 = time.perf_counter()
        _, phi, h, c = self.models.encode(np.asarray(flow, np.float32), *self._hc)
        video = self.models.regress(phi).astype(np.float64)
        self.times.encoder.append(time.perf_counter() - t0)
        self._hc = (h, c)
        self.stream_frames += 1
        self._pending.append((self.frames, stamp_ns, phi, video))
        self.frames += 1
        if len(self._pending) <= self.card.look_ahead:
            return None
        frame, stamp, _, video_then = self._pending.popleft()
        self.video_state = video
        return self._estimate(frame, stamp, phi, video, video_then)  # the newest phi: the look-ahead context

    def _estimate(
        self, frame: int, stamp: int, phi: NDArray[np.float32], video: Array, video_then: Array
    ) -> EgoEstimate:
        ph = self.physics
        residual = np.zeros(6)
        fired = initialized = False
        value = 0.0
        if self.mode == "tracked":
            return self._tracked(frame, stamp, video_then)
        if self.mode == "posereg":
            initialized = self._regressed(video_then)
        elif not self._initialized:
            ph.reset(*state_from_features(self.h, video_then, *self._place()))
            self.controller.reset()
            self._initialized = initialized = True
            value = self.models.value(state_features(self.h, ph.qpos, ph.qvel), phi)
        else:
            t0 = time.perf_counter()
            z = state_features(self.h, ph.qpos, ph.qvel)
            base = self.controller.act(z, video).action
            action = self.card.action.correct(base, self.models.policy(z, phi).astype(np.float64))
            t1 = time.perf_counter()
            ts = self.env.step(action)
            t2 = time.perf_counter()
            self.controller.followed()
            residual = ts.report.residual if ts.report is not None else residual
            value = self.models.value(ts.observation, phi)
            self.times.policy.append(t1 - t0)
            self.times.simulation.append(t2 - t1)
            self.times.value.append(time.perf_counter() - t2)
            fired = self.fail_safe.check(value, ph.head_height()) or ts.failure == "unstable"
            if fired:
                ph.reset(*state_from_features(self.h, video, *self._place()))
                self.controller.reset()
                self.state_history.clear()  # the past of a forecast is what came after the reset
                self.resets += 1
        self.state_history.append(state_features(self.h, ph.qpos, ph.qvel))
        return EgoEstimate(
            frame,
            stamp,
            ph.qpos.copy(),
            ph.qvel.copy(),
            value,
            fired,
            self.resets,
            residual,
            self.fail_safe.low(value),
            initialized,
            ph.body_positions(),
        )

    def _regressed(self, video_then: Array) -> bool:
        """PoseReg's estimate put on self.physics: the regressor's state, its root's heading-frame velocities
        integrated over the frame for position and heading; True when this frame (re)started the stream."""
        xy, yaw = self._place()
        if self._initialized:
            dt = 1.0 / self.card.fps
            xy = xy + dt * (quat.rotate_z(yaw) @ video_then[33:36])[:2]
            yaw = yaw + dt * float(video_then[38])
        initialized = not self._initialized
        self.physics.reset(*state_from_features(self.h, video_then, xy, yaw))
        self._initialized = True
        return initialized

    def _tracked(self, frame: int, stamp: int, video_then: Array) -> EgoEstimate:
        """PoseReg's estimate (on self.physics, as in posereg mode), followed by the body tracker."""
        assert self.follower is not None
        ph = self.physics
        initialized = self._regressed(video_then)
        t0 = time.perf_counter()
        est = self.follower.follow(stamp, {0: ph.qpos.copy()}, {0: ph.qvel.copy()}).get(0)
        self.times.simulation.append(time.perf_counter() - t0)
        if est is None:  # nothing usable (a non-finite estimate, none before it): the kinematic estimate
            qpos, qvel, bodies = ph.qpos.copy(), ph.qvel.copy(), ph.body_positions()
            residual, failing = np.zeros(6), False
        else:
            qpos, qvel, bodies, residual, failing = est.qpos, est.qvel, est.bodies, est.residual, est.failing
            self.resets = est.resets
        self.state_history.append(state_features(self.h, qpos, qvel))
        self._present = qpos
        return EgoEstimate(frame, stamp, qpos, qvel, 0.0, failing, self.resets, residual, failing, initialized, bodies)

    def snapshot(self) -> ForecastStart | None:
        """What a forecast starts from (physpose.egopose.forecast): the last `forecast_context_frames` states
        (1 s) and the present pose; in the policy mode also the simulation's state, the matched database frame
        and the video's estimate. None until the estimate has run for that long, and in the posereg mode."""
        if not self._initialized or self.mode == "posereg" or not self.state_history:
            return None
        if len(self.state_history) < self.card.forecast_context_frames:
            return None
        past = np.stack(self.state_history)
        if self.mode == "tracked":
            return ForecastStart(past, self._present.copy())
        row = self.controller.matcher.row
        if row < 0 or self.video_state is None:
            return None
        return ForecastStart(past, self.physics.qpos.copy(), self.physics.state(), row, self.video_state.copy())
