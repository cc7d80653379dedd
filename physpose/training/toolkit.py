"""The learning toolkit every trainer shares (the `[train]` extra: torch; the run time never imports it).

- schedules and records: `Stages` (seeds, threads, each stage's seconds), `Budget` (a stage's wall-clock
  budget, a cosine rate over it), `Progress`,
  `Curves` and `loss_curve_png` (loss curves for the model card);
- networks: `mlp` (ReLU MLP, one argument order for every trainer), `Standardize` (a fixed z-score inside
  a graph, the in-graph form of physpose.policies.normalizer.Normalizer), `linear_layers` (an MLP's arrays
  for numpy_toolkit.NumpyMlp in the rollout workers), `minibatches`, `fit_mse` (minibatch Adam on a mean
  squared error);
- reinforcement learning: `gae` (numpy_toolkit; (advantages, returns), V(s_T) bootstrapped at a cut),
  `spread` (episodes over a process pool),
  `gaussian_log_prob`, `ppo_loss` (the clipped surrogate) and `ppo_update` (epochs of minibatches);
- export: `export_onnx` (one graph, opset 17), `onnx_error` (largest |ONNX - PyTorch| of one network)
  and `require_close` (ExportError beyond 1e-4).

The running normaliser (physpose.policies.normalizer.RunningNormalizer) and the fail-safe's calibration
(physpose.policies.failsafe.calibrate) are numpy and live beside what reads them at run time.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from physpose.errors import ExportError
from physpose.policies.onnx import OnnxNet
from physpose.training.numpy_toolkit import NumpyMlp, gae, spread

__all__ = [
    "Budget",
    "Curves",
    "NumpyMlp",
    "Progress",
    "Stages",
    "Standardize",
    "export_onnx",
    "fit_mse",
    "gae",
    "gaussian_log_prob",
    "linear_layers",
    "loss_curve_png",
    "minibatches",
    "mlp",
    "onnx_error",
    "ppo_loss",
    "ppo_update",
    "require_close",
    "spread",
]

Array = NDArray[np.float64]


class Budget:
    """A stage's wall-clock budget: whether it is spent, and a cosine learning-rate factor over it."""

    def __init__(self, seconds: float, spent: float = 0.0) -> None:
        """`spent`: seconds of this budget already used (a resumed run)."""
        self.start, self.seconds = time.monotonic() - spent, seconds

    def spent(self) -> float:
        return time.monotonic() - self.start

    def fraction(self) -> float:
        return min((time.monotonic() - self.start) / self.seconds, 1.0)

    def over(self) -> bool:
        return self.fraction() >= 1.0

    def cosine(self, floor: float = 0.02) -> float:
        return floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * self.fraction()))

    def schedule(self, opt: torch.optim.Optimizer, lr: float) -> None:
        """Sets the optimizer's rate to `lr` times the cosine factor of the time spent."""
        for group in opt.param_groups:
            group["lr"] = lr * self.cosine()


class Stages:
    """What a trainer's main sets up first: the seeds (torch's and a numpy generator, `rng`) and the thread
    count; then the wall-clock seconds of each stage (`done(name)`, printed), for the model card."""

    def __init__(self, seed: int, threads: int) -> None:
        torch.manual_seed(seed)
        torch.set_num_threads(max(1, threads))
        self.rng = np.random.default_rng(seed)
        self.started = self._t0 = time.monotonic()
        self.seconds: dict[str, float] = {}

    def done(self, name: str) -> None:
        """Ends stage `name` (begun when the previous one ended) and prints its time."""
        now = time.monotonic()
        self.seconds[name] = round(now - self._t0, 1)
        print(f"== {name}: {self.seconds[name]} s (total {now - self.started:.0f} s)", flush=True)
        self._t0 = time.monotonic()

    def restart(self) -> None:
        """The next stage begins now (what ran since the last one is no stage's)."""
        self._t0 = time.monotonic()


class Progress:
    """A one-line progress bar on stderr (no dependency)."""

    def __init__(self, label: str, total: int) -> None:
        self.label, self.total, self.start = label, total, time.monotonic()

    def update(self, i: int, loss: float) -> None:
        frac = (i + 1) / self.total
        bar = "#" * int(30 * frac)
        sys.stderr.write(
            f"\r{self.label} [{bar:<30}] {i + 1}/{self.total} loss {loss:8.4f} {time.monotonic() - self.start:6.1f}s"
        )
        if i + 1 == self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


class Curves:
    """Loss terms averaged over every `every` steps, per stage, and val metrics now and then (card and PNG)."""

    def __init__(self, every: int = 25) -> None:
        self.every = every
        self.series: dict[str, dict[str, list[float]]] = {}
        self._acc: dict[str, dict[str, list[float]]] = {}

    def add(self, stage: str, **terms: float) -> None:
        acc = self._acc.setdefault(stage, {})
        for k, v in terms.items():
            acc.setdefault(k, []).append(v)
        if len(next(iter(acc.values()))) == self.every:
            self.flush(stage)

    def flush(self, stage: str) -> None:
        acc = self._acc.pop(stage, {})
        out = self.series.setdefault(stage, {})
        for k, v in acc.items():
            out.setdefault(k, []).append(round(float(np.mean(v)), 5))

    def point(self, stage: str, name: str, value: float) -> None:
        self.series.setdefault(stage, {}).setdefault(name, []).append(round(value, 5))


def loss_curve_png(
    path: Path,
    curves: dict[str, dict[str, list[float]]],
    every: int,
    title: str,
    *,
    stages: tuple[str, ...] | None = None,
    twin: str = "val",
    twin_label: str = "val",
    ylabel: str = "loss",
    log: bool = True,
) -> None:
    """One panel per stage: each term against the training step (log scale), the `twin` series (a val
    metric measured now and then) on a twin axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stages = tuple(s for s in (stages or tuple(curves)) if s in curves)
    fig, axes = plt.subplots(1, len(stages), figsize=(6 * len(stages), 4), squeeze=False)
    for ax, stage in zip(axes[0], stages, strict=True):
        val = curves[stage].get(twin, [])
        for name, ys in curves[stage].items():
            if name != twin:
                ax.plot(np.arange(1, len(ys) + 1) * every, ys, label=name)
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("training step (batch)")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{stage} ({title})")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
        if val:
            steps = len(next((ys for n, ys in curves[stage].items() if n != twin), [0])) * every
            axis = ax.twinx()
            axis.plot(np.linspace(steps / len(val), steps, len(val)), val, "ko--", label=twin_label)
            axis.set_ylabel(twin_label)
            axis.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---- networks ---------------------------------------------------------------------------------------------


def mlp(
    d_in: int, d_out: int, hidden: Sequence[int], *, zero_last: bool = False, activation: type[nn.Module] = nn.ReLU
) -> nn.Sequential:
    """Linear layers of the `hidden` widths, each followed by `activation` (ReLU), then a linear output;
    `zero_last`: the output layer starts at zero (a correction that starts as none)."""
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(d_in, h), activation()]
        d_in = h
    layers.append(nn.Linear(d_in, d_out))
    net = nn.Sequential(*layers)
    if zero_last:
        last = net[-1]
        assert isinstance(last, nn.Linear)
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)
    return net


def linear_layers(net: nn.Sequential) -> list[tuple[Array, Array]]:
    """(weight, bias) of each linear layer, float64 (what NumpyMlp runs)."""
    return [
        (m.weight.detach().numpy().astype(np.float64), m.bias.detach().numpy().astype(np.float64))
        for m in net
        if isinstance(m, nn.Linear)
    ]


class Standardize(nn.Module):
    """z-scores inputs with fixed statistics inside a graph (so the ONNX file carries them); the standard
    deviation is floored at 1e-3, the output clipped to +-clip when `clip` is given; `inverse` maps back."""

    mean: Tensor
    std: Tensor

    def __init__(self, mean: NDArray[np.floating], std: NDArray[np.floating], clip: float | None = None) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(np.asarray(mean), dtype=torch.float32))
        self.register_buffer("std", torch.tensor(np.maximum(np.asarray(std), 1e-3), dtype=torch.float32))
        self.clip = clip

    def forward(self, x: Tensor) -> Tensor:
        z = (x - self.mean) / self.std
        return z if self.clip is None else torch.clamp(z, -self.clip, self.clip)

    def inverse(self, z: Tensor) -> Tensor:
        return z * self.std + self.mean


def minibatches(n: int, batch: int) -> Iterator[Tensor]:
    """The indices of one pass over n samples in a random order (torch's generator), `batch` at a time."""
    perm = torch.randperm(n)
    for i in range(0, n, batch):
        yield perm[i : i + batch]


def fit_mse(
    net: nn.Module,
    x: Array,
    y: Array,
    epochs: int,
    lr: float,
    budget: Budget,
    curves: Curves,
    stage: str,
    batch: int = 256,
) -> float:
    """Minibatch Adam on the mean squared error; stops at `epochs` or when the budget is spent."""
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    xt, yt = torch.tensor(x, dtype=torch.float32), torch.tensor(y, dtype=torch.float32)
    n = len(xt)
    loss = torch.zeros(())
    for _ in range(epochs):
        for idx in minibatches(n, batch):
            loss = ((net(xt[idx]) - yt[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            opt.step()
            curves.add(stage, mse=loss.item())
        if budget.over():
            break
    return float(loss.item())


# ---- PPO --------------------------------------------------------------------------------------------------


def gaussian_log_prob(actions: Tensor, mean: Tensor, std: Tensor | float) -> Tensor:
    """log N(actions; mean, diag(std^2)) summed over the last axis, without the constant (PPO's ratios
    only need differences)."""
    return -0.5 * (((actions - mean) / std) ** 2).sum(-1)


def ppo_loss(logp: Tensor, old_logp: Tensor, advantages: Tensor, clip: float = 0.2) -> Tensor:
    """PPO's clipped surrogate objective, negated (a loss): -mean(min(r A, clip(r, 1-e, 1+e) A)) with
    r = exp(logp - old_logp); the log-ratio is clamped to +-20 so that a far-off sample gives a large finite
    ratio, never inf * A."""
    ratio = torch.exp(torch.clamp(logp - old_logp, -20.0, 20.0))
    return -torch.min(ratio * advantages, torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * advantages).mean()


def ppo_update(
    log_prob: Callable[[Tensor], Tensor],
    old_logp: Tensor,
    advantages: Array,
    opt: torch.optim.Optimizer,
    *,
    epochs: int = 4,
    batch: int = 512,
    clip: float = 0.2,
    max_grad_norm: float | None = None,
    after_step: Callable[[Tensor, Tensor], None] | None = None,
) -> float:
    """`epochs` passes of minibatch PPO steps over one rollout: `log_prob(idx)` is the current policy's log
    probability of the minibatch's actions; the advantages are standardised over the rollout first; the
    gradient's norm is clipped when `max_grad_norm` is given; `after_step(idx, loss)` runs after each step
    (a value step on the same minibatch, a curve point). Returns the last minibatch's loss."""
    adv = torch.tensor((advantages - advantages.mean()) / (advantages.std() + 1e-8), dtype=torch.float32)
    params = [p for group in opt.param_groups for p in group["params"]]
    n = len(adv)
    loss = torch.zeros(())
    for _ in range(epochs):
        for idx in minibatches(n, batch):
            loss = ppo_loss(log_prob(idx), old_logp[idx], adv[idx], clip)
            opt.zero_grad()
            loss.backward()  # type: ignore[no-untyped-call]
            if max_grad_norm is not None:
                nn.utils.clip_grad_norm_(params, max_grad_norm)
            opt.step()
            if after_step is not None:
                after_step(idx, loss)
    return float(loss.item())


# ---- export -----------------------------------------------------------------------------------------------


def export_onnx(
    module: nn.Module,
    args: tuple[Tensor, ...],
    path: Path,
    inputs: Sequence[str],
    outputs: Sequence[str],
    dynamic_axes: dict[str, dict[int, str]] | None = None,
) -> str:
    """One network as an ONNX graph (opset 17, the TorchScript exporter) in eval mode; returns the file name."""
    module.eval()
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.onnx.export(
        module,
        args,
        str(path),
        input_names=list(inputs),
        output_names=list(outputs),
        opset_version=17,
        dynamic_axes=dynamic_axes,
        dynamo=False,
    )
    return path.name


def onnx_error(
    net: OnnxNet, inputs: Mapping[str, Tensor | NDArray[Any]], expected: Mapping[str, Tensor | NDArray[Any]]
) -> float:
    """Largest |ONNX - reference| over the named outputs of one network run on `inputs`; the reference is
    what the trained network computed on the same inputs."""
    feed = {k: _numpy(v).astype(np.float32) for k, v in inputs.items()}
    got = net.run(**feed)
    return max(
        float(np.abs(np.asarray(got[k]).reshape(np.shape(_numpy(v))) - _numpy(v)).max()) for k, v in expected.items()
    )


def require_close(errors: Mapping[str, float], tolerance: float = 1e-4) -> dict[str, float]:
    """`errors` (network -> largest |ONNX - PyTorch|) when all are within `tolerance`; else ExportError."""
    bad = {k: v for k, v in errors.items() if not v <= tolerance}
    if bad:
        raise ExportError(f"ONNX export differs from the trained network by more than {tolerance:g}: {bad}")
    return dict(errors)


def _numpy(x: Tensor | NDArray[Any]) -> NDArray[Any]:
    return x.detach().numpy() if isinstance(x, Tensor) else np.asarray(x)
