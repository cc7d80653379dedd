"""Multi-person tracking on the ground plane: constant-velocity Kalman filters, ByteTrack-style matching.

Detections are feet positions in metres (already projected onto the floor) with a score and, when
known, their floor covariance (`ground_covariances`: a pixel's noise seen on the floor, which grows
with the distance from the camera, most along the viewing direction). Association, each stage a
Hungarian assignment (scipy.optimize.linear_sum_assignment) gated on the Mahalanobis distance of
the detection to the track's prediction (innovation covariance = the track's position covariance +
the detection's), with the negative log-likelihood as the cost:

1. high-score detections to the confirmed tracks;
2. low-score detections to the confirmed tracks still unmatched (a person briefly detected with low
   confidence keeps their id);
3. the high-score detections left to the tentative tracks, then the low-score ones left to the
   tentative tracks still unmatched;
4. the high-score detections still left start tentative tracks, confirmed (published) after
   `min_hits` detections; a tentative track missed once is dropped, a confirmed one after `max_missed_s`.

`TrackerConfig.legacy()` is the first version's behaviour (Euclidean 1 m gate, one stage for
tentative and confirmed tracks together, fixed 0.15 m noise), kept to measure against
(benchmarks/tracking.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment

from physpose.calibration import CameraCalibration
from physpose.calibration.ground import GroundPlane, pixel_to_ground
from physpose.trajectories.errors import TrajectoryError

__all__ = ["GATINGS", "GroundTracker", "Track", "TrackerConfig", "ground_covariances"]

Array = npt.NDArray[np.float64]
GATINGS = ("mahalanobis", "euclidean")
_FAR = 1e6  # cost of a gated-out pair


@dataclass
class TrackerConfig:
    high_score: float = 0.5  # first-stage detections
    low_score: float = 0.1  # below this a detection is ignored
    gate_m: float = 1.5  # largest distance between a prediction and its detection (either gating)
    max_missed_s: float = 1.0  # a confirmed track not seen for this long is deleted
    min_hits: int = 2  # detections before a track is confirmed (published)
    accel_noise: float = 2.0  # m/s² process noise of the constant-velocity model
    meas_noise_m: float = 0.05  # floor noise of every detection (added to its own covariance)
    gating: str = "mahalanobis"  # or "euclidean" (distance only, the first version)
    gate_chi2: float = 9.21  # Mahalanobis gate: 99 % of a 2-D Gaussian
    pixel_noise_px: float = 2.0  # feet pixel noise the node turns into floor covariances
    confirmed_first: bool = True  # confirmed tracks are matched before tentative ones (stage 3)

    def __post_init__(self) -> None:
        if self.gating not in GATINGS:
            raise TrajectoryError(f"gating must be one of {', '.join(GATINGS)}, not {self.gating!r}")
        if self.min_hits < 1 or self.gate_m <= 0 or self.gate_chi2 <= 0 or self.meas_noise_m <= 0:
            raise TrajectoryError("min_hits, gate_m, gate_chi2 and meas_noise_m must be positive")

    @classmethod
    def legacy(cls) -> TrackerConfig:
        """The first version's settings: Euclidean gate 1 m, fixed noise, one matching stage for all tracks."""
        return cls(
            gate_m=1.0, min_hits=2, accel_noise=2.0, meas_noise_m=0.15, gating="euclidean", confirmed_first=False
        )


@dataclass
class Track:
    id: int
    x: Array  # state (x, y, vx, vy)
    p: Array  # 4x4 covariance
    stamp_ns: int
    hits: int = 1
    missed: int = 0
    last_seen_ns: int = 0
    confirmed: bool = False
    history: list[tuple[int, float, float]] = field(default_factory=list)

    @property
    def position(self) -> Array:
        return self.x[:2].copy()


def ground_covariances(
    ground: GroundPlane, calibration: CameraCalibration, pixels: npt.ArrayLike, sigma_px: float
) -> Array:
    """(M, 2, 2) floor covariances (m²) of feet seen at `pixels` (M, 2) with isotropic pixel noise `sigma_px`.

    J Jᵀ σ², J the Jacobian of pixel → floor (central differences of one pixel); nan where a pixel
    does not see the floor.
    """
    px = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    steps = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    pts = pixel_to_ground(ground, calibration, (px[:, None] + steps[None]).reshape(-1, 2))[:, :2].reshape(-1, 4, 2)
    jac = np.stack([(pts[:, 0] - pts[:, 1]) / 2, (pts[:, 2] - pts[:, 3]) / 2], axis=-1)  # (M, 2, 2): d floor / d px
    out: Array = jac @ jac.transpose(0, 2, 1) * sigma_px**2
    return out


class GroundTracker:
    """Tracks with stable ids from per-frame detections; `update` returns the confirmed tracks."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.tracks: list[Track] = []
        self._next_id = 1

    def _predict(self, t: Track, stamp_ns: int) -> None:
        dt = max((stamp_ns - t.stamp_ns) * 1e-9, 0.0)
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        a, b, c = dt**4 / 4, dt**3 / 2, dt**2
        q = self.config.accel_noise**2 * np.array([[a, 0, b, 0], [0, a, 0, b], [b, 0, c, 0], [0, b, 0, c]])
        t.x = f @ t.x
        t.p = f @ t.p @ f.T + q
        t.stamp_ns = stamp_ns

    def _correct(self, t: Track, z: Array, r: Array, stamp_ns: int) -> None:
        h = np.eye(2, 4)
        s = h @ t.p @ h.T + r
        k = t.p @ h.T @ np.linalg.inv(s)
        t.x = t.x + k @ (z - h @ t.x)
        t.p = (np.eye(4) - k @ h) @ t.p
        t.hits += 1
        t.missed = 0
        t.last_seen_ns = stamp_ns
        t.confirmed = t.confirmed or t.hits >= self.config.min_hits

    def _cost(self, tracks: list[int], pos: Array, cov: Array) -> tuple[Array, Array]:
        """(tracks × detections) assignment cost and whether each pair is inside the gate."""
        c = self.config
        pred = np.array([self.tracks[i].x[:2] for i in tracks])
        diff = pos[None] - pred[:, None]  # (T, D, 2)
        dist = np.linalg.norm(diff, axis=-1)
        if c.gating == "euclidean":
            return dist, dist <= c.gate_m
        s = np.array([self.tracks[i].p[:2, :2] for i in tracks])[:, None] + cov[None]  # (T, D, 2, 2)
        inv = np.linalg.inv(s)
        d2 = np.einsum("tdi,tdij,tdj->td", diff, inv, diff)
        cost = d2 + np.log(np.linalg.det(s))  # negative log-likelihood (up to a constant)
        return cost, (d2 <= c.gate_chi2) & (dist <= c.gate_m)

    def _match(
        self, tracks: list[int], dets: list[int], pos: Array, cov: Array
    ) -> tuple[list[tuple[int, int]], list[int], list[int]]:
        """Pairs (track index, detection index), unmatched tracks, unmatched detections."""
        if not tracks or not dets:
            return [], tracks, dets
        cost, ok = self._cost(tracks, pos[dets], cov[dets])
        rows, cols = linear_sum_assignment(np.where(ok, cost, _FAR))
        pairs = [(tracks[r], dets[c]) for r, c in zip(rows, cols, strict=True) if ok[r, c]]
        used_t, used_d = {p[0] for p in pairs}, {p[1] for p in pairs}
        return pairs, [t for t in tracks if t not in used_t], [d for d in dets if d not in used_d]

    def update(
        self,
        stamp_ns: int,
        positions: npt.ArrayLike,
        scores: npt.ArrayLike,
        covariances: npt.ArrayLike | None = None,
    ) -> list[Track]:
        """One frame of detections (M, 2) metres with scores (M,) and optionally floor covariances (M, 2, 2).

        Detections with a nan position (or covariance) or a score below low_score are skipped.
        """
        c = self.config
        pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        sc = np.asarray(scores, dtype=np.float64).reshape(-1)
        floor = np.eye(2) * c.meas_noise_m**2
        if covariances is None or c.gating == "euclidean":
            cov = np.broadcast_to(floor, (len(pos), 2, 2)).copy()
        else:
            cov = np.asarray(covariances, dtype=np.float64).reshape(-1, 2, 2) + floor
        ok = np.isfinite(pos).all(axis=1) & np.isfinite(cov).all(axis=(1, 2)) & (sc >= c.low_score)
        pos, sc, cov = pos[ok], sc[ok], cov[ok]
        for t in self.tracks:
            self._predict(t, stamp_ns)
        high = np.flatnonzero(sc >= c.high_score).tolist()
        low = np.flatnonzero(sc < c.high_score).tolist()
        everyone = list(range(len(self.tracks)))
        first = [i for i in everyone if self.tracks[i].confirmed] if c.confirmed_first else everyone
        pairs, left, new_high = self._match(first, high, pos, cov)
        pairs_low, left, low = self._match(left, low, pos, cov)
        pairs += pairs_low
        if c.confirmed_first:
            tentative = [i for i in everyone if not self.tracks[i].confirmed]
            pairs_tent, tentative, new_high = self._match(tentative, new_high, pos, cov)
            pairs_tent_low, tentative, _ = self._match(tentative, low, pos, cov)
            pairs += pairs_tent + pairs_tent_low
            left += tentative
        for ti, di in pairs:
            self._correct(self.tracks[ti], pos[di], cov[di], stamp_ns)
        for ti in left:
            self.tracks[ti].missed += 1
        limit = int(c.max_missed_s * 1e9)
        self.tracks = [t for t in self.tracks if stamp_ns - t.last_seen_ns <= limit and (t.confirmed or t.missed == 0)]
        for di in new_high:
            x = np.array([*pos[di], 0.0, 0.0])
            p = np.zeros((4, 4))
            p[:2, :2] = cov[di]
            p[2:, 2:] = np.eye(2)  # 1 m/s: a walker's speed, direction unknown
            self.tracks.append(Track(self._next_id, x, p, stamp_ns, last_seen_ns=stamp_ns, confirmed=c.min_hits <= 1))
            self._next_id += 1
        return [t for t in self.tracks if t.confirmed]
