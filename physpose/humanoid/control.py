"""Joint PD control, residual root force (RFC-implicit) and meta-PD, held over one 30 Hz control step.

Three PD variants share one interface (`Controller.step(action)` runs the 15 substeps):

- `position`: MuJoCo position servos (kp, kv) under the implicitfast integrator: the damping term is
  integrated implicitly, inside the solver, at the cost of one mj_step per substep. The default.
- `stable`: stable PD (Tan et al. 2011): tau = -kp (q + dt qdot - u) - kd (qdot + dt qddot), with qddot
  from (M + dt Kd) qddot = tau_pd - bias, computed in Python every substep and applied as torques.
- `explicit`: tau = kp (u - q) - kd qdot from the substep's start state (thesis Eq. 5.1), for reference.

The action of a policy (SimPoE: a = (u, eta, lambda_p, lambda_d)) is `Action`: PD targets per hinge, a
6-D residual root force and torque in the heading frame (applied through qfrc_applied, RFC-implicit),
and optional per-substep scales of kp and kd (meta-PD, thesis 5.3.4).

The residual is bounded (`ResidualBound`): the controller scales a force longer than the force limit
(in body weights) and a torque longer than the torque limit (N m) back onto the limit before applying
them, so nothing that steps the humanoid, expert or policy, can push it harder. Every step reports the
wrench it applied, whether the bound cut it, and whether MuJoCo's own instability check fired (it
resets the data to the model's qpos0, teleporting the root to the origin).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.model import Humanoid
from physpose.humanoid.quat import heading_rotation, mat

__all__ = [
    "DEFAULT_BOUND",
    "Action",
    "Controller",
    "PDMode",
    "ResidualBound",
    "StepReport",
    "qfrc_to_residual",
    "residual_to_qfrc",
]


class PDMode(enum.Enum):
    POSITION = "position"
    STABLE = "stable"
    EXPLICIT = "explicit"


@dataclass
class Action:
    """One control step's action: targets (nu,) rad, residual (6,) N and N m in the heading frame."""

    targets: NDArray[np.float64]
    residual: NDArray[np.float64] | None = None
    kp_scale: NDArray[np.float64] | None = None  # (substeps,) or (substeps, nu): meta-PD
    kd_scale: NDArray[np.float64] | None = None


@dataclass(frozen=True)
class ResidualBound:
    """Limits of the residual root wrench: force in body weights, torque in N m (norms, heading frame).

    The default (0.4 BW, 100 N m): 0.3 BW is the smallest force bound at which the expert of
    `physpose.humanoid.expert` follows every shared walk and turn for 10 s from its first frame, and the
    extra 0.1 BW is the margin that following from mid-motion states and matched references needs (the
    sweeps in models/humanoid/README.md); `ResidualBound.none()` is unbounded, to measure what a motion needs.
    """

    force_bw: float = 0.4
    torque_nm: float = 100.0

    @staticmethod
    def none() -> ResidualBound:
        return ResidualBound(float("inf"), float("inf"))

    def clip(self, wrench: NDArray[np.float64], weight: float) -> tuple[NDArray[np.float64], bool]:
        """The wrench scaled onto the bound (force and torque apart), and whether it had to be."""
        out = np.array(wrench, dtype=np.float64)
        cut = False
        for part, limit in ((slice(0, 3), self.force_bw * weight), (slice(3, 6), self.torque_nm)):
            n = float(np.linalg.norm(out[part]))
            if n > limit:
                out[part] *= limit / n
                cut = cut or n > limit * 1.001  # rounding in a caller's own clip is not a cut
        return out, cut

    def normalized(self, wrench: NDArray[np.float64], weight: float) -> NDArray[np.float64]:
        """The wrench in units of the bound (force / limit, torque / limit): what the reward penalises."""
        w = np.asarray(wrench, dtype=np.float64)
        f = self.force_bw * weight
        scale = np.array([f, f, f, self.torque_nm, self.torque_nm, self.torque_nm])
        return np.asarray(np.where(np.isfinite(scale), w / np.where(np.isfinite(scale), scale, 1.0), 0.0))


DEFAULT_BOUND = ResidualBound()


@dataclass(frozen=True)
class StepReport:
    """What one control step did: the wrench applied (heading frame, N and N m) after the bound."""

    residual: NDArray[np.float64]
    saturated: bool  # the bound cut the requested residual
    unstable: bool  # MuJoCo's instability check reset the data, or the state is no longer finite


def residual_to_qfrc(quat_wxyz: NDArray[np.float64], wrench_heading: NDArray[np.float64]) -> NDArray[np.float64]:
    """Free-joint generalized force of a heading-frame force/torque (dofs: world linear, body angular)."""
    rh = heading_rotation(quat_wxyz)
    out = np.empty(6)
    out[:3] = rh @ wrench_heading[:3]
    out[3:] = mat(quat_wxyz).T @ (rh @ wrench_heading[3:])
    return out


def qfrc_to_residual(quat_wxyz: NDArray[np.float64], qfrc: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of `residual_to_qfrc`."""
    rh = heading_rotation(quat_wxyz)
    out = np.empty(6)
    out[:3] = rh.T @ qfrc[:3]
    out[3:] = rh.T @ (mat(quat_wxyz) @ qfrc[3:])
    return out


class Controller:
    """Steps a Humanoid's physics by one control step under an Action, with the chosen PD variant."""

    def __init__(
        self, humanoid: Humanoid, mode: PDMode | str = PDMode.POSITION, bound: ResidualBound = DEFAULT_BOUND
    ) -> None:
        self.humanoid = humanoid
        self.mode = PDMode(mode)
        self.bound = bound
        m = humanoid.model
        self.kp = humanoid.kp.copy()
        self.kd = humanoid.kd.copy()
        self.dofs = humanoid.actuator_dof
        self.qadr = humanoid.actuator_qpos
        self.force_limit = m.actuator_forcerange[:, 1].copy()
        self._gain0 = m.actuator_gainprm[:, 0].copy()
        self._bias0 = m.actuator_biasprm[:, :3].copy()
        if self.mode is not PDMode.POSITION:
            # Torques come from Python: silence the servos, keep the model otherwise identical.
            m.actuator_gainprm[:, 0] = 0.0
            m.actuator_biasprm[:, :3] = 0.0
        self._M = np.zeros((m.nv, m.nv))

    def target_for_torque(
        self, qpos: NDArray[np.float64], qvel: NDArray[np.float64], torque: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The PD target that produces `torque` (nu,) at state (qpos, qvel): what an expert hands the servos."""
        q = qpos[self.qadr]
        v = qvel[self.dofs]
        kd = self.kd + (self.kp * self.humanoid.model.opt.timestep if self.mode is PDMode.STABLE else 0.0)
        return np.asarray(q + (torque + kd * v) / self.kp)

    def step(self, action: Action) -> StepReport:
        """Runs the substeps under `action`, then brings positions and contacts up to date (mj_forward)."""
        h = self.humanoid
        m, d = h.model, h.data
        wrench, cut = (np.zeros(6), False) if action.residual is None else self.bound.clip(action.residual, h.weight)
        warnings = d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number
        self._substeps(action, residual_to_qfrc(d.qpos[3:7], wrench))
        mujoco.mj_forward(m, d)
        bad = d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number != warnings
        bad = bad or not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all())
        return StepReport(wrench, cut, bool(bad))

    def _substeps(self, action: Action, root: NDArray[np.float64]) -> None:
        h = self.humanoid
        m, d = h.model, h.data
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[:6] = root
        meta = action.kp_scale is not None or action.kd_scale is not None
        n = h.substeps
        lp = np.ones(n) if action.kp_scale is None else np.asarray(action.kp_scale)
        ld = np.ones(n) if action.kd_scale is None else np.asarray(action.kd_scale)
        if self.mode is PDMode.POSITION:
            d.ctrl[:] = action.targets
            if not meta:
                mujoco.mj_step(m, d, n)
                return
            try:
                for j in range(n):
                    kp = self.kp * lp[j]
                    m.actuator_gainprm[:, 0] = kp
                    m.actuator_biasprm[:, 1] = -kp
                    m.actuator_biasprm[:, 2] = -self.kd * ld[j]
                    mujoco.mj_step(m, d)
            finally:
                m.actuator_gainprm[:, 0] = self._gain0
                m.actuator_biasprm[:, :3] = self._bias0
            return
        u = action.targets
        for j in range(n):
            kp = self.kp * lp[j]
            kd = self.kd * ld[j]
            q = d.qpos[self.qadr]
            v = d.qvel[self.dofs]
            if self.mode is PDMode.EXPLICIT:
                tau = kp * (u - q) - kd * v
            else:
                mujoco.mj_step1(m, d)
                dt = m.opt.timestep
                mujoco.mj_fullM(m, d, self._M)
                tau_p = -kp * (q + dt * v - u) - kd * v
                rhs = -d.qfrc_bias
                rhs[:6] += root
                rhs[self.dofs] += tau_p
                A = self._M.copy()
                A[self.dofs, self.dofs] += dt * kd
                qacc = np.linalg.solve(A, rhs)
                tau = tau_p - dt * kd * qacc[self.dofs]
            d.qfrc_applied[self.dofs] = np.clip(tau, -self.force_limit, self.force_limit)
            d.qfrc_applied[:6] = root
            if self.mode is PDMode.EXPLICIT:
                mujoco.mj_step(m, d)
            else:
                mujoco.mj_step2(m, d)
