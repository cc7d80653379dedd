"""The one definition of what a simulated estimate cost in non-physics (physpose.humanoid.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from physpose.humanoid.metrics import VALID_CLEAR_S, VALID_FORCE_BW, physics_report

WEIGHT = 600.0


def _residual(force_n: np.ndarray, torque_nm: float = 0.0) -> np.ndarray:
    r = np.zeros((len(force_n), 6))
    r[:, 0] = force_n
    r[:, 5] = torque_nm
    return r


def test_teleports_per_minute_and_their_jumps() -> None:
    n = 300  # 10 s at 30 Hz
    tele = np.zeros(n, bool)
    tele[[50, 200]] = True
    rep = physics_report(_residual(np.zeros(n)), tele, fps=30.0, weight=WEIGHT, jumps_m=np.array([0.2, 0.4]))
    assert rep["teleports"] == 2
    assert rep["teleports_per_min"] == pytest.approx(12.0)
    assert rep["jump_mean_m"] == pytest.approx(0.3)
    # no frame within 1 s of a teleport is valid, every other one is (no residual at all)
    span = round(VALID_CLEAR_S * 30)
    invalid = len(set(range(50 - span, 50 + span + 1)) | set(range(200 - span, 200 + span + 1)))
    assert rep["valid_share"] == pytest.approx((n - invalid) / n)


def test_residual_figures_are_the_applied_wrench_in_body_weights() -> None:
    n = 100
    force = np.where(np.arange(n) % 2 == 0, 0.01, 0.30) * WEIGHT  # every other frame 0.3 BW
    rep = physics_report(_residual(force, torque_nm=20.0), np.zeros(n, bool), fps=30.0, weight=WEIGHT)
    assert rep["force_mean_bw"] == pytest.approx(0.155)
    assert rep["force_p95_bw"] == pytest.approx(0.30)
    assert rep["force_mean_n"] == pytest.approx(0.155 * WEIGHT)
    assert rep["torque_mean_nm"] == pytest.approx(20.0)
    assert rep["impulse_bw_s_per_s"] == pytest.approx(0.155)  # N s per second of motion, in body weights
    assert rep["valid_share"] == pytest.approx(0.5)  # the 0.01 BW frames; the 0.3 BW ones are over 0.05
    assert 0.01 < VALID_FORCE_BW < 0.30
    assert rep["teleports_per_min"] == 0 and math.isnan(rep["jump_mean_m"])


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="teleports"):
        physics_report(np.zeros((10, 6)), np.zeros(9, bool), fps=30.0, weight=WEIGHT)
    with pytest.raises(ValueError, match="positive fps"):
        physics_report(np.zeros((10, 6)), np.zeros(10, bool), fps=0.0, weight=WEIGHT)
