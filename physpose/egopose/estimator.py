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
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from physpose.egopose.matching import MatchingController
from physpose.egopose.models import EgoModels
from physpose.humanoid import quat
from physpose.humanoid.env import Environment, Physics, PhysicsState
from physpose.humanoid.features import state_features, state_from_features
from physpose.humanoid.tasks import FreeTask
from physpose.policies.failsafe import FailSafe

__all__ = ["ESTIMATOR_MODES", "EgoEstimate", "EgoEstimator", "StageTimes"]

Array = NDArray[np.float64]
ESTIMATOR_MODES = ("policy", "posereg")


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
        self.reset_stream()

    def reset_stream(self) -> None:
        """Forget the video so far (a gap): the encoder starts over, the next estimate from the regressor."""
        self._hc = self.models.zero_state()
        self._pending.clear()
        self.state_history.clear()
        self._initialized = False
        self.stream_frames = 0  # frames since the stream (re)started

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
        if self.mode == "posereg":
            xy, yaw = self._place()
            if self._initialized:  # integrate the root's heading-frame velocities over the frame
                dt = 1.0 / self.card.fps
                xy = xy + dt * (quat.rotate_z(yaw) @ video_then[33:36])[:2]
                yaw = yaw + dt * float(video_then[38])
            initialized = not self._initialized
            ph.reset(*state_from_features(self.h, video_then, xy, yaw))
            self._initialized = True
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
        )

    def snapshot(self) -> tuple[PhysicsState, int, Array] | None:
        """What a forecast starts from: the current state, the matched database frame and the video's
        estimate; None until the humanoid has run for `forecast_context_frames` frames (1 s)."""
        row = self.controller.matcher.row
        if not self._initialized or self.mode != "policy" or row < 0 or self.video_state is None:
            return None
        if len(self.state_history) < self.card.forecast_context_frames:
            return None
        return self.physics.state(), row, self.video_state.copy()
