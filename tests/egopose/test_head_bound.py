"""The true-head upper bound (physpose.egopose.head_bound): the body regressed from the head's true trajectory,
better than holding the mean pose; and its plumbing in `physpose eval ego` (fitted once, cached in --work)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from physpose.egopose.head_bound import fit_head_bound, head_features, head_trajectory
from physpose.evaluation import ego
from physpose.humanoid import metrics as M
from physpose.humanoid import quat
from physpose.humanoid.dataset import MotionDataset
from physpose.humanoid.kinematics import body_positions
from physpose.humanoid.model import Humanoid
from physpose.humanoid.retarget import loop
from physpose.resources import data_dir


@pytest.fixture(scope="module")
def motions() -> tuple[list[np.ndarray], list[np.ndarray]]:
    h = Humanoid()
    ds = MotionDataset(data_dir())
    walk = loop(ds.motion("deepmimic/humanoid3d_walk", h), h, 16).qpos
    turn = ds.motion("walker/turn_left0", h).qpos
    return [walk[:300], turn], [walk[300:450]]


def _mpjpe(h: Humanoid, q: np.ndarray, truth: np.ndarray) -> float:
    return M.mpjpe(
        M.heading_centred(body_positions(h, q), q[:, 3:7]), M.heading_centred(body_positions(h, truth), truth[:, 3:7])
    )


def test_the_head_tells_more_than_the_mean_pose(motions: tuple[list[np.ndarray], list[np.ndarray]]) -> None:
    h = Humanoid()
    train, val = motions
    bound, choice = fit_head_bound(h, train, val, features=400, ridges=(1e-5, 1e-3), bandwidths=(2.0,))
    assert set(choice) == {"ridge", "bandwidth", "val_joint_error_rad"} and choice["val_joint_error_rad"] < 0.2
    q = bound.predict(val[0])
    assert q.shape == val[0].shape and np.isfinite(q).all()
    np.testing.assert_allclose(np.linalg.norm(q[:, 3:7], axis=1), 1.0)
    mean = np.concatenate(train).mean(axis=0)
    held = np.repeat(mean[None], len(val[0]), axis=0)
    held[:, 3:7] = [quat.mul(quat.yaw_quat(float(quat.yaw(r))), [1.0, 0.0, 0.0, 0.0]) for r in val[0][:, 3:7]]
    assert _mpjpe(h, q, val[0]) < 0.7 * _mpjpe(h, held, val[0])
    # causal: a frame's features do not change with what comes after it
    pos, rot = head_trajectory(h, val[0])
    np.testing.assert_array_equal(head_features(pos[:50], rot[:50]), head_features(pos, rot)[:50])


def test_eval_ego_fits_the_bound_once_and_caches_its_data(
    motions: tuple[list[np.ndarray], list[np.ndarray]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls: list[str] = []

    def small(split: str, data: str | None) -> list[np.ndarray]:
        calls.append(split)
        return motions[0] if split == "train" else motions[1]

    monkeypatch.setattr(ego, "_head_bound_motions", small)
    o = ego.EvalOptions(progress=lambda _t: None)
    bound = ego._head_bound(o, tmp_path)
    assert calls == ["train", "val"] and (tmp_path / "head_bound_data.npz").is_file()
    again = ego._head_bound(o, tmp_path)  # from the cache: nothing simulated again, the same fit
    assert calls == ["train", "val"]
    np.testing.assert_allclose(again.weights, bound.weights)
    truth = motions[1][0]
    n = len(truth)
    gt = ego._Run(
        np.arange(n, dtype=np.int64) * 33_333_333,
        truth,
        np.zeros((n, 34)),
        body_positions(Humanoid(), truth),
        np.zeros((n, 6)),
        np.zeros(n, bool),
        np.zeros(n, bool),
    )
    row = ego._metrics(ego._from_head(gt, bound), gt, physics=False)
    assert row["frames"] == n and 0 < row["MPJPE"] < 100 and "force_mean" not in row
