"""EgoPose's networks in PyTorch, and their export to the ONNX graphs the run time steps.

Sizes follow the thesis where a measurement did not say otherwise: a small CNN on the pooled flow grid
(the thesis's three stride-4 convolutions need a full-resolution flow image; the grid is 24 x 32), a
forward LSTM of 128 (causal: the thesis's Bi-LSTM needs the future), MLPs of (300, 200) for the state
regressor, the policy (the correction of the motion-matching controller's action) and the value.
Normalization lives inside the graphs: the encoder takes the flow in pixels, the policy and value take
raw state features, the regressor returns raw features, so a caller cannot feed them differently from
how they were trained.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray
from torch import Tensor, nn

from physpose.egopose.card import NETWORKS, EgoCard
from physpose.training.ego_rollouts import NumpyMLP
from physpose.training.toolkit import Standardize, export_onnx, linear_layers, mlp, onnx_error

__all__ = [
    "FlowEncoder",
    "KinematicBaseline",
    "PolicyNet",
    "StateRegressor",
    "ValueNet",
    "check_exports",
    "export_all",
    "numpy_policy",
    "state_normalizer",
]


def last_linear(net: nn.Sequential) -> nn.Linear:
    layer = net[-1]
    assert isinstance(layer, nn.Linear)
    return layer


HIDDEN = (300, 200)  # the thesis's MLP widths (regressor, policy, value)


def state_normalizer(mean: NDArray[np.floating], std: NDArray[np.floating]) -> Standardize:
    """z-scores state features with fixed statistics, clipped to +-5 (the online z-filter frozen after the
    demonstrations)."""
    return Standardize(mean, std, clip=5.0)


class FlowEncoder(nn.Module):
    """psi_t = CNN(flow_t); phi_t = LSTM(psi_1..t). Flow grids (..., gh, gw, 2) in pixels."""

    flow_scale: Tensor

    def __init__(self, flow_std: NDArray[np.floating], hidden: int = 128, grid: tuple[int, int] = (24, 32)) -> None:
        super().__init__()
        self.register_buffer("flow_scale", torch.tensor(1.0 / np.maximum(flow_std, 1e-3), dtype=torch.float32))
        gh, gw = grid
        self.cnn = nn.Sequential(
            nn.Conv2d(2, 16, 3, 1, 1),
            nn.ReLU(),
            nn.Conv2d(16, 32, 4, 2, 1),
            nn.ReLU(),
            nn.Conv2d(32, 32, 4, 2, 1),
            nn.ReLU(),
            nn.Conv2d(32, 16, 3, 2, 1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            n = self.cnn(torch.zeros(1, 2, gh, gw)).shape[1]
        self.fc = nn.Sequential(nn.Linear(n, hidden), nn.ReLU())
        self.lstm = nn.LSTM(hidden, hidden, batch_first=True)
        self.hidden = hidden

    def features(self, flow: Tensor) -> Tensor:
        """psi of flow grids (B, T, gh, gw, 2) -> (B, T, hidden)."""
        b, t = flow.shape[:2]
        x = torch.clamp(flow * self.flow_scale, -5.0, 5.0).reshape(b * t, *flow.shape[2:]).permute(0, 3, 1, 2)
        out: Tensor = self.fc(self.cnn(x))
        return out.reshape(b, t, -1)

    def forward(self, flow: Tensor, state: tuple[Tensor, Tensor] | None = None) -> tuple[Tensor, Tensor]:
        """(psi, phi), each (B, T, hidden)."""
        psi = self.features(flow)
        phi, _ = self.lstm(psi, state)
        return psi, phi

    def step(self, flow: Tensor, h: Tensor, c: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """One frame (1, gh, gw, 2) and the LSTM state (1, 1, hidden) each -> psi, phi, h, c."""
        psi = self.features(flow[:, None])
        phi, (h2, c2) = self.lstm(psi, (h, c))
        return psi[:, 0], phi[:, 0], h2, c2


class StateRegressor(nn.Module):
    """phi -> state features (raw units); trained on the normalized features."""

    def __init__(self, norm: Standardize, hidden: int = 128, state: int = 67) -> None:
        super().__init__()
        self.norm = norm
        self.net = mlp(hidden, state, HIDDEN)

    def normalized(self, phi: Tensor) -> Tensor:
        out: Tensor = self.net(phi)
        return out

    def forward(self, phi: Tensor) -> Tensor:
        return self.norm.inverse(self.normalized(phi))

    @property
    def state_size(self) -> int:
        return int(last_linear(self.net).out_features)


class PolicyNet(nn.Module):
    """(state features, phi) -> the correction of the controller's action (physpose.policies.action
    layout); the last layer starts at zero, so training starts from the controller itself."""

    def __init__(self, norm: Standardize, action: int, hidden: int = 128, state: int = 67) -> None:
        super().__init__()
        self.norm = norm
        self.net = mlp(state + hidden, action, HIDDEN, zero_last=True)
        self.action_size = action

    def forward(self, state: Tensor, phi: Tensor) -> Tensor:
        out: Tensor = self.net(torch.cat([self.norm(state), phi], dim=-1))
        return out


def numpy_policy(net: PolicyNet) -> NumpyMLP:
    """The policy's numpy copy, for the rollout workers."""
    return NumpyMLP(
        linear_layers(net.net), net.norm.mean.numpy().astype(np.float64), net.norm.std.numpy().astype(np.float64)
    )


class ValueNet(nn.Module):
    def __init__(self, norm: Standardize, hidden: int = 128, state: int = 67) -> None:
        super().__init__()
        self.norm = norm
        self.net = mlp(state + hidden, 1, HIDDEN)

    def forward(self, state: Tensor, phi: Tensor) -> Tensor:
        out: Tensor = self.net(torch.cat([self.norm(state), phi], dim=-1))
        return out


class KinematicBaseline(nn.Module):
    """ERD-like kinematic forecaster: a GRU encodes the past states, a GRU cell rolls the future out,
    each step a residual on the last (normalized) state. No physics."""

    def __init__(self, norm: Standardize, hidden: int = 128, state: int = 67) -> None:
        super().__init__()
        self.norm = norm
        self.encoder = nn.GRU(state, hidden, batch_first=True)
        self.cell = nn.GRUCell(state, hidden)
        self.out = nn.Linear(hidden, state)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def encode(self, states: Tensor) -> Tensor:
        _, h = self.encoder(self.norm(states))
        out: Tensor = h[0]
        return out

    def step_normalized(self, z: Tensor, h: Tensor) -> tuple[Tensor, Tensor]:
        h2 = self.cell(z, h)
        return z + self.out(h2), h2

    def rollout(self, past: Tensor, steps: int) -> Tensor:
        """Normalized future states (B, steps, state) after raw past states (B, P, state)."""
        h = self.encode(past)
        z = self.norm(past[:, -1])
        out = []
        for _ in range(steps):
            z, h = self.step_normalized(z, h)
            out.append(z)
        return torch.stack(out, dim=1)


class _Graph(nn.Module):
    """Wraps one method of a module as the forward of an exportable graph."""

    def __init__(self, owner: nn.Module, method: str) -> None:
        super().__init__()
        self.owner = owner
        self.method = method

    def forward(self, *args: Tensor) -> object:
        if self.method == "kinematic_encoder":
            assert isinstance(self.owner, KinematicBaseline)
            return self.owner.encode(args[0])[None]
        if self.method == "kinematic_step":
            kin = self.owner
            assert isinstance(kin, KinematicBaseline)
            z, h = kin.step_normalized(kin.norm(args[0]), args[1][0])
            return kin.norm.inverse(z), h[None]
        return getattr(self.owner, self.method)(*args)


def export_all(
    folder: Path,
    encoder: FlowEncoder,
    regressor: StateRegressor,
    policy: PolicyNet,
    value: ValueNet,
    kinematic: KinematicBaseline,
    grid: tuple[int, int],
    context_frames: int,
) -> dict[str, str]:
    """Writes the ONNX graphs of `NETWORKS` into `folder`; returns network -> file name."""
    folder.mkdir(parents=True, exist_ok=True)
    hd = encoder.hidden
    st = regressor.state_size
    gh, gw = grid
    z = torch.zeros(1, 1, hd)
    examples: dict[str, tuple[nn.Module, tuple[Tensor, ...]]] = {
        "encoder": (_Graph(encoder, "step"), (torch.randn(1, gh, gw, 2), z, z)),
        "regressor": (regressor, (torch.randn(1, hd),)),
        "policy": (policy, (torch.randn(1, st), torch.randn(1, hd))),
        "value": (value, (torch.randn(1, st), torch.randn(1, hd))),
        "kinematic_encoder": (_Graph(kinematic, "kinematic_encoder"), (torch.randn(1, context_frames, st),)),
        "kinematic_step": (_Graph(kinematic, "kinematic_step"), (torch.randn(1, st), torch.randn(1, 1, hd))),
    }
    return {
        name: export_onnx(
            module,
            args,
            folder / f"{name}.onnx",
            *NETWORKS[name],
            dynamic_axes={"states": {1: "frames"}} if name == "kinematic_encoder" else None,
        )
        for name, (module, args) in examples.items()
    }


@torch.no_grad()
def check_exports(folder: Path, nets: dict[str, nn.Module], card: EgoCard) -> dict[str, float]:
    """Largest |ONNX - PyTorch| of each network on random inputs (physpose.training.toolkit.onnx_error)."""
    from physpose.egopose.models import EgoModels

    onnx = EgoModels(folder).nets
    g = torch.Generator().manual_seed(0)
    hd, st = card.hidden, card.state_size
    gh, gw = card.flow.grid_height, card.flow.grid_width
    enc, reg, pol, val, kin = (nets[k] for k in ("encoder", "regressor", "policy", "value", "kinematic"))
    assert isinstance(enc, FlowEncoder) and isinstance(kin, KinematicBaseline)
    flow = torch.randn(1, gh, gw, 2, generator=g) * 5
    h0, c0 = torch.randn(1, 1, hd, generator=g) * 0.5, torch.randn(1, 1, hd, generator=g) * 0.5
    state = torch.tensor(card.training["state_mean"], dtype=torch.float32)[None] + 0.1 * torch.randn(1, st, generator=g)
    phi = torch.randn(1, hd, generator=g) * 0.3
    states = state[:, None].expand(1, card.forecast_context_frames, st).contiguous()
    hk = kin.encode(states)
    z2, h2 = kin.step_normalized(kin.norm(state), hk)
    psi, phi1, h1, c1 = enc.step(flow, h0, c0)
    return {
        "encoder": onnx_error(
            onnx["encoder"], {"flow": flow, "h": h0, "c": c0}, {"psi": psi, "phi": phi1, "h_out": h1, "c_out": c1}
        ),
        "regressor": onnx_error(onnx["regressor"], {"phi": phi}, {"state": reg(phi)}),
        "policy": onnx_error(onnx["policy"], {"state": state, "phi": phi}, {"action": pol(state, phi)}),
        "value": onnx_error(onnx["value"], {"state": state, "phi": phi}, {"value": val(state, phi)}),
        "kinematic_encoder": onnx_error(onnx["kinematic_encoder"], {"states": states}, {"h": hk[None]}),
        "kinematic_step": onnx_error(
            onnx["kinematic_step"],
            {"state": state, "h": hk[None]},
            {"next_state": kin.norm.inverse(z2), "h_out": h2[None]},
        ),
    }
