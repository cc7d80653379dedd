"""How much of the body a head camera can tell at all: the body regressed from the *true* head trajectory.

Issue 25's upper bound for EgoPose. A head camera sees the world move; the most it could recover is the
head's own 6-DoF trajectory. This regressor is given that trajectory exactly (no video, no flow, no error)
over a causal window and regresses the body's pose from it; an estimate from the video can only do as well
if it reads the head's motion perfectly, so its error is a floor for any head-camera method of this kind.

- Input, per frame t (`head_features`): over the last `window` frames (every `stride`-th), the head's
  position relative to its current position and its orientation (the rotation matrix's first two columns),
  both in the current head's heading frame; plus the head's height. Before the first frame the first is
  repeated (a causal window, as a live estimator would have).
- Output: the root's height, the root's orientation in the head's heading frame (a quaternion, normalised
  after the regression) and the 28 joint angles; the root is put under the head's x, y.
- Model: ridge regression on random Fourier features (`features` cosines of random projections of the
  z-scored input, bandwidth `bandwidth`; numpy only, seeded), fitted in closed form. Trained on the training
  split's motions as the data generator's ground truth moves (physpose.sim.generate's physics pass), its
  ridge and bandwidth chosen on the val split's (`fit_head_bound`); deterministic, fitted when needed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid import quat
from physpose.humanoid.model import Humanoid

__all__ = ["HeadBound", "fit_head_bound", "head_features", "head_trajectory"]

Array = NDArray[np.float64]


def head_trajectory(humanoid: Humanoid, qpos: Array) -> tuple[Array, Array]:
    """The head body's world position (T, 3) and orientation (T, 4, w-x-y-z) along rows of qpos."""
    m = humanoid.model
    d = mujoco.MjData(m)
    head = m.body("head").id
    pos, rot = np.empty((len(qpos), 3)), np.empty((len(qpos), 4))
    for k, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        pos[k], rot[k] = d.xpos[head], d.xquat[head]
    return pos, rot


def head_features(pos: Array, rot: Array, window: int = 30, stride: int = 3) -> Array:
    """(T, F) causal-window features of a head trajectory (see the module's doc)."""
    n = len(pos)
    mats = quat.mats(rot)  # (T, 3, 3)
    to_heading = np.swapaxes(quat.heading_rotations(rot), -1, -2)  # world -> each head's heading frame
    lags = np.arange(0, window, stride)
    out = np.empty((n, len(lags) * 9 + 1))
    for t in range(n):
        frame = to_heading[t]
        past = np.maximum(t - lags, 0)
        rel = (pos[past] - pos[t]) @ frame.T
        cols = np.einsum("ij,kjl->kil", frame, mats[past])[:, :, :2].reshape(len(lags), 6)
        out[t, :-1] = np.concatenate([rel, cols], axis=1).ravel()
        out[t, -1] = pos[t, 2]
    return out


def _yaw_quats(angles: Array) -> Array:
    """(T, 4) quaternions of rotations by `angles` about world z."""
    half = 0.5 * np.asarray(angles, dtype=np.float64)
    return np.stack([np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)], axis=-1)


def _targets(humanoid: Humanoid, qpos: Array, rot: Array) -> Array:
    """Root height, the root's orientation in the head's heading frame, the joint angles."""
    rel = quat.mul_rows(_yaw_quats(-quat.yaw(rot)), qpos[:, 3:7])
    rel *= np.sign(rel[:, :1] + 1e-12)  # one hemisphere (w >= 0): q and -q are one rotation
    return np.concatenate([qpos[:, 2:3], rel, qpos[:, humanoid.actuator_qpos]], axis=1)


@dataclass
class HeadBound:
    """A fitted head -> body regressor (`fit_head_bound`)."""

    humanoid: Humanoid
    mean: Array
    scale: Array
    projection: Array
    phase: Array
    weights: Array
    window: int = 30
    stride: int = 3

    def _phi(self, x: Array) -> Array:
        z = (x - self.mean) / self.scale
        out: Array = np.cos(z @ self.projection + self.phase) * np.sqrt(2.0 / self.projection.shape[1])
        return out

    def predict(self, qpos_true: Array) -> Array:
        """The body's qpos per frame, regressed from the head trajectory of `qpos_true` alone."""
        h = self.humanoid
        pos, rot = head_trajectory(h, qpos_true)
        y = np.concatenate([self._phi(head_features(pos, rot, self.window, self.stride)), np.ones((len(pos), 1))], 1)
        y = y @ self.weights
        q = np.zeros((len(pos), h.nq))
        q[:, :2] = pos[:, :2]
        q[:, 2] = y[:, 0]
        root = y[:, 1:5] / np.maximum(np.linalg.norm(y[:, 1:5], axis=1, keepdims=True), 1e-9)
        q[:, 3:7] = quat.mul_rows(_yaw_quats(quat.yaw(rot)), root)
        q[:, h.actuator_qpos] = y[:, 5:]
        return q


def _design(bound: HeadBound, xs: Sequence[Array]) -> Array:
    x = np.concatenate(xs)
    return np.concatenate([bound._phi(x), np.ones((len(x), 1))], axis=1)


def fit_head_bound(
    humanoid: Humanoid,
    train: Sequence[Array],
    val: Sequence[Array],
    *,
    window: int = 30,
    stride: int = 3,
    features: int = 2000,
    ridges: Sequence[float] = (1e-7, 1e-6, 1e-5, 1e-4, 1e-3),
    bandwidths: Sequence[float] = (1.0, 2.0, 4.0),
    seed: int = 0,
) -> tuple[HeadBound, dict[str, float]]:
    """Fits the regressor on the `train` qpos sequences, its ridge and bandwidth chosen by the mean joint
    angle error on `val` (window, stride and features tried on val too: 20/2/1500, 30/3/1500, 45/3/2000,
    30/2/3000 frames/frames/features gave 79-80, 35-43, 45-55 mm on the three val sequences; 30/3 chosen).
    Returns it and its val choice."""
    prep = []
    for seqs in (train, val):
        xs, ys = [], []
        for q in seqs:
            pos, rot = head_trajectory(humanoid, q)
            xs.append(head_features(pos, rot, window, stride))
            ys.append(_targets(humanoid, q, rot))
        prep.append((xs, ys))
    (xt, yt), (xv, yv) = prep
    x_all = np.concatenate(xt)
    mean, scale = x_all.mean(axis=0), x_all.std(axis=0) + 1e-6
    rng = np.random.default_rng(seed)
    base = rng.standard_normal((x_all.shape[1], features))
    phase = rng.uniform(0.0, 2 * np.pi, features)
    y_train, y_val = np.concatenate(yt), np.concatenate(yv)
    best: tuple[float, HeadBound, dict[str, float]] | None = None
    for bw in bandwidths:
        projection = base / (bw * np.sqrt(x_all.shape[1]))
        bound = HeadBound(humanoid, mean, scale, projection, phase, np.zeros(0), window, stride)
        a = _design(bound, xt)
        gram, rhs = a.T @ a, a.T @ y_train
        av = _design(bound, xv)
        for lam in ridges:
            w = np.asarray(np.linalg.solve(gram + lam * len(a) * np.eye(len(gram)), rhs), dtype=np.float64)
            err = float(np.abs((av @ w)[:, 5:] - y_val[:, 5:]).mean())
            if best is None or err < best[0]:
                best = (err, replace(bound, weights=w), {"ridge": lam, "bandwidth": bw})
    assert best is not None
    err, chosen, choice = best
    return chosen, {**choice, "val_joint_error_rad": err}
