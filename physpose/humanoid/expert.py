"""An inverse-dynamics expert: actions (PD targets + a bounded residual root wrench) that follow a reference.

Per 30 Hz step, from the simulated state (q, v) and the anchored reference (physpose.humanoid.reference):
1. a desired acceleration: the reference's interval acceleration plus PD feedback on the whole state.
   Joints at omega 20 rad/s; root height and tilt at 8; root position and heading softly (1 and 2 rad/s),
   since the anchor's leash takes up the rest of the drift instead of a residual force;
2. a least-squares whole-body problem at the predicted mid-step state (dynamics affine in qacc:
   qfrc = (M + h D) qacc + bias, the discrete-time inverse of `implicitfast`):
      min ||qacc - qacc_des||^2 + ||W eta||^2 + stance^2 ||J_c qacc||^2 + reg ||f||^2,  f >= 0
   over accelerations qacc and ground forces f on friction pyramids (mu 0.8) at the current contacts and
   at foot corners within `near_contact` of the floor; eta = the root rows of the dynamics minus what the
   ground gives, i.e. the residual root wrench, its cost scaled so that a residual worth 1 m/s^2 of the
   body's mass (or 1 rad/s^2 of an 8 kg m^2 inertia) costs `residual_cost` times as much as the same
   acceleration error. The accelerations are eliminated (QR) and the forces found by NNLS;
3. joint torques -> servo targets anchored at the mid-step state;
4. the residual bounded (physpose.humanoid.control.ResidualBound): a step whose residual had to be cut
   is reported as saturated.
No learning: the demonstrations it produces are the training signal of the policies.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls

from physpose.humanoid import quat
from physpose.humanoid.control import DEFAULT_BOUND, Action, PDMode, ResidualBound, qfrc_to_residual
from physpose.humanoid.env import Environment, Physics
from physpose.humanoid.motion import Motion
from physpose.humanoid.reference import Reference
from physpose.humanoid.tasks import TrackingTask

__all__ = [
    "Expert",
    "ExpertAction",
    "ExpertSettings",
    "StepPolicy",
    "TrackResult",
    "check_root_gains",
    "failing_frames",
    "track",
]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ExpertSettings:
    omega: float = 20.0  # joint feedback, rad/s
    root_omega: float = 8.0  # root height and tilt
    xy_omega: float = 1.0  # root horizontal position
    yaw_omega: float = 2.0  # root heading
    zeta: float = 1.0
    residual_cost: float = 1.0
    torque_inertia: float = 8.0  # kg m^2: turns a residual torque into an angular acceleration for its cost
    stance: float = 0.3  # weight of zero acceleration at contact points
    near_contact: float = 0.01  # m
    friction: float = 0.8  # below the floor's 0.9: plans forces the solver can deliver
    force_reg: float = 1e-6

    def with_root_gains(self, gains: Sequence[float]) -> ExpertSettings:
        """These settings with the root's tilt, heading and horizontal gains (rad/s) replaced by `gains`."""
        check_root_gains(gains)
        tilt, heading, horizontal = gains
        return replace(self, root_omega=tilt, yaw_omega=heading, xy_omega=horizontal)


def check_root_gains(gains: Sequence[float], name: str = "root gains") -> None:
    """ValueError unless `gains` are three positive numbers (tilt, heading, horizontal)."""
    if len(gains) != 3 or not all(math.isfinite(g) and g > 0 for g in gains):
        raise ValueError(f"{name} must be three positive numbers (tilt, heading, horizontal), got {gains}")


@dataclass(frozen=True)
class ExpertAction:
    action: Action  # the residual in it is already within the bound
    needed: Array  # (6,) the residual root wrench the plan asked for (heading frame), before the bound
    saturated: bool


class Expert:
    """Computes the action for step k -> k+1 of `reference` from the physics' current state (`act`), or
    the action that tracks any target state (`act_to`: what the kinematic policies' controller uses)."""

    def __init__(
        self, physics: Physics, reference: Reference | None = None, settings: ExpertSettings | None = None
    ) -> None:
        self.physics = physics
        self.reference = reference
        self.settings = s = settings or ExpertSettings()
        h = physics.humanoid
        m = h.model
        m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_INVDISCRETE)
        self.scratch = mujoco.MjData(m)
        self._jac = np.zeros((3, m.nv))
        self._M = np.zeros((m.nv, m.nv))
        self._damping = np.zeros(m.nv)
        self._damping[h.actuator_dof] = physics.controller.kd  # implicit in the integrator: part of M~
        self._kp = np.full(m.nv, s.omega**2)
        self._kd = np.full(m.nv, 2 * s.zeta * s.omega)
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        self._bottom = np.flatnonzero(signs[:, 2] < 0)
        mu = s.friction
        edges = np.array([[mu, 0, 1], [-mu, 0, 1], [0, mu, 1], [0, -mu, 1]])
        self._edges = edges / np.linalg.norm(edges, axis=1, keepdims=True)
        # rows of eta in acceleration units, times the cost: sum of squares is what the residual costs
        self._w_eta = s.residual_cost * np.array([1 / h.mass] * 3 + [1 / s.torque_inertia] * 3)
        self.foot_bodies = [int(m.geom_bodyid[g]) for g in h.foot_geom_ids]

    def _desired_acceleration(self, q_ref: Array, v_ref: Array, a_ff: Array) -> Array:
        s, d, m = self.settings, self.physics.data, self.physics.model
        e_q = np.empty(m.nv)
        mujoco.mj_differentiatePos(m, e_q, 1.0, d.qpos, q_ref)
        e_v = v_ref - d.qvel
        fb = self._kp * e_q + self._kd * e_v
        fb[0:2] = s.xy_omega**2 * e_q[0:2] + 2 * s.zeta * s.xy_omega * e_v[0:2]
        fb[2] = s.root_omega**2 * e_q[2] + 2 * s.zeta * s.root_omega * e_v[2]
        # root orientation: tilt and heading have their own gains, in the world frame
        r = quat.mat(d.qpos[3:7])
        kp = np.array([s.root_omega**2, s.root_omega**2, s.yaw_omega**2])
        kd = 2 * s.zeta * np.array([s.root_omega, s.root_omega, s.yaw_omega])
        fb[3:6] = r.T @ (kp * (r @ e_q[3:6]) + kd * (r @ e_v[3:6]))
        return np.asarray(a_ff + fb)

    def _mid_state(self, acc: Array) -> mujoco.MjData:
        d, m, T = self.physics.data, self.physics.model, self.physics.humanoid.control_dt
        s = self.scratch
        s.qpos[:] = d.qpos
        mujoco.mj_integratePos(m, s.qpos, d.qvel + 0.25 * acc * T, 0.5 * T)
        s.qvel[:] = d.qvel + 0.5 * acc * T
        return s

    def contact_points(self) -> list[tuple[int, Array]]:
        """(body, world point) pairs the ground can push on: MuJoCo's current floor contacts, plus foot
        corners just above the floor (the landing foot, a step before the solver registers it)."""
        h, d, m = self.physics.humanoid, self.physics.data, self.physics.model
        pts: list[tuple[int, Array]] = []
        for i in range(d.ncon):
            con = d.contact[i]
            g = con.geom2 if con.geom1 == h.floor_id else con.geom1 if con.geom2 == h.floor_id else -1
            if g >= 0:
                pts.append((int(m.geom_bodyid[g]), con.pos.copy()))
        near = self.settings.near_contact
        if near > 0:
            corners = h.foot_corners(d)
            for f, body in enumerate(self.foot_bodies):
                for c in self._bottom:
                    p = corners[f, c]
                    if 0.0 <= p[2] < near and not any(b == body and np.linalg.norm(q - p) < 0.03 for b, q in pts):
                        pts.append((body, np.array([p[0], p[1], 0.0])))
        return pts

    def act(self, k: int) -> ExpertAction:
        """The action over [k, k+1] (k < num_frames - 1) from the current simulated state."""
        ref = self.reference
        if ref is None:
            raise ValueError("this expert has no reference: use act_to")
        return self.act_to(ref.qpos(k), ref.qvel(k), ref.qacc(k))

    def act_to(self, q_ref: Array, v_ref: Array, a_ff: Array | None = None) -> ExpertAction:
        """The action that drives the current state toward (q_ref, v_ref) with feed-forward a_ff."""
        physics = self.physics
        h, m, d = physics.humanoid, physics.model, physics.data
        st = self.settings
        acc = self._desired_acceleration(q_ref, v_ref, np.zeros(m.nv) if a_ff is None else a_ff)
        s = self._mid_state(acc)
        flags = m.opt.disableflags
        m.opt.disableflags = flags | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        s.qacc[:] = 0.0
        mujoco.mj_inverse(m, s)
        m.opt.disableflags = flags
        bias = s.qfrc_inverse.copy()
        mujoco.mj_fullM(m, s, self._M)
        mass = self._M + m.opt.timestep * np.diag(self._damping)
        nv = m.nv
        pts = self.contact_points()
        nf = 4 * len(pts)
        cols = np.empty((nv, nf))
        jp = np.empty((3 * len(pts), nv))
        for i, (body, p) in enumerate(pts):
            mujoco.mj_jac(m, d, self._jac, None, p, body)
            cols[:, 4 * i : 4 * i + 4] = self._jac.T @ self._edges.T
            jp[3 * i : 3 * i + 3] = self._jac
        w = self._w_eta[:, None]
        a_rows = np.vstack([np.eye(nv), w * mass[:6], st.stance * jp])
        f_rows = np.vstack([np.zeros((nv, nf)), -w * cols[:6], np.zeros((3 * len(pts), nf))])
        rhs = np.concatenate([acc, -w[:, 0] * bias[:6], np.zeros(3 * len(pts))])
        q, r = np.linalg.qr(a_rows)
        if nf:
            b = f_rows - q @ (q.T @ f_rows)
            c = rhs - q @ (q.T @ rhs)
            lhs = np.vstack([b, np.sqrt(st.force_reg) * np.eye(nf)])
            forces, _ = nnls(lhs, np.concatenate([c, np.zeros(nf)]), maxiter=20 * nf)
        else:
            forces = np.zeros(0)
        qacc = np.linalg.solve(r, q.T @ (rhs - f_rows @ forces))
        gen = mass @ qacc + bias - cols @ forces
        lim = physics.controller.force_limit
        torque = np.clip(gen[h.actuator_dof], -lim, lim)
        s = self._mid_state(qacc)
        targets = physics.controller.target_for_torque(s.qpos, s.qvel, torque)
        needed = qfrc_to_residual(d.qpos[3:7], gen[:6])
        residual, cut = physics.bound.clip(needed, h.weight)
        return ExpertAction(Action(targets=targets, residual=residual), needed, cut)


@dataclass
class TrackResult:
    """A tracked rollout: the simulated qpos per control step, the actions, and where it failed.

    residuals are the wrenches applied (within the bound), needed what the expert asked for; reset_frames
    the frames at which a failure (`reset_causes`, physpose.humanoid.tasks.FAILURES) put the humanoid back
    on the reference, in place; failing marks the frames of each failed stretch (see `failing_frames`).
    """

    qpos: Array
    qvel: Array
    ref_qpos: Array  # the anchored reference, per frame
    targets: Array
    residuals: Array  # (T-1, 6), heading frame
    needed: Array  # (T-1, 6)
    saturated: NDArray[np.bool_]  # (T-1,)
    ms_per_step: float
    ms_per_step_sim: float
    reset_frames: list[int] = field(default_factory=list)
    reset_causes: list[str] = field(default_factory=list)
    failing: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    jumps_m: list[float] = field(default_factory=list)  # how far each reset moved the bodies (mean, m)

    @property
    def falls(self) -> int:
        return len(self.reset_frames)


def failing_frames(
    n: int, resets: list[int], saturated: NDArray[np.bool_], healthy: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """Frames of the failed stretches: for each reset at frame r, the frames after the last healthy
    frame before r (healthy: the step into it was unsaturated and the tracking close) up to r - 1."""
    out = np.zeros(n, dtype=bool)
    ok = healthy.copy()
    ok[1:] &= ~saturated
    for r in resets:
        j = r - 1
        while j > 0 and not ok[j]:
            j -= 1
        out[j + 1 : r] = True
        if j + 1 >= r and r - 1 >= 0:
            out[r - 1] = True  # at least the frame before the reset
    return out


class StepPolicy(Protocol):
    """What acts instead of the expert in `track`: the action over [k, k+1] (physpose.policies.tracker)."""

    def act(self, expert: Expert, reference: Reference, k: int) -> Action: ...


def track(
    physics: Physics | None,
    motion: Motion,
    *,
    frames: int | None = None,
    bound: ResidualBound = DEFAULT_BOUND,
    mode: PDMode | str = PDMode.POSITION,
    settings: ExpertSettings | None = None,
    policy: StepPolicy | None = None,
) -> TrackResult:
    """Run the expert (or `policy`, which may use it) along `motion` from its first frame; a failure resets
    to the reference, in place."""
    physics = physics if physics is not None else Physics(bound=bound, mode=mode)
    h = physics.humanoid
    reference = Reference(motion, h)
    task = TrackingTask(reference)
    env = Environment(physics, task, np.random.default_rng(0))
    expert = Expert(physics, reference, settings)
    n = motion.num_frames if frames is None else min(frames, motion.num_frames)
    env.reset()
    qpos, qvel, ref_qpos = np.empty((n, h.nq)), np.empty((n, h.nv)), np.empty((n, h.nq))
    targets, residuals, needed = np.zeros((n - 1, h.model.nu)), np.zeros((n - 1, 6)), np.zeros((n - 1, 6))
    saturated = np.zeros(max(n - 1, 0), dtype=bool)
    healthy = np.ones(n, dtype=bool)
    qpos[0], qvel[0], ref_qpos[0] = physics.qpos, physics.qvel, reference.qpos(0)
    resets: list[int] = []
    causes: list[str] = []
    jumps: list[float] = []
    t_act = t_sim = 0.0
    for k in range(n - 1):
        t0 = time.perf_counter()
        if policy is None:
            ea = expert.act(k)
            action, need, sat = ea.action, ea.needed, ea.saturated
        else:
            action = policy.act(expert, reference, k)
            need = np.zeros(6) if action.residual is None else np.asarray(action.residual)
            sat = False
        t1 = time.perf_counter()
        ts = env.step(action)
        t_sim += time.perf_counter() - t1
        t_act += t1 - t0
        targets[k], needed[k], saturated[k] = action.targets, need, sat
        residuals[k] = ts.report.residual if ts.report is not None else 0.0
        ref_k = reference.qpos(k + 1)
        healthy[k + 1] = abs(physics.head_height() - reference.kinematics.head_height[k + 1]) < 0.15
        if ts.failure is not None:
            resets.append(k + 1)
            causes.append(ts.failure)
            task.start = k + 1
            before = physics.body_positions()
            env.reset()  # back onto the anchored reference of this frame, where the body is
            jumps.append(float(np.linalg.norm(physics.body_positions() - before, axis=1).mean()))
        qpos[k + 1], qvel[k + 1], ref_qpos[k + 1] = physics.qpos, physics.qvel, ref_k
    steps = max(1, n - 1)
    return TrackResult(
        qpos,
        qvel,
        ref_qpos,
        targets,
        residuals,
        needed,
        saturated,
        1e3 * (t_act + t_sim) / steps,
        1e3 * t_sim / steps,
        resets,
        causes,
        failing_frames(n, resets, saturated, healthy),
        jumps,
    )
