"""A policy's action vector and the humanoid Action it stands for (thesis §5.3: a = (u, eta, lambda_p, lambda_d)).

The network outputs one normalized vector, laid out as
  [0, nu)                    PD targets as offsets from the current joint angles: u = q + offset + scale * x
  [nu, nu + 6)               residual root force and torque in units of the bound: eta = x * limit
  [nu + 6, nu + 6 + m)       meta-PD: log kp scale per substep, clipped to +-meta_log_range
  [nu + 6 + m, nu + 6 + 2m)  meta-PD: log kd scale per substep
with m = substeps (15). `decode` and `encode` are exact inverses within the clips, so a demonstration
(an expert's Action) becomes a training target the same way a policy's output becomes an Action.
`correct` reads the same vector as a correction of a base Action (SimPoE's residual form u = q~ + du:
targets offset, residual added, gains scaled). The controller bounds the residual again
(physpose.humanoid.control.ResidualBound): a policy cannot exceed it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.control import Action, ResidualBound

__all__ = ["ActionSpace"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ActionSpace:
    target_offset: Array  # (nu,) rad
    target_scale: Array  # (nu,) rad per unit
    bound: ResidualBound
    weight: float  # N: the body weight the force bound is a fraction of
    substeps: int = 15
    meta_log_range: float = float(np.log(2.0))
    residual_clip: float = 1.0  # |x| per component of the residual part

    @property
    def nu(self) -> int:
        return int(self.target_offset.shape[0])

    @property
    def size(self) -> int:
        return self.nu + 6 + 2 * self.substeps

    def _limits(self) -> Array:
        f = self.bound.force_bw * self.weight
        return np.array([f, f, f, self.bound.torque_nm, self.bound.torque_nm, self.bound.torque_nm])

    def decode(self, x: Array, joint_angles: Array) -> Action:
        """The Action of a normalized vector `x` at a state whose hinge angles are `joint_angles`."""
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        nu, m = self.nu, self.substeps
        targets = np.asarray(joint_angles) + self.target_offset + self.target_scale * x[:nu]
        residual = np.clip(x[nu : nu + 6], -self.residual_clip, self.residual_clip) * self._limits()
        r = self.meta_log_range
        kp = np.exp(np.clip(x[nu + 6 : nu + 6 + m], -r, r))
        kd = np.exp(np.clip(x[nu + 6 + m : nu + 6 + 2 * m], -r, r))
        return Action(targets=targets, residual=residual, kp_scale=kp, kd_scale=kd)

    def correct(self, base: Action, x: Array) -> Action:
        """`base` corrected by the vector x: targets + offset + scale * x, residual + x * limit, gains scaled."""
        x = np.asarray(x, dtype=np.float64).reshape(-1)
        nu, m = self.nu, self.substeps
        r = self.meta_log_range
        extra = np.clip(x[nu : nu + 6], -self.residual_clip, self.residual_clip) * self._limits()
        return Action(
            targets=np.asarray(base.targets) + self.target_offset + self.target_scale * x[:nu],
            residual=extra if base.residual is None else np.asarray(base.residual) + extra,
            kp_scale=np.exp(np.clip(x[nu + 6 : nu + 6 + m], -r, r)),
            kd_scale=np.exp(np.clip(x[nu + 6 + m : nu + 6 + 2 * m], -r, r)),
        )

    def encode(self, action: Action, joint_angles: Array) -> Array:
        """The normalized vector of an Action (no meta-PD: zeros; no residual: zeros)."""
        nu, m = self.nu, self.substeps
        out = np.zeros(self.size)
        out[:nu] = (np.asarray(action.targets) - np.asarray(joint_angles) - self.target_offset) / self.target_scale
        if action.residual is not None:
            out[nu : nu + 6] = np.clip(
                np.asarray(action.residual) / self._limits(), -self.residual_clip, self.residual_clip
            )
        if action.kp_scale is not None:
            out[nu + 6 : nu + 6 + m] = np.log(np.broadcast_to(action.kp_scale, (m,)))
        if action.kd_scale is not None:
            out[nu + 6 + m :] = np.log(np.broadcast_to(action.kd_scale, (m,)))
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "layout": "targets (nu) | residual / bound (6) | log kp scale (substeps) | log kd scale (substeps)",
            "target_offset": self.target_offset.tolist(),
            "target_scale": self.target_scale.tolist(),
            "residual_bound": {"force_bw": self.bound.force_bw, "torque_nm": self.bound.torque_nm},
            "weight_n": self.weight,
            "substeps": self.substeps,
            "meta_log_range": self.meta_log_range,
            "residual_clip": self.residual_clip,
        }

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ActionSpace:
        b = d["residual_bound"]
        return ActionSpace(
            np.asarray(d["target_offset"], dtype=np.float64),
            np.asarray(d["target_scale"], dtype=np.float64),
            ResidualBound(float(b["force_bw"]), float(b["torque_nm"])),
            float(d["weight_n"]),
            int(d["substeps"]),
            float(d["meta_log_range"]),
            float(d["residual_clip"]),
        )
