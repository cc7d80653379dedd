"""The batched tracking environment of the learned tracker (physpose.training.tracker), numpy only.

`envs` humanoids in one physpose.humanoid.batch.BatchPhysics, each following its own reference (a clip of the
motion library at 30 Hz under an anchor that follows the body, physpose.humanoid.reference). An episode starts
at a random frame of a random clip on that frame's reference state, the joint angles perturbed by
`init_noise` rad (reference state initialisation), and ends when the head falls 0.4 m below the reference's
or the state diverges (terminated), or after `horizon` steps (truncated: the learner bootstraps from the
value of the state it was cut in). The action is the servo targets' offset from the next reference frame's
joint angles, `action_scale` rad per unit, and no residual force (`base="reference"`); or, with
`base="expert"`, the offset of the servo targets that the inverse-dynamics expert (physpose.humanoid.expert,
at `expert_cost`, its residual bounded by `bound_bw` / `bound_nm`) plans toward that frame from the row's
state: a correction on top of a controller that tracks but cannot balance without help (residual policy
learning). The reward is EgoPose's imitation
reward in the heading frame (physpose.humanoid.rewards, the estimation weights) plus `alive` per step.
Observation: physpose.simpoe.features.control_features of the state and the next reference frame; with
`ref_noise_*` that frame is seen through AR(1) noise, as an estimator's fits are (the reward stays against the
clean frame).
"""

from __future__ import annotations

import multiprocessing as mp
import os
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.batch import SPEC, BatchPhysics
from physpose.humanoid.control import ResidualBound
from physpose.humanoid.env import Physics
from physpose.humanoid.expert import Expert, ExpertSettings
from physpose.humanoid.model import Humanoid
from physpose.humanoid.motion import Motion
from physpose.humanoid.reference import Reference, ReferenceKinematics, reference_kinematics
from physpose.humanoid.rewards import ESTIMATION_WEIGHTS, heading_frame_terms_rows, rewards_from_term_rows
from physpose.simpoe.estimator import BodySettings
from physpose.simpoe.features import control_features_rows

__all__ = ["EnvSettings", "StepResult", "TrackingBatch"]

Array = NDArray[np.float64]

ROOT_SHARPNESS = 50.0  # 1/m^2 of the root reward (`root_weight`): 0.88 at 5 cm, 0.32 at the 15 cm leash


@dataclass(frozen=True)
class EnvSettings:
    envs: int = 64
    horizon: int = 300
    action_scale: float = 0.25
    init_noise: float = 0.02
    alive: float = 0.3
    head_drop: float = 0.4
    threads: int = 1
    random_start: bool = True  # False: every episode starts at frame 0 of the clips in turn (val)
    base: str = "reference"  # or "expert": the action corrects the priced-out expert's plan
    expert_cost: float = 30.0  # the expert's residual cost (physpose.humanoid.expert.ExpertSettings)
    yaw_omega: float = 2.0  # ... and its root heading and horizontal gains
    xy_omega: float = 1.0
    bound_bw: float = 0.05  # the residual force bound of the expert base (body weights)
    bound_nm: float = 10.0  # and its torque bound (N m)
    expert_workers: int = 0  # processes that plan the expert base (0: in this process)
    # the reference as an estimate would give it: AR(1) noise in the tangent space of each next frame's qpos
    # (what the policy sees and the base aims at; the reward is against the clean frame), its size drawn per
    # episode uniformly between 0 and these standard deviations
    ref_noise_m: float = 0.0  # root position (m)
    ref_noise_rad: float = 0.0  # root orientation and joint angles (rad)
    ref_noise_rho: float = 0.7  # correlation of the noise from one control step to the next
    # the velocity seen as the body estimator makes it: the reference's plus the noise's finite difference,
    # smoothed exponentially with the estimator's weight (physpose.simpoe.estimator.BodySettings.smoothing);
    # False: the clean velocity
    ref_noise_velocity: bool = False
    ref_noise_full: bool = False  # every episode at the full standard deviations (val), not a drawn size
    # a reward for the root staying where the reference's is (horizontally, before the anchor follows): the
    # imitation reward is the heading frame's, blind to where the body is, so a body that drifts from its
    # reference is never asked back (the body estimator's then drifts from the fit until a "root" reset)
    root_weight: float = 0.0  # per step, times exp(-ROOT_SHARPNESS d^2) for d the distance (m)


@dataclass
class StepResult:
    reward: Array  # (B,)
    terminated: NDArray[np.bool_]  # fell or diverged
    truncated: NDArray[np.bool_]  # reached its horizon or the clip's end
    final_obs: Array  # (B, F): the observation a truncated row was cut in (zeros elsewhere)
    joint_error: Array  # (B,) mean |joint angle - reference| (rad) after the step
    force_bw: Array  # (B,) the residual force applied in the step, body weights (0 with the reference base)
    episodes: list[int] = field(default_factory=list)  # lengths of the episodes that ended in this step


class TrackingBatch:
    def __init__(
        self, humanoid: Humanoid, motions: list[Motion], settings: EnvSettings, rng: np.random.Generator
    ) -> None:
        if not motions:
            raise ValueError("no motions to track")
        short = [m.name for m in motions if m.num_frames < 3]
        if short:
            raise ValueError(f"motions shorter than 3 frames: {', '.join(short)}")
        self.h = humanoid
        self.s = settings
        self.rng = rng
        self.motions = motions
        self.kinematics: list[ReferenceKinematics] = [reference_kinematics(humanoid, m.qpos, m.qvel) for m in motions]
        if settings.base not in ("reference", "expert"):
            raise ValueError(f"base must be 'reference' or 'expert', got {settings.base!r}")
        bound = (
            ResidualBound(settings.bound_bw, settings.bound_nm) if settings.base == "expert" else ResidualBound.none()
        )
        self.physics = BatchPhysics(humanoid, threads=settings.threads, bound=bound)
        self._expert: _ExpertPlanner | None = None  # plans the expert base here, or
        self._pool: Any = None  # in worker processes
        if settings.base == "expert" and settings.expert_workers > 0:
            self._pool = _pool(settings)
        elif settings.base == "expert":
            self._expert = _ExpertPlanner(*_planner_args(settings))
        self._data = mujoco.MjData(humanoid.model)
        self._head = humanoid.model.body("head").id
        b = settings.envs
        self.states = np.empty((b, self.physics.nstate))
        self.refs: list[Reference] = [None] * b  # type: ignore[list-item]
        self.clip = np.zeros(b, dtype=np.int64)
        self.frame = np.zeros(b, dtype=np.int64)
        self.end = np.zeros(b, dtype=np.int64)
        self.steps = np.zeros(b, dtype=np.int64)
        self._next_clip = 0
        nv = humanoid.model.nv
        self._sigma = np.concatenate([np.full(3, settings.ref_noise_m), np.full(nv - 3, settings.ref_noise_rad)])
        self._noisy = bool(self._sigma.any())
        self.noise = np.zeros((b, nv))
        self.noise_velocity = np.zeros((b, nv))
        self.noise_scale = np.zeros(b)
        self._smoothing = BodySettings().smoothing
        for i in range(b):
            self._reset(i)
        self.obs_size = self._obs(np.arange(1), self.states[:1]).shape[1]

    def _reset(self, i: int) -> None:
        h, s = self.h, self.s
        if s.random_start:
            c = int(self.rng.integers(len(self.motions)))
        else:
            c = self._next_clip % len(self.motions)
            self._next_clip += 1
        mo = self.motions[c]
        last = mo.num_frames - 2  # the last frame an episode may stand on: it needs a next frame
        start = int(self.rng.integers(0, max(1, last - min(s.horizon, last // 2)))) if s.random_start else 0
        ref = Reference(mo, h)
        ref.__dict__["kinematics"] = self.kinematics[c]  # the cached property, shared by the clip's episodes
        q = ref.qpos(start)
        if s.init_noise > 0:
            q[h.actuator_qpos] += self.rng.normal(0.0, s.init_noise, h.model.nu)
        self.states[i] = self.physics.states(q[None], ref.qvel(start)[None])[0]
        self.refs[i], self.clip[i], self.frame[i] = ref, c, start
        self.end[i] = min(last, start + s.horizon)
        self.steps[i] = 0
        if self._noisy:  # drawn only when there is noise: a run without it keeps its random stream
            self.noise_scale[i] = 1.0 if s.ref_noise_full else self.rng.uniform()
            self.noise[i] = self.noise_scale[i] * self._sigma * self.rng.standard_normal(self._sigma.size)
            self.noise_velocity[i] = 0.0

    def _advance_noise(self, i: int) -> None:
        rho = self.s.ref_noise_rho
        eps = self.rng.standard_normal(self._sigma.size)
        before = self.noise[i].copy()
        self.noise[i] = rho * self.noise[i] + np.sqrt(1.0 - rho**2) * self.noise_scale[i] * self._sigma * eps
        if self.s.ref_noise_velocity:
            w = self._smoothing
            diff = (self.noise[i] - before) / self.h.control_dt
            self.noise_velocity[i] = w * self.noise_velocity[i] + (1.0 - w) * diff

    def goal(self, i: int) -> tuple[Array, Array]:
        """Row i's next reference frame as the policy sees it: (qpos with this step's noise, qvel)."""
        k = int(self.frame[i])
        ref = self.refs[i]
        q, v = ref.qpos(k + 1), ref.qvel(k + 1)
        if self._noisy:
            mujoco.mj_integratePos(self.h.model, q, self.noise[i], 1.0)
            if self.s.ref_noise_velocity:
                v = v + self.noise_velocity[i]
        return q, v

    def _obs(self, rows: NDArray[np.int64], states: Array) -> Array:
        """The observations of `rows` in `states` (one per row), in one batched pass."""
        goals = [self.goal(int(i)) for i in rows]
        tq, tv = np.array([g[0] for g in goals]), np.array([g[1] for g in goals])
        return control_features_rows(self.h, self.physics.qpos(states), self.physics.qvel(states), tq, tv)

    def observe(self) -> Array:
        return self._obs(np.arange(self.s.envs), self.states)

    def _base(self) -> tuple[Array, Array | None]:
        """Each row's servo targets before the action (and the residual wrench the expert plans)."""
        hq = self.h.actuator_qpos
        b = self.s.envs
        if self.s.base == "reference":
            return np.stack([self.goal(i)[0][hq] for i in range(b)]), None
        goals = [(*self.goal(i), self.refs[i].qacc(int(self.frame[i]))) for i in range(b)]
        if self._expert is not None:
            return self._expert.plan(self.states, goals)
        parts = np.array_split(np.arange(b), self.s.expert_workers)
        jobs = [(self.states[p], [goals[i] for i in p]) for p in parts if len(p)]
        results = self._pool.starmap(_plan_in_worker, jobs)
        return np.concatenate([r[0] for r in results]), np.concatenate([r[1] for r in results])

    def step(self, actions: Array) -> StepResult:
        h, s = self.h, self.s
        b = s.envs
        hq = h.actuator_qpos
        targets, residual = self._base()
        targets += s.action_scale * np.asarray(actions, dtype=np.float64).reshape(b, h.model.nu)
        out = self.physics.step(self.states, targets, residual)
        reward = np.zeros(b)
        terminated = out.unstable.copy()
        truncated = np.zeros(b, dtype=bool)
        final_obs = np.zeros((b, self.obs_size))
        joint_error = np.zeros(b)
        episodes: list[int] = []
        m, d = h.model, self._data
        qs, vs = self.physics.qpos(out.states), self.physics.qvel(out.states)
        xquat, xpos = np.empty((b, m.nbody, 4)), np.empty((b, m.nbody, 3))
        stable = ~terminated  # rewarded (a fall's own step too), its joint error counted
        ref_terms = []
        for i in range(b):  # each row's kinematics and its reference frame, then the rewards in one pass
            self.frame[i] += 1
            self.steps[i] += 1
            if self._noisy:
                self._advance_noise(i)
            k = int(self.frame[i])
            kin = self.kinematics[self.clip[i]]
            if not terminated[i]:
                d.qpos[:] = qs[i]
                mujoco.mj_kinematics(m, d)
                xquat[i], xpos[i] = d.xquat, d.xpos
                terminated[i] = d.xpos[self._head, 2] < kin.head_height[k] - s.head_drop
                ref_terms.append(kin.terms(k))
        if stable.any():
            rows = np.flatnonzero(stable)
            sim = heading_frame_terms_rows(h, xquat[rows], xpos[rows], qs[rows], vs[rows])
            ref = tuple(np.array([t[j] for t in ref_terms], dtype=np.float64) for j in range(5))
            reward[rows] = rewards_from_term_rows(sim, ref, ESTIMATION_WEIGHTS)[-1] + s.alive
        for i in range(b):
            k = int(self.frame[i])
            if stable[i]:
                ref_i = self.refs[i]
                joint_error[i] = float(np.abs(qs[i, hq] - ref_i.motion.qpos[k, hq]).mean())
                if s.root_weight > 0 and not terminated[i]:
                    gap = float(np.linalg.norm(qs[i, :2] - ref_i.qpos(k)[:2]))
                    reward[i] += s.root_weight * np.exp(-ROOT_SHARPNESS * gap**2)
                ref_i.follow(k, qs[i])
            truncated[i] = not terminated[i] and k >= self.end[i]
            if truncated[i]:  # seen before the row starts over (its goal: the frame it was cut at)
                final_obs[i] = self._obs(np.array([i]), out.states[i : i + 1])[0]
            if terminated[i] or truncated[i]:
                episodes.append(int(self.steps[i]))
                self._reset(i)
            else:
                self.states[i] = out.states[i]
        force = np.linalg.norm(out.residual[:, :3], axis=1) / h.weight
        return StepResult(reward, terminated, truncated, final_obs, joint_error, force, episodes)

    def close(self) -> None:
        self.physics.close()
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None


class _ExpertPlanner:
    """The inverse-dynamics expert of one world, planning from any row's state (it keeps nothing between
    calls but scratch buffers, so any planner, in any process, gives the same plan for the same row)."""

    def __init__(self, bound_bw: float, bound_nm: float, cost: float, yaw_omega: float, xy_omega: float) -> None:
        self.physics = Physics(bound=ResidualBound(bound_bw, bound_nm))
        settings = ExpertSettings(residual_cost=cost, yaw_omega=yaw_omega, xy_omega=xy_omega)
        self.expert = Expert(self.physics, None, settings)

    def plan(self, states: Array, goals: list[tuple[Array, Array, Array]]) -> tuple[Array, Array]:
        m, d = self.physics.model, self.physics.data
        targets = np.empty((len(states), m.nu))
        residual = np.zeros((len(states), 6))
        for i, (state, (q, v, a)) in enumerate(zip(states, goals, strict=True)):
            mujoco.mj_setState(m, d, state, SPEC)
            mujoco.mj_forward(m, d)
            act = self.expert.act_to(q, v, a).action
            targets[i] = act.targets
            if act.residual is not None:
                residual[i] = act.residual
        return targets, residual


_WORKER: dict[str, _ExpertPlanner] = {}
# one BLAS thread per worker: the expert's matrices are small, and BLAS threads fighting over two cores made
# the pool no faster than one process. On this 2-core machine, 32 humanoids: 560-982 control steps/s with two
# workers against 565-686 in one process (with the trainer's own BLAS on one thread too: the best of each)
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _pool(settings: EnvSettings) -> Any:
    """Worker processes (spawned, so they start with one BLAS thread each) that plan the expert base."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    os.environ.update({k: "1" for k in _THREAD_VARS})
    try:
        init = _planner_args(settings)
        return mp.get_context("spawn").Pool(settings.expert_workers, initializer=_init_worker, initargs=init)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _planner_args(s: EnvSettings) -> tuple[float, float, float, float, float]:
    return (s.bound_bw, s.bound_nm, s.expert_cost, s.yaw_omega, s.xy_omega)


def _init_worker(bound_bw: float, bound_nm: float, cost: float, yaw_omega: float, xy_omega: float) -> None:
    _WORKER["planner"] = _ExpertPlanner(bound_bw, bound_nm, cost, yaw_omega, xy_omega)


def _plan_in_worker(states: Array, goals: list[tuple[Array, Array, Array]]) -> tuple[Array, Array]:
    return _WORKER["planner"].plan(states, goals)
