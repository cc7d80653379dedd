"""The learning toolkit every trainer uses (physpose.training.toolkit and numpy_toolkit, the running
normaliser of physpose.policies.normalizer and the fail-safe's calibration), each piece against numbers
worked out by hand or by numpy."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from physpose.policies.failsafe import calibrate
from physpose.policies.normalizer import Normalizer, RunningNormalizer
from physpose.training.numpy_toolkit import gae


def test_gae_terminal_and_truncated_by_hand() -> None:
    rewards, values, gamma, lam = [1.0, 1.0, 1.0], [0.5, 0.4, 0.3], 0.9, 0.8
    # deltas r_t + gamma V(s_t+1) - V(s_t): 0.86, 0.87, then 1 + 0.9 * last - 0.3; A_t = d_t + 0.72 A_t+1
    adv, ret = gae(rewards, values, 0.0, gamma, lam)  # a terminal state: nothing after it
    np.testing.assert_allclose(adv, [1.84928, 1.374, 0.7], atol=1e-12)
    np.testing.assert_allclose(ret, np.array([1.84928, 1.374, 0.7]) + values, atol=1e-12)
    adv, ret = gae(rewards, values, 2.0, gamma, lam)  # cut at the horizon: V(s_T) = 2 carries the return on
    np.testing.assert_allclose(adv, [2.7824, 2.67, 2.5], atol=1e-12)
    # lambda = 1: the discounted return bootstrapped with gamma^T V(s_T)
    _, ret = gae(rewards, values, 2.0, gamma, 1.0)
    np.testing.assert_allclose(ret[0], 1 + 0.9 + 0.81 + 0.729 * 2.0, atol=1e-12)
    with pytest.raises(ValueError, match="3 rewards but 2 values"):
        gae(rewards, values[:2], 0.0, gamma, lam)


def test_running_normalizer_equals_numpy_over_the_concatenated_batches() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(3.0, 2.0, size=(1000, 4)) * np.array([1, 10, 0.1, 1])
    run = RunningNormalizer(4)
    for part in np.split(x, [1, 2, 50, 51, 400, 999]):  # uneven batches, single rows among them
        run.update(part)
    run.update(np.zeros((0, 4)))  # an empty batch changes nothing
    np.testing.assert_allclose(run.mean, x.mean(0), rtol=1e-12)
    np.testing.assert_allclose(run.var, x.var(0, ddof=1), rtol=1e-10)
    frozen = run.frozen()
    np.testing.assert_allclose(frozen.std, x.std(0, ddof=1), rtol=1e-10)
    np.testing.assert_allclose(frozen(x[:5]), np.clip((x[:5] - x.mean(0)) / x.std(0, ddof=1), -5, 5), rtol=1e-9)
    assert np.abs(frozen(x * 100)).max() == frozen.clip
    # a card stores mean and std as they are: reading one back applies exactly the same z-score
    again = Normalizer.from_dict(frozen.to_dict())
    np.testing.assert_array_equal(again(x[:5]), frozen(x[:5]))
    # a constant feature gets the floor, not a division by zero
    const = RunningNormalizer(1)
    const.update(np.ones((10, 1)))
    assert const.frozen(floor=1e-3).std[0] == 1e-3


def test_fail_safe_calibration_accepts_only_a_rule_that_beats_none() -> None:
    falling = [10.0] * 50 + [4.5] * 10
    best, _ = calibrate([(falling, True), (falling, True), ([10.0] * 60, False)])
    assert best["accepted"] and best["detected"] == 2 and best["false_alarms"] == 0
    best, _ = calibrate([(falling, False)])  # a dip that is no fall: the best a rule can do is not to fire
    assert not best["accepted"] and best["detected"] == 0


@pytest.fixture(scope="module")
def toolkit() -> Any:
    pytest.importorskip("torch")
    from physpose.training import toolkit

    return toolkit


def test_ppo_loss_clips_the_ratio_by_hand(toolkit: Any) -> None:
    import torch

    old = torch.zeros(4)
    logp = torch.log(torch.tensor([1.5, 0.5, 1.5, 0.5])).requires_grad_()
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0])
    loss = toolkit.ppo_loss(logp, old, adv, clip=0.2)
    # min(r A, clip(r) A): 1.2 (clipped), 0.5, -1.5, -0.8 (clipped); the loss is minus their mean
    assert float(loss.detach()) == pytest.approx(-(1.2 + 0.5 - 1.5 - 0.8) / 4)
    loss.backward()
    grad = logp.grad
    assert grad is not None
    assert grad[0] == 0 and grad[3] == 0  # a clipped sample pushes no further
    assert grad[1] == pytest.approx(-0.5 / 4) and grad[2] == pytest.approx(1.5 / 4)
    # a far-off sample gives a large finite loss, never inf or nan
    assert torch.isfinite(toolkit.ppo_loss(torch.tensor([1000.0]), torch.zeros(1), torch.tensor([-1.0])))
    # the log probability without its constant
    a, m, s = torch.tensor([[0.3, -1.0]]), torch.tensor([[0.1, 0.0]]), torch.tensor([0.5, 2.0])
    ref = torch.distributions.Normal(m, s).log_prob(a).sum(-1) + torch.log(s).sum() + np.log(2 * np.pi)
    assert float(toolkit.gaussian_log_prob(a, m, s)) == pytest.approx(float(ref), abs=1e-6)


def test_ppo_update_moves_the_mean_toward_good_actions(toolkit: Any) -> None:
    import torch

    torch.manual_seed(0)
    mean = torch.zeros(1, requires_grad=True)
    act = torch.randn(256, 1) * 0.5
    adv = act[:, 0].numpy().astype(np.float64)  # actions above the mean were better
    old = toolkit.gaussian_log_prob(act, mean.detach().expand(256, 1), 0.5)
    opt = torch.optim.SGD([mean], lr=0.05)
    toolkit.ppo_update(
        lambda idx: toolkit.gaussian_log_prob(act[idx], mean.expand(len(idx), 1), 0.5),
        old,
        adv,
        opt,
        epochs=2,
        batch=64,
        max_grad_norm=1.0,
    )
    assert float(mean) > 0.0


def test_mlp_shapes_and_its_numpy_copy(toolkit: Any) -> None:
    import torch
    from torch import nn

    net = toolkit.mlp(5, 3, (7, 4))
    assert [m.out_features for m in net if isinstance(m, nn.Linear)] == [7, 4, 3]
    assert net(torch.zeros(2, 5)).shape == (2, 3)
    x = np.random.default_rng(1).normal(size=(6, 5))
    ref = net(torch.tensor(x, dtype=torch.float32)).detach().numpy()
    np.testing.assert_allclose(toolkit.NumpyMlp(toolkit.linear_layers(net))(x), ref, atol=1e-5)
    zero = toolkit.mlp(5, 3, (8,), zero_last=True, activation=nn.Tanh)
    assert isinstance(zero[1], nn.Tanh) and len(zero) == 3
    assert torch.count_nonzero(zero(torch.randn(4, 5))) == 0
    norm = toolkit.Standardize(np.array([1.0, 2.0]), np.array([2.0, 0.0]), clip=3.0)
    z = norm(torch.tensor([[3.0, 2.5]]))
    np.testing.assert_allclose(z.numpy(), [[1.0, 3.0]])  # std floored at 1e-3, then clipped at 3
    np.testing.assert_allclose(norm.inverse(torch.tensor([[1.0, 0.0]])).numpy(), [[3.0, 2.0]])


def test_export_check_catches_a_mismatch(toolkit: Any, tmp_path: Path) -> None:
    import torch

    from physpose.errors import ExportError
    from physpose.policies.onnx import OnnxNet

    torch.manual_seed(0)
    net = toolkit.mlp(4, 2, (8,))
    name = toolkit.export_onnx(net, (torch.zeros(1, 4),), tmp_path / "net.onnx", ["x"], ["y"], {"x": {0: "B"}})
    onnx = OnnxNet(tmp_path / name)
    x = torch.randn(3, 4)
    with torch.no_grad():
        good = toolkit.onnx_error(onnx, {"x": x}, {"y": net(x)})
        assert good < 1e-5
        assert toolkit.require_close({"net": good}) == {"net": good}
        net[0].bias.add_(0.1)  # the trained network moved on: the exported file no longer matches it
        bad = toolkit.onnx_error(onnx, {"x": x}, {"y": net(x)})
    assert bad > 1e-3
    with pytest.raises(ExportError, match="net"):
        toolkit.require_close({"net": bad})
