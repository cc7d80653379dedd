"""The thesis's evaluation metrics (EgoPose ch. 7, SimPoE ch. 5), on plain arrays.

Positions in metres in, millimetres out where the thesis reports mm. Root-centred metrics subtract
joint 0 (the pelvis). Foot sliding and ground penetration use the foot boxes' corners (the proxy's
"mesh vertices").

`physics_report` is the one definition of what a simulated estimate cost in non-physics, shared by
`physpose eval body`, `physpose motion track` and the pose monitor (the summary `make demo` prints):
teleports (resets that put the humanoid back on its reference) per minute and how far each jumped, the
residual root force and torque (mean, p95, impulse per second), and the share of physically valid frames
(residual force <= VALID_FORCE_BW and no teleport within VALID_CLEAR_S). None of them is clipped: a
residual "within its bound" is not a result, so the p95 is reported against the bound, never as success.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "VALID_CLEAR_S",
    "VALID_FORCE_BW",
    "acceleration_error",
    "average_acceleration",
    "foot_sliding",
    "ground_penetration",
    "heading_centred",
    "mean_joint_error_deg",
    "mpjpe",
    "number_of_resets",
    "pa_mpjpe",
    "physics_report",
    "pose_error",
    "velocity_error",
]

Array = NDArray[np.float64]

VALID_FORCE_BW = 0.05  # a frame is physically valid with at most this residual root force (body weights) ...
VALID_CLEAR_S = 1.0  # ... and no teleport within this many seconds of it (either side)


def mean_joint_error_deg(angles: Array, ref: Array) -> float:
    """Mean absolute hinge-angle error (deg): the expert's tracking error."""
    return float(np.degrees(np.abs(np.asarray(angles) - np.asarray(ref))).mean())


def pose_error(pose: Array, ref: Array) -> float:
    """E_pose = 1/T sum_t ||p_t - p^_t||_2 over pose vectors (T, D)."""
    return float(np.linalg.norm(np.asarray(pose) - np.asarray(ref), axis=-1).mean())


def velocity_error(pose: Array, ref: Array, dt: float = 1.0) -> float:
    """E_vel = 1/T sum_t ||v_t - v^_t||_2, velocities by finite differences of the poses."""
    v = np.diff(np.asarray(pose), axis=0) / dt
    vr = np.diff(np.asarray(ref), axis=0) / dt
    return float(np.linalg.norm(v - vr, axis=-1).mean())


def average_acceleration(joint_angles: Array, dt: float = 1.0) -> float:
    """A_accl = 1/(T G) sum_t ||a_t||_1, joint accelerations (T, G) by second differences."""
    acc = np.diff(np.asarray(joint_angles), n=2, axis=0) / dt**2
    return float(np.abs(acc).sum() / (acc.shape[0] * acc.shape[1]))


def number_of_resets(fell: Array) -> int:
    """N_reset: how many times the humanoid became unstable (rising edges of a per-frame fall flag)."""
    f = np.asarray(fell, dtype=bool)
    return int(f[0]) + int(np.count_nonzero(f[1:] & ~f[:-1])) if f.size else 0


def _centre(joints: Array) -> Array:
    j = np.asarray(joints, dtype=float)
    return np.asarray(j - j[..., :1, :])


def heading_centred(joints: Array, root_quats: Array) -> Array:
    """Joints (T, J, 3) root-centred and turned into each frame's root heading frame (root w-x-y-z quats
    (T, 4)): poses compared without where the body is or which way it faces."""
    from physpose.humanoid.quat import heading_rotation

    j = _centre(joints)
    return np.stack([f @ heading_rotation(q) for f, q in zip(j, np.asarray(root_quats), strict=True)])


def mpjpe(joints: Array, ref: Array) -> float:
    """Mean per joint position error (mm), root-centred; joints (T, J, 3) in metres."""
    return float(1000 * np.linalg.norm(_centre(joints) - _centre(ref), axis=-1).mean())


def _procrustes(x: Array, y: Array) -> Array:
    """x aligned to y by the similarity transform (rotation, scale, translation) that fits best."""
    mx, my = x.mean(0), y.mean(0)
    x0, y0 = x - mx, y - my
    u, s, vt = np.linalg.svd(x0.T @ y0)
    d = np.sign(np.linalg.det(u @ vt))
    corr = np.diag([1.0, 1.0, d])
    r = u @ corr @ vt
    scale = float((s * np.diag(corr)).sum() / (x0**2).sum())
    return np.asarray(scale * x0 @ r + my)


def pa_mpjpe(joints: Array, ref: Array) -> float:
    """Procrustes-aligned MPJPE (mm): per frame, after the best rotation, scale and translation."""
    j, r = np.asarray(joints, dtype=float), np.asarray(ref, dtype=float)
    errors = [1000 * np.linalg.norm(_procrustes(a, b) - b, axis=-1).mean() for a, b in zip(j, r, strict=True)]
    return float(np.mean(errors))


def acceleration_error(joints: Array, ref: Array) -> float:
    """Accel (mm/frame^2): mean norm of the difference of root-centred joint accelerations."""
    a = np.diff(_centre(joints), n=2, axis=0)
    b = np.diff(_centre(ref), n=2, axis=0)
    return float(1000 * np.linalg.norm(a - b, axis=-1).mean())


def foot_sliding(corners: Array, contact_height: float = 0.005) -> float:
    """FS (mm): mean horizontal displacement of foot corners (T, V, 3) in contact in two adjacent frames."""
    c = np.asarray(corners, dtype=float).reshape(np.shape(corners)[0], -1, 3)
    touch = c[..., 2] <= contact_height
    both = touch[1:] & touch[:-1]
    if not both.any():
        return 0.0
    step = np.linalg.norm(c[1:, :, :2] - c[:-1, :, :2], axis=-1)
    return float(1000 * step[both].mean())


def ground_penetration(corners: Array) -> float:
    """GP (mm): mean depth below the floor (z = 0) of the foot corners that are below it."""
    z = np.asarray(corners, dtype=float)[..., 2].ravel()
    below = z < 0
    return float(1000 * -z[below].mean()) if below.any() else 0.0


def physics_report(
    residual: Array,
    teleports: NDArray[np.bool_],
    *,
    fps: float,
    weight: float,
    jumps_m: Array | None = None,
) -> dict[str, float]:
    """What a simulated stretch cost in non-physics, per frame (T frames at `fps`):

    residual (T, 6): the root force (N) and torque (N m) the step into each frame applied (zeros where no
    step was taken); teleports (T,): the frame's state was reset onto the reference (a teleport);
    jumps_m: how far each teleport moved the body (mean over its bodies, m), one per True in teleports
    (jump_mean_m is NaN without any).

    Returns teleports_per_min, jump_mean_m, force_mean_bw / force_p95_bw (and _n), torque_mean_nm /
    torque_p95_nm, impulse_bw_s_per_s (the residual force's impulse per second of motion, body weight
    seconds per second: its mean over time, reset frames included) and valid_share."""
    r = np.asarray(residual, dtype=np.float64).reshape(-1, 6)
    tele = np.asarray(teleports, dtype=bool).reshape(-1)
    n = len(r)
    if len(tele) != n:
        raise ValueError(f"residual has {n} frames and teleports {len(tele)}")
    if n == 0 or fps <= 0 or weight <= 0:
        raise ValueError(f"physics_report needs frames, a positive fps and weight (got {n}, {fps}, {weight})")
    force = np.linalg.norm(r[:, :3], axis=1)
    torque = np.linalg.norm(r[:, 3:], axis=1)
    minutes = n / fps / 60.0
    near = np.zeros(n, dtype=bool)
    span = round(VALID_CLEAR_S * fps)
    for i in np.flatnonzero(tele):
        near[max(0, i - span) : i + span + 1] = True
    valid = (force <= VALID_FORCE_BW * weight) & ~near
    jumps = np.asarray(jumps_m if jumps_m is not None else [], dtype=np.float64)
    return {
        "teleports": float(tele.sum()),
        "teleports_per_min": float(tele.sum() / minutes),
        "jump_mean_m": float(np.nanmean(jumps)) if np.isfinite(jumps).any() else math.nan,
        "force_mean_n": float(force.mean()),
        "force_p95_n": float(np.percentile(force, 95)),
        "force_mean_bw": float(force.mean() / weight),
        "force_p95_bw": float(np.percentile(force, 95) / weight),
        "torque_mean_nm": float(torque.mean()),
        "torque_p95_nm": float(np.percentile(torque, 95)),
        "impulse_bw_s_per_s": float(force.mean() / weight),  # sum(|F| dt) / (n dt): the time-mean force
        "valid_share": float(valid.mean()),
    }
