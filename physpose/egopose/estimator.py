"""The streaming ego-pose estimator: one flow grid in, one physically simulated pose out.

Per frame k (flow from frame k-1 to k): the encoder steps once (psi_k, phi_k); the humanoid, at its
state for frame k-1, takes the policy's action a = pi(z_{k-1}, phi_{k+L}) through the environment
(30 Hz control, 450 Hz MuJoCo, the residual bounded), which brings it to frame k's estimate. With a
look-ahead of L frames the estimate of frame k comes out when frame k+L arrives. The value of the new
state feeds the fail-safe (physpose.policies.failsafe); when it fires, or MuJoCo becomes unstable, the
humanoid is reset to the state regressor's estimate at its current position and heading. The first
frame, and the first after `reset_stream()` (a gap in the stream), start from the regressor too.

`mode="posereg"` is the PoseReg baseline of thesis Table 7.1: the regressor's state every frame, with
the root's heading-frame velocities integrated for position and heading; no physics.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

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

    encoder: deque[float] = field(default_factory=lambda: deque(maxlen=10_000))
    policy: deque[float] = field(default_factory=lambda: deque(maxlen=10_000))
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
        self.space = self.card.action
        self.mode = mode
        self.fail_safe = fail_safe or FailSafe()
        self.physics = physics or Physics(bound=self.space.bound)
        self.env = Environment(self.physics, FreeTask())
        self.h = self.physics.humanoid
        self.resets = 0
        self.frames = 0
        self.psi_history: deque[NDArray[np.float32]] = deque(maxlen=self.card.forecast_context_frames)
        self.state_history: deque[Array] = deque(maxlen=self.card.forecast_context_frames)
        self._pending: deque[tuple[int, int, NDArray[np.float32]]] = deque()
        self.times = StageTimes()
        self.reset_stream()

    def reset_stream(self) -> None:
        """Forget the video so far (a gap): the encoder starts over, the next estimate from the regressor."""
        self._hc = self.models.zero_state()
        self._pending.clear()
        self.psi_history.clear()
        self._initialized = False

    def _regressed_state(self, phi: NDArray[np.float32], xy: Array, yaw: float) -> tuple[Array, Array]:
        return state_from_features(self.h, self.models.regress(phi).astype(np.float64), xy, yaw)

    def _place(self) -> tuple[Array, float]:
        q = self.physics.qpos
        return q[:2].copy(), float(quat.yaw(q[3:7]))

    def step(self, flow: NDArray[np.float32], stamp_ns: int) -> EgoEstimate | None:
        """Feeds one flow grid (gh, gw, 2, pixels); the estimate of the frame look_ahead frames back."""
        t0 = time.perf_counter()
        psi, phi, h, c = self.models.encode(np.asarray(flow, np.float32), *self._hc)
        self.times.encoder.append(time.perf_counter() - t0)
        self._hc = (h, c)
        self.psi_history.append(psi)
        self._pending.append((self.frames, stamp_ns, phi))
        self.frames += 1
        if len(self._pending) <= self.card.look_ahead:
            return None
        frame, stamp, _ = self._pending.popleft()
        return self._estimate(frame, stamp, phi)  # phi of the newest frame: the look-ahead context

    def _estimate(self, frame: int, stamp: int, phi: NDArray[np.float32]) -> EgoEstimate:
        ph = self.physics
        residual = np.zeros(6)
        fired = initialized = False
        if self.mode == "posereg":
            xy, yaw = self._place()
            if self._initialized:  # integrate the root's heading-frame velocities over the frame
                z = self.models.regress(phi).astype(np.float64)
                dt = 1.0 / self.card.fps
                xy = xy + dt * (quat.rotate_z(yaw) @ z[33:36])[:2]
                yaw = yaw + dt * float(z[38])
            initialized = not self._initialized
            ph.reset(*self._regressed_state(phi, xy, yaw))
            self._initialized = True
            value = 0.0
        elif not self._initialized:
            xy, yaw = self._place()
            ph.reset(*self._regressed_state(phi, xy, yaw))
            self._initialized = initialized = True
            value = self.models.value(state_features(self.h, ph.qpos, ph.qvel), phi)
        else:
            t0 = time.perf_counter()
            z = state_features(self.h, ph.qpos, ph.qvel)
            action = self.space.decode(self.models.policy(z, phi), ph.qpos[self.h.actuator_qpos])
            t1 = time.perf_counter()
            ts = self.env.step(action)
            t2 = time.perf_counter()
            residual = ts.report.residual if ts.report is not None else residual
            value = self.models.value(ts.observation, phi)
            self.times.policy.append(t1 - t0)
            self.times.simulation.append(t2 - t1)
            self.times.value.append(time.perf_counter() - t2)
            fired = self.fail_safe.check(value, ph.head_height()) or ts.failure == "unstable"
            if fired:
                xy, yaw = self._place()
                if not (np.isfinite(xy).all() and np.isfinite(yaw)):
                    xy, yaw = np.zeros(2), 0.0
                ph.reset(*self._regressed_state(phi, xy, yaw))
                self.resets += 1
        self.state_history.append(state_features(self.h, ph.qpos, ph.qvel))
        return EgoEstimate(frame, stamp, ph.qpos.copy(), ph.qvel.copy(), value, fired, self.resets, residual,
                           self.fail_safe.low(value), initialized)  # fmt: skip

    def snapshot(self) -> tuple[PhysicsState, NDArray[np.float32]] | None:
        """The current state and the last frames' psi (context_frames, hidden), for a forecast; None
        until enough frames have been seen."""
        if not self._initialized or len(self.psi_history) < self.card.forecast_context_frames:
            return None
        return self.physics.state(), np.stack(self.psi_history)
