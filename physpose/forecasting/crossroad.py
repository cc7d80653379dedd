"""The synthetic crossroad trajectories of thesis §8.5.1.

"We design a virtual 2D traffic scene where a vehicle comes to a crossroad and can choose three different
future routes: forward, left, and right." Balanced data picks the three routes with equal probability;
imbalanced data picks forward, left and right with probabilities 0.8, 0.1, 0.1. "We synthesize trajectory
data by simulating the vehicle's behavior and adding Gaussian noise to vehicle velocities. Each data
example contains future trajectories of 3 steps and past trajectories of 2 steps. We also add an obstacle
map around the current position to the context." About 1100 training and 1000 test examples.

The thesis gives no geometry, speed, noise level or map format; the choices here (all in
:class:`CrossroadConfig`) are:

* Two roads of half-width ``road_half_width`` cross at the origin, one along y and one along x; the four
  corner blocks (``|x| > w`` and ``|y| > w``) are the obstacles.
* The vehicle drives north (+y) at ``speed`` per step. Its current position (the last past frame) is
  scattered around the crossroad centre with ``position_noise``; the past frame before it is one noisy
  step back.
* Future heading per step: forward keeps 0 rad; left turns by +pi/6, +pi/3, +pi/2; right by the negatives.
  Each future step moves ``speed`` along that heading plus Gaussian velocity noise ``velocity_noise``.
* The map is an (M, M) occupancy grid (1 = obstacle) of ``map_size`` cells of side ``map_resolution``,
  centred on the current position, row 0 at the largest y (north up), column 0 at the smallest x.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numpy as np
import numpy.typing as npt

from physpose.forecasting.metrics import ForecastError

__all__ = [
    "MODE_PROBABILITIES",
    "CrossroadConfig",
    "CrossroadData",
    "CrossroadSplits",
    "Mode",
    "Setting",
    "crossroad_splits",
    "make_crossroad",
    "obstacle_map",
]

Setting = Literal["balanced", "imbalanced"]


class Mode(IntEnum):
    """The route the vehicle takes at the crossroad (the value is the label in :attr:`CrossroadData.modes`)."""

    FORWARD = 0
    LEFT = 1
    RIGHT = 2


# Probabilities of (forward, left, right), §8.5.1.
MODE_PROBABILITIES: dict[str, tuple[float, float, float]] = {
    "balanced": (1 / 3, 1 / 3, 1 / 3),
    "imbalanced": (0.8, 0.1, 0.1),
}

PAST_STEPS = 2
FUTURE_STEPS = 3

# Heading change (rad, counter-clockwise) of each future step per mode.
_TURNS: dict[Mode, tuple[float, float, float]] = {
    Mode.FORWARD: (0.0, 0.0, 0.0),
    Mode.LEFT: (np.pi / 6, np.pi / 3, np.pi / 2),
    Mode.RIGHT: (-np.pi / 6, -np.pi / 3, -np.pi / 2),
}


@dataclass(frozen=True)
class CrossroadConfig:
    """Scene and noise parameters (units: map units per step)."""

    speed: float = 1.0
    velocity_noise: float = 0.05
    position_noise: float = 0.1
    road_half_width: float = 2.0
    map_size: int = 16
    map_resolution: float = 0.5

    def __post_init__(self) -> None:
        for name in ("speed", "road_half_width", "map_resolution"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ForecastError(f"CrossroadConfig.{name} must be a finite number > 0, got {value!r}")
        for name in ("velocity_noise", "position_noise"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ForecastError(f"CrossroadConfig.{name} must be a finite number >= 0, got {value!r}")
        if self.map_size < 1:
            raise ForecastError(f"CrossroadConfig.map_size must be >= 1, got {self.map_size!r}")


@dataclass(frozen=True)
class CrossroadData:
    """N crossroad examples: positions in scene coordinates."""

    pasts: npt.NDArray[np.float64]  # (N, 2, 2): positions at t = -1, 0 (the last is the current position)
    futures: npt.NDArray[np.float64]  # (N, 3, 2): positions at t = 1, 2, 3
    maps: npt.NDArray[np.uint8]  # (N, M, M): obstacle occupancy around the current position
    modes: npt.NDArray[np.int64]  # (N,): Mode values

    def __len__(self) -> int:
        return int(self.pasts.shape[0])


@dataclass(frozen=True)
class CrossroadSplits:
    train: CrossroadData
    test: CrossroadData


def obstacle_map(center: npt.ArrayLike, config: CrossroadConfig | None = None) -> npt.NDArray[np.uint8]:
    """The (M, M) obstacle grid centred on ``center`` (2,): 1 where a cell's centre lies in a corner block."""
    config = CrossroadConfig() if config is None else config
    c = np.asarray(center, dtype=np.float64)
    if c.shape != (2,):
        raise ForecastError(f"center must have shape (2,), got {c.shape}")
    m, res, w = config.map_size, config.map_resolution, config.road_half_width
    offsets = (np.arange(m) - (m - 1) / 2.0) * res
    xs = c[0] + offsets  # columns, west to east
    ys = c[1] - offsets  # rows, north to south
    blocked = (np.abs(ys)[:, None] > w) & (np.abs(xs)[None, :] > w)
    grid: npt.NDArray[np.uint8] = blocked.astype(np.uint8)
    return grid


def make_crossroad(
    rng: np.random.Generator,
    n: int,
    setting: Setting = "balanced",
    config: CrossroadConfig | None = None,
) -> CrossroadData:
    """``n`` examples drawn with ``rng``; the route of each is drawn with the probabilities of ``setting``."""
    config = CrossroadConfig() if config is None else config
    if not isinstance(rng, np.random.Generator):
        raise ForecastError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if setting not in MODE_PROBABILITIES:
        raise ForecastError(f"setting must be one of {sorted(MODE_PROBABILITIES)}, got {setting!r}")
    if n < 1:
        raise ForecastError(f"n must be >= 1, got {n!r}")
    modes = rng.choice(len(Mode), size=n, p=MODE_PROBABILITIES[setting]).astype(np.int64)
    current = rng.normal(0.0, config.position_noise, size=(n, 2))
    past_velocity = np.array([0.0, config.speed]) + rng.normal(0.0, config.velocity_noise, size=(n, 2))
    pasts = np.stack([current - past_velocity, current], axis=1)

    headings = np.pi / 2 + np.array([_TURNS[Mode(int(m))] for m in modes])  # (n, 3), north = pi/2
    velocity = config.speed * np.stack([np.cos(headings), np.sin(headings)], axis=-1)
    velocity += rng.normal(0.0, config.velocity_noise, size=velocity.shape)
    futures = current[:, None, :] + np.cumsum(velocity, axis=1)

    maps = np.stack([obstacle_map(c, config) for c in current])
    return CrossroadData(pasts=pasts, futures=futures, maps=maps, modes=modes)


def crossroad_splits(
    rng: np.random.Generator,
    setting: Setting = "balanced",
    *,
    n_train: int = 1100,
    n_test: int = 1000,
    config: CrossroadConfig | None = None,
) -> CrossroadSplits:
    """Training and test sets of the sizes §8.5.1 gives (about 1100 and 1000), both drawn from ``rng``."""
    train = make_crossroad(rng, n_train, setting, config)
    test = make_crossroad(rng, n_test, setting, config)
    return CrossroadSplits(train=train, test=test)
