"""Physically tracked forecasts: the inverse kinematics recovers a pose from its body positions, and the
simulated humanoid following a future that sinks into the floor and slides keeps its feet on it."""

from __future__ import annotations

import numpy as np

from physpose.forecasting.tracked import fit_positions, track_sample
from physpose.forecasting.windows import FUTURE_FRAMES, PAST_FRAMES, clip_motions
from physpose.humanoid.kinematics import body_positions
from physpose.humanoid.model import Humanoid


def test_inverse_kinematics_recovers_a_walk_from_its_body_positions() -> None:
    h = Humanoid()
    motions, _ = clip_motions("val", h, keys=["walker/turn_left1"])
    q = motions[0].qpos[40:70]
    bodies = body_positions(h, q)
    start = q[0].copy()
    start[7:] = 0.0  # hinges from the rest pose: the fit has to find them
    fitted = fit_positions(h, bodies, start, iterations=10)
    err = np.linalg.norm(body_positions(h, fitted) - bodies, axis=-1)
    assert err.mean() < 0.01 and err.max() < 0.05  # within 1 cm on average (measured 1 mm)
    lo, hi = h.model.jnt_range[1:, 0], h.model.jnt_range[1:, 1]
    assert np.all(fitted[:, 7:] >= lo - 1e-9) and np.all(fitted[:, 7:] <= hi + 1e-9)


def test_a_sinking_sliding_future_is_tracked_on_the_floor() -> None:
    h = Humanoid()
    motions, _ = clip_motions("val", h, keys=["walker/turn_left1"])
    q = motions[0].qpos[20 : 20 + PAST_FRAMES + FUTURE_FRAMES]
    future = body_positions(h, q[PAST_FRAMES:]).copy()
    t = np.arange(FUTURE_FRAMES)[:, None]
    future[..., 2] -= 0.0008 * t  # sinks 5 cm over 2 s
    future[..., 0] += 0.004 * t  # and slides 24 cm forward
    out = track_sample(h, future, q[PAST_FRAMES - 1])
    fs, gp = f"{out.fs_kinematic:.1f} -> {out.fs_tracked:.1f}", f"{out.gp_kinematic:.1f} -> {out.gp_tracked:.1f}"
    ms = f"{out.ik_ms:.0f} + {out.track_ms:.0f}"
    wrench = f"{out.residual_force:.0f} N, {out.residual_torque:.0f} N m"
    print(f"\n[tracked] FS {fs} mm, GP {gp} mm, residual {wrench}, ms {ms}")
    assert out.kinematic.shape == out.tracked.shape == future.shape
    assert out.gp_kinematic > 15.0 and out.gp_tracked < 0.5 * out.gp_kinematic
    assert out.fs_tracked < out.fs_kinematic
    assert out.resets == 0
    assert out.residual_torque >= 0 and np.isfinite(out.residual_torque)
    # the tracked body still goes where the sample goes (within the anchor's leash and the slide it refused)
    assert np.linalg.norm(out.tracked[-1, 0, :2] - future[-1, 0, :2]) < 0.6
