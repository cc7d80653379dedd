"""Collision probability of a planned robot path against K weighted joint forecast samples."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["Decision", "closest_body_points", "collision_probabilities", "decide", "path_positions"]

Array = npt.NDArray[np.float64]
GO, SLOW, STOP = 0, 1, 2
NAMES = {GO: "go", SLOW: "slow", STOP: "stop"}


def path_positions(waypoints: npt.ArrayLike, speed: float, times: npt.ArrayLike) -> Array:
    """Robot positions (T, 2) at `times` seconds along a polyline driven at constant `speed`."""
    w = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    t = np.asarray(times, dtype=np.float64)
    if len(w) == 1 or speed <= 0:
        return np.repeat(w[:1], len(t), axis=0)
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s = np.clip(speed * t, 0.0, arc[-1])
    return np.column_stack([np.interp(s, arc, w[:, 0]), np.interp(s, arc, w[:, 1])])


def collision_probabilities(
    samples: npt.ArrayLike, weights: npt.ArrayLike, robot: npt.ArrayLike, radius: float, steps: int | None = None
) -> tuple[Array, Array]:
    """Per agent: P(within `radius` of the robot at some step) and the earliest such step (-1: never).

    samples (K, N, T, 2), weights (K,), robot (T, 2) at the same steps; only the first `steps` count.
    """
    s = np.asarray(samples, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    r = np.asarray(robot, dtype=np.float64)
    steps = s.shape[2] if steps is None else min(steps, s.shape[2])
    close = np.linalg.norm(s[:, :, :steps] - r[None, None, :steps], axis=-1) < radius  # (K, N, T)
    hit = close.any(axis=2)
    prob = (w[:, None] * hit).sum(axis=0) / max(float(w.sum()), 1e-12)
    first = np.where(close.any(axis=2), close.argmax(axis=2), steps)  # (K, N)
    earliest = first.min(axis=0) if s.shape[0] else np.zeros(s.shape[1], int)
    return prob, np.where(earliest < steps, earliest, -1).astype(np.float64)


def closest_body_points(positions: npt.ArrayLike, robot: npt.ArrayLike) -> Array:
    """A body forecast (K, T, B, 3) as one agent's samples (K, 1, T, 2): per step, the body point nearest the robot.

    The person is within the radius when any body point is (a reaching arm counts), so the nearest
    point on the floor plane stands for the body in `collision_probabilities`.
    """
    pos = np.asarray(positions, dtype=np.float64)[..., :2]  # (K, T, B, 2): the floor plane
    r = np.asarray(robot, dtype=np.float64)  # (T, 2)
    d = np.linalg.norm(pos - r[None, :, None], axis=-1)  # (K, T, B)
    nearest = np.take_along_axis(pos, d.argmin(axis=2)[..., None, None], axis=2)[:, :, 0]  # (K, T, 2)
    return nearest[:, None]


@dataclass(frozen=True)
class Decision:
    level: int
    reason: str

    @property
    def name(self) -> str:
        return NAMES[self.level]


def decide(ids: list[int], prob: Array, first_s: Array, p_stop: float, p_slow: float, stop_within_s: float) -> Decision:
    """Stop if someone is likely close soon, slow if someone may be close within the horizon, else go.

    first_s: per person, seconds until the first conflict in any sample (-1: none within the horizon).
    """
    if len(ids) == 0:
        return Decision(GO, "no people forecast")
    i = int(np.argmax(prob))
    when = float(first_s[i]) if first_s[i] >= 0 else float("inf")
    who = f"person {ids[i]}: p={prob[i]:.2f} within the safety radius"
    if prob[i] >= p_stop and when <= stop_within_s:
        return Decision(STOP, f"{who} in {when:.1f} s")
    if prob[i] >= p_slow:
        return Decision(SLOW, f"{who}" + (f" in {when:.1f} s" if np.isfinite(when) else ""))
    return Decision(GO, f"highest risk {who.replace(' within the safety radius', '')} (below {p_slow:.2f})")
