"""A trained motion model (models/motion: `physpose train motion`) at run time, in onnxruntime: K futures of one
person's body from the last 0.5 s of its joint positions.

* The past: the 15 bodies' world positions (H = 15 frames at 30 Hz, physpose.humanoid.model.BODY_NAMES order)
  and the root's heading at the last frame; normalised as in training (physpose.forecasting.windows: the 14
  joints relative to the pelvis, turned so the last frame faces +x).
* The samplers (thesis ch. 8, 9): `cvae` K codes drawn from the prior; `dlow` one eps drawn, mapped by the
  K learned mappings (DLow); `dsf` the N codes of the DSF network, K of them picked by greedy DPP MAP
  (Alg. 5, physpose.forecasting.dpp.select). Each code is decoded into a 2 s future (T = 60 frames).
* Back to the world: each sample's root-relative joints are turned back by the heading and placed on a
  root path. The model forecasts the body about its pelvis (the thesis's root-relative setting); the
  pelvis path itself is the past's constant velocity over its last `velocity_frames` frames (horizontal,
  height kept): the samples differ in their bodies, not in where they go.
* Weights: 1 / K each (every sampler gives K equally likely samples).

Randomness (the prior draws, DLow's eps) comes from an injected numpy Generator: seeded, the same past gives
the same forecast.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from physpose.forecasting.card import MotionCard, default_model_dir, read_card
from physpose.forecasting.dpp import select
from physpose.forecasting.metrics import ForecastError
from physpose.forecasting.windows import normalise_window
from physpose.humanoid.model import BODY_NAMES
from physpose.policies.onnx import OnnxNet, PolicyError
from physpose.resources import package_path

__all__ = ["SAMPLERS", "Forecast", "MotionForecaster", "default_model_dir"]

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]
SAMPLERS = ("cvae", "dlow", "dsf")


@dataclass(frozen=True)
class Forecast:
    """K futures (K, T, 15, 3) of the 15 bodies in the world frame of the past, dt apart after its last frame."""

    positions: F64
    weights: F64
    dt: float
    sampler: str


class MotionForecaster:
    """K futures of a body from its past, with one of the card's samplers (`sampler`), K = `k` (default:
    the card's K; DLow only has its trained K, DSF at most its N)."""

    def __init__(
        self,
        folder: str | Path | None = None,
        sampler: str = "dlow",
        k: int | None = None,
        threads: int = 1,
        velocity_frames: int = 5,
    ) -> None:
        if sampler not in SAMPLERS:
            raise ForecastError(f"unknown sampler {sampler!r} (one of {', '.join(SAMPLERS)})")
        self.folder = package_path(folder) if folder else default_model_dir()
        self.card: MotionCard = read_card(self.folder)
        c = self.card
        self.k = c.k if k is None else int(k)
        if self.k < 1:
            raise ForecastError(f"k must be at least 1, got {self.k}")
        if sampler == "dlow" and self.k != c.k:
            raise ForecastError(f"{self.folder}: DLow was trained for K = {c.k} samples, not {self.k}")
        if sampler == "dsf" and self.k > c.dsf_n:
            raise ForecastError(f"{self.folder}: DSF picks at most its N = {c.dsf_n} samples, not {self.k}")
        if list(c.joints) != list(BODY_NAMES[1:]):
            raise ForecastError(f"{self.folder}: the card's joints {c.joints} are not the humanoid's")
        self.sampler = sampler
        self.velocity_frames = max(1, min(int(velocity_frames), c.past_frames - 1))
        try:
            self.nets = {n: OnnxNet(self.folder / f, c.sha256.get(n), threads) for n, f in c.files.items()}
        except PolicyError as err:
            raise ForecastError(f"motion model {self.folder}: {err}") from err
        needed = {"past_encoder", "decoder"} | ({sampler} if sampler != "cvae" else set())
        missing = needed - set(self.nets)
        if missing:
            raise ForecastError(f"{self.folder}: the card lists no {', '.join(sorted(missing))} network")

    @property
    def past_frames(self) -> int:
        return self.card.past_frames

    @property
    def dt(self) -> float:
        return 1.0 / self.card.fps

    def sample_normalised(self, pasts: F32, rng: np.random.Generator) -> F32:
        """K futures (n, K, T, V) of n normalised pasts (n, H, V), in the model's own frame: the sampler's codes
        (cvae: prior draws; dlow: one eps per past, mapped; dsf: all N, then K by greedy MAP) decoded."""
        c, k, n = self.card, self.k, len(pasts)
        context = self.nets["past_encoder"].run(past=pasts)["context"]
        if self.sampler == "cvae":
            z = rng.standard_normal((n, k, c.nz)).astype(np.float32)
        elif self.sampler == "dlow":
            z = self.nets["dlow"].run(past=pasts, eps=rng.standard_normal((n, c.nz)).astype(np.float32))["z"]
        else:
            z = self.nets["dsf"].run(past=pasts)["z"]
        m = z.shape[1]
        x = self.nets["decoder"].run(
            context=np.repeat(context, m, 0), last=np.repeat(pasts[:, -1], m, 0), z=z.reshape(n * m, c.nz)
        )["future"]
        x = x.reshape(n, m, c.future_frames, c.pose_dim)
        if self.sampler == "dsf":
            d = c.dsf
            x = np.stack([x[j][select(x[j], z[j], k, d["scale"], d["radius"], d["omega"])] for j in range(n)])
        return x

    def forecast_normalised(self, past: F32, rng: np.random.Generator) -> F32:
        """K futures (K, T, V) of one normalised past (H, V), in the model's own frame."""
        out: F32 = self.sample_normalised(past[None], rng)[0]
        return out

    def forecast(self, positions: F64, heading: float, rng: np.random.Generator) -> Forecast:
        """K futures of the bodies whose last `past_frames` world positions (H, 15, 3) are `positions`, the
        root's heading (rad, about z) at the last of them `heading`."""
        c = self.card
        pos = np.asarray(positions, dtype=np.float64)
        if pos.shape != (c.past_frames, len(BODY_NAMES), 3):
            raise ForecastError(f"a past of shape {(c.past_frames, len(BODY_NAMES), 3)} is needed, got {pos.shape}")
        if not (np.all(np.isfinite(pos)) and math.isfinite(heading)):
            raise ForecastError("the past contains NaN or infinite positions or heading")
        past, _ = normalise_window(pos, heading, c.past_frames)
        x = self.forecast_normalised(past, rng).astype(np.float64)  # (K, T, V)
        k, t = x.shape[0], x.shape[1]
        cs, sn = math.cos(heading), math.sin(heading)
        back = np.array([[cs, sn, 0.0], [-sn, cs, 0.0], [0.0, 0.0, 1.0]])  # v @ back = R_z(heading) v
        rel = x.reshape(k, t, len(BODY_NAMES) - 1, 3) @ back
        n = self.velocity_frames
        velocity = (pos[-1, 0] - pos[-1 - n, 0]) / (n * self.dt)
        velocity[2] = 0.0
        steps = (np.arange(1, t + 1) * self.dt)[:, None]
        root = pos[-1, 0][None] + steps * velocity[None]  # (T, 3)
        out = np.empty((k, t, len(BODY_NAMES), 3))
        out[:, :, 0] = root[None]
        out[:, :, 1:] = root[None, :, None] + rel
        return Forecast(out, np.full(k, 1.0 / k), self.dt, self.sampler)
