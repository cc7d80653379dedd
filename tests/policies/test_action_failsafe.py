"""The action space of the policies and the fail-safe."""

from __future__ import annotations

import numpy as np
import pytest

from physpose.humanoid.control import Action, ResidualBound
from physpose.policies.action import ActionSpace
from physpose.policies.failsafe import FailSafe


def space() -> ActionSpace:
    rng = np.random.default_rng(0)
    return ActionSpace(rng.normal(0, 0.1, 28), rng.uniform(0.05, 0.2, 28), ResidualBound(0.3, 100.0), 640.0)


def test_encode_and_decode_are_inverses() -> None:
    s = space()
    rng = np.random.default_rng(1)
    q = rng.normal(size=28)
    x = rng.uniform(-0.5, 0.5, s.size)
    a = s.decode(x, q)
    assert a.residual is not None and a.kp_scale is not None and a.kp_scale.shape == (15,)
    np.testing.assert_allclose(s.encode(a, q), x, atol=1e-12)
    expert = Action(targets=q + 0.1, residual=np.array([10.0, 0, 50.0, 0, 5.0, 0]))
    e = s.encode(expert, q)
    np.testing.assert_allclose(e[28 + 6 :], 0.0)  # no meta-PD: unit gains
    np.testing.assert_allclose(s.decode(e, q).residual, expert.residual)
    np.testing.assert_allclose(s.decode(e, q).targets, expert.targets)


def test_a_policy_cannot_ask_for_more_than_the_bound() -> None:
    s = space()
    x = np.zeros(s.size)
    x[28:34] = 50.0
    x[34:] = 10.0
    a = s.decode(x, np.zeros(28))
    assert a.residual is not None and a.kp_scale is not None
    assert np.abs(a.residual[:3]).max() <= 0.3 * 640.0 and np.abs(a.residual[3:]).max() <= 100.0
    assert a.kp_scale.max() == pytest.approx(2.0)
    round_trip = ActionSpace.from_dict(s.to_dict())
    np.testing.assert_allclose(round_trip.target_scale, s.target_scale)
    assert round_trip.bound == s.bound


def test_value_fail_safe_fires_on_a_drop_below_kappa_of_the_running_mean() -> None:
    fs = FailSafe("value", kappa=0.6, warmup=5)
    assert not any(fs.check(10.0 + 0.1 * i, 1.5) for i in range(20))
    assert fs.mean == pytest.approx(10.95)
    assert not fs.check(7.0, 1.5)  # 0.64 of the mean
    assert fs.check(6.0, 1.5)  # 0.55 of the mean
    assert fs.mean == pytest.approx((sum(10.0 + 0.1 * i for i in range(20)) + 7.0) / 21)  # a low value is not averaged
    naive = FailSafe("naive", head_height=0.9)
    assert not naive.check(0.0, 1.2) and naive.check(100.0, 0.8)
    off = FailSafe("off")
    assert not any(off.check(v, 0.1) for v in (10.0, 0.0, -5.0))
    with pytest.raises(ValueError, match="kappa"):
        FailSafe("value", kappa=1.5)
    with pytest.raises(ValueError, match="one of"):
        FailSafe("always")


def test_calibrate_picks_the_rule_that_detects_falls_without_false_alarms() -> None:
    from physpose.policies.failsafe import calibrate

    steady = [10.0] * 60
    # falls: the value sinks to 0.45 of its mean over the last 10 steps; steady episodes never dip
    falling = [10.0] * 50 + [4.5] * 10
    best, rows = calibrate([(falling, True), (falling, True), (steady, False)])
    assert best["detected"] == 2 and best["false_alarms"] == 0
    assert best["kappa"] > 0.45  # a threshold below the dip would not fire
    assert len(rows) == 15
    # a dip in an episode that does not fall is a false alarm for every rule that fires on it
    best2, _ = calibrate([(falling, False)])
    assert best2["detected"] == 0
