"""The motion forecaster's networks in PyTorch (physpose.training.motion trains them): the CVAE (a GRU
encoder of the past, the context c; a GRU encoder of the future, the posterior; a GRU decoder of the future
given (c, z)), DLow's K-head mapping of one eps to K codes, DSF's N codes; their export to the ONNX graphs
physpose.forecasting runs, and the check of those graphs against PyTorch. Poses go in and come out in
metres: each network normalises with fixed statistics (physpose.training.toolkit.Standardize, unclipped).
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import Tensor, nn

from physpose.forecasting.card import NETWORKS, MotionCard
from physpose.forecasting.metrics import ForecastError
from physpose.forecasting.windows import PAST_FRAMES
from physpose.training.motion_config import MotionArgs
from physpose.training.toolkit import Standardize, export_onnx, mlp, onnx_error

__all__ = ["CVAE", "DLowNet", "DSFNet", "Decoder", "SequenceEncoder", "check_exports", "export_all"]


class SequenceEncoder(nn.Module):
    """A GRU over normalised poses (B, L, V): its last hidden state (B, hidden)."""

    def __init__(self, norm: Standardize, pose_dim: int, hidden: int) -> None:
        super().__init__()
        self.norm = norm
        self.gru = nn.GRU(pose_dim, hidden, batch_first=True)

    def forward(self, poses: Tensor) -> Tensor:
        _, h = self.gru(self.norm(poses))
        out: Tensor = h[0]
        return out


class Decoder(nn.Module):
    """G(z, c): a GRU cell unrolled over the T future frames; each step reads the previous pose, z and the
    context and adds a residual to the previous pose (normalised space)."""

    def __init__(self, norm: Standardize, pose_dim: int, hidden: int, nz: int, frames: int) -> None:
        super().__init__()
        self.norm, self.frames = norm, frames
        self.init = nn.Linear(hidden + nz, hidden)
        self.cell = nn.GRUCell(pose_dim + nz + hidden, hidden)
        self.out = mlp(hidden, pose_dim, (hidden,), activation=nn.Tanh)

    def forward(self, context: Tensor, last: Tensor, z: Tensor) -> Tensor:
        y = self.norm(last)
        h = torch.tanh(self.init(torch.cat([context, z], dim=-1)))
        outs = []
        for _ in range(self.frames):
            h = self.cell(torch.cat([y, z, context], dim=-1), h)
            y = y + self.out(h)
            outs.append(y)
        return self.norm.inverse(torch.stack(outs, dim=1))


class CVAE(nn.Module):
    def __init__(self, norm: Standardize, pose_dim: int, hidden: int, nz: int, frames: int) -> None:
        super().__init__()
        self.nz = nz
        self.past_encoder = SequenceEncoder(norm, pose_dim, hidden)
        self.future_encoder = SequenceEncoder(norm, pose_dim, hidden)
        self.posterior = mlp(2 * hidden, 2 * nz, (hidden,), activation=nn.Tanh)
        self.decoder = Decoder(norm, pose_dim, hidden, nz, frames)

    def encode(self, past: Tensor, future: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The context c and the posterior's mean and log-variance of q(z | x, c)."""
        c = self.past_encoder(past)
        mu, logvar = self.posterior(torch.cat([self.future_encoder(future), c], dim=-1)).chunk(2, dim=-1)
        return c, mu, logvar

    def decode_many(self, c: Tensor, last: Tensor, z: Tensor) -> Tensor:
        """Futures (B, K, T, V) of latent codes z (B, K, nz) for contexts c (B, C)."""
        b, k, nz = z.shape
        x: Tensor = self.decoder(c.repeat_interleave(k, 0), last.repeat_interleave(k, 0), z.reshape(b * k, nz))
        return x.reshape(b, k, *x.shape[1:])


class DLowNet(nn.Module):
    """Q(c): its own GRU over the past, then K heads of a diagonal A_k and b_k; z_k = A_k eps + b_k."""

    def __init__(self, norm: Standardize, pose_dim: int, hidden: int, nz: int, k: int) -> None:
        super().__init__()
        self.k, self.nz = k, nz
        self.encoder = SequenceEncoder(norm, pose_dim, hidden)
        self.head = mlp(hidden, 2 * k * nz, (hidden,), activation=nn.Tanh)
        last = self.head[-1]
        assert isinstance(last, nn.Linear)
        # Start from K different reflections (A_k diagonal of +-1, b_k = 0, the first the identity): each has
        # zero KL to the prior and maps one eps to K different codes (the feasible set of §9.3's hard constraint).
        signs = torch.where(torch.rand(k, nz) < 0.5, -1.0, 1.0)
        signs[0] = 1.0
        with torch.no_grad():
            last.weight.mul_(0.1)
            last.bias.zero_()
            last.bias[: k * nz] = signs.flatten()

    def mappings(self, past: Tensor) -> tuple[Tensor, Tensor]:
        """The diagonals of A_k (B, K, nz) and b_k (B, K, nz)."""
        a, b = self.head(self.encoder(past)).chunk(2, dim=-1)
        return a.reshape(-1, self.k, self.nz), b.reshape(-1, self.k, self.nz)

    def forward(self, past: Tensor, eps: Tensor) -> Tensor:
        a, b = self.mappings(past)
        return a * eps[:, None, :] + b


class DSFNet(nn.Module):
    """S(c): its own GRU over the past, then N latent codes."""

    def __init__(self, norm: Standardize, pose_dim: int, hidden: int, nz: int, n: int, init: str = "prior") -> None:
        super().__init__()
        self.n, self.nz = n, nz
        self.encoder = SequenceEncoder(norm, pose_dim, hidden)
        self.head = mlp(hidden, n * nz, (hidden,), activation=nn.Tanh)
        if init == "prior":
            # Start from N fixed draws of the prior (weights scaled down): the first ground set is as diverse as
            # random CVAE sampling. With PyTorch's default init all N codes lie near 0 and decode to nearly one
            # future (E[|Y|] about 2 of N = 100), a collapse that a few hundred steps do not undo.
            last = self.head[-1]
            assert isinstance(last, nn.Linear)
            with torch.no_grad():
                last.weight.mul_(0.1)
                last.bias.copy_(torch.randn(n * nz))
        elif init != "small":
            raise ForecastError(f"--dsf-init must be 'prior' or 'small', got {init!r}")

    def forward(self, past: Tensor) -> Tensor:
        out: Tensor = self.head(self.encoder(past)).reshape(-1, self.n, self.nz)
        return out


class _Head(nn.Module):
    def __init__(self, cvae: CVAE, part: str) -> None:
        super().__init__()
        self.cvae, self.part = cvae, part

    def forward(self, *args: Tensor) -> Tensor:
        if self.part == "past_encoder":
            out: Tensor = self.cvae.past_encoder(args[0])
            return out
        decoded: Tensor = self.cvae.decoder(*args)
        return decoded


def export_all(
    folder: Path, cvae: CVAE, dlow: DLowNet, dsf_net: DSFNet, a: MotionArgs, pose_dim: int
) -> dict[str, str]:
    h, c = PAST_FRAMES, a.hidden
    examples: dict[str, tuple[nn.Module, tuple[Tensor, ...]]] = {
        "past_encoder": (_Head(cvae, "past_encoder"), (torch.randn(2, h, pose_dim),)),
        "decoder": (_Head(cvae, "decoder"), (torch.randn(2, c), torch.randn(2, pose_dim), torch.randn(2, a.nz))),
        "dlow": (dlow, (torch.randn(2, h, pose_dim), torch.randn(2, a.nz))),
        "dsf": (dsf_net, (torch.randn(2, h, pose_dim),)),
    }
    return {
        name: export_onnx(
            module,
            args,
            folder / f"{name}.onnx",
            *NETWORKS[name],
            dynamic_axes={n: {0: "B"} for n in (*NETWORKS[name][0], *NETWORKS[name][1])},
        )
        for name, (module, args) in examples.items()
    }


@torch.no_grad()
def check_exports(folder: Path, card: MotionCard, cvae: CVAE, dlow: DLowNet, dsf_net: DSFNet) -> dict[str, float]:
    """Largest |ONNX - PyTorch| of each network on random inputs (batches of 1 and 3); must stay within 1e-4."""
    from physpose.policies.onnx import OnnxNet

    g = torch.Generator().manual_seed(0)
    mean = torch.tensor(card.normaliser["mean"], dtype=torch.float32)
    std = torch.tensor(card.normaliser["std"], dtype=torch.float32)
    nets = {n: OnnxNet(folder / f, card.sha256.get(n)) for n, f in card.files.items()}

    out = dict.fromkeys(nets, 0.0)
    for b in (1, 3):
        past = mean + std * torch.randn(b, card.past_frames, card.pose_dim, generator=g)
        eps = torch.randn(b, card.nz, generator=g)
        context = cvae.past_encoder(past)
        z = torch.randn(b, card.nz, generator=g)
        last = past[:, -1]
        errors = {
            "past_encoder": onnx_error(nets["past_encoder"], {"past": past}, {"context": context}),
            "decoder": onnx_error(
                nets["decoder"], {"context": context, "last": last, "z": z}, {"future": cvae.decoder(context, last, z)}
            ),
            "dlow": onnx_error(nets["dlow"], {"past": past, "eps": eps}, {"z": dlow(past, eps)}),
            "dsf": onnx_error(nets["dsf"], {"past": past}, {"z": dsf_net(past)}),
        }
        out = {k: max(out[k], v) for k, v in errors.items()}
    return out
