"""The SimPoE policy's pieces: the refinement feature (the reprojection loss's gradient), pose updates,
running normalisers, the card's refusals, a quick training run whose ONNX networks equal the trained
ones, and the estimator driven by that policy (ablation switches, residual within the bound)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import Sequence

from physpose.humanoid.control import DEFAULT_BOUND
from physpose.humanoid.model import Humanoid
from physpose.policies import PolicyError
from physpose.simpoe import BodyEstimator, BodySettings
from physpose.simpoe.card import read_card
from physpose.simpoe.features import REFINE_FEATURES, apply_update, control_features, pose_update, refine_features
from physpose.simpoe.kinfit import KinematicFit
from physpose.simpoe.policy import SimpoePolicy


def _loss(fit: KinematicFit, points: np.ndarray, kp: np.ndarray) -> float:
    """The confidence-weighted Huber reprojection loss of 3D points, written out independently."""
    r, t, k = fit.ground.rotation, fit.ground.translation, fit.calibration.k  # type: ignore[union-attr]
    cam = (points - t) @ r
    uv = cam[:, :2] / cam[:, 2:3] @ k[:2, :2].T + k[:2, 2]
    d = np.linalg.norm(uv - kp[:, :2], axis=1)
    hub = fit.settings.huber_px
    return float(np.sum(kp[:, 2] * np.where(d <= hub, d**2, 2 * hub * d - hub**2)))


def test_reprojection_gradient_matches_finite_differences(seq: Sequence) -> None:
    h = Humanoid()
    fit = KinematicFit(h, seq.names, seq.calibration, seq.ground)
    kp = seq.keypoints[20].copy()
    kp[:, 2] = np.where(kp[:, 2] > 0, np.linspace(0.5, 1.0, len(kp)), 0.0)  # unequal confidences
    q = seq.qpos[20].copy()
    q[7:] += 0.15  # off the truth: inliers and Huber outliers both
    grad, x = fit.reprojection_gradient(q, kp)
    num = np.zeros_like(x)
    for i in range(len(x)):
        for j in range(3):
            step = np.zeros_like(x)
            step[i, j] = 1e-6
            num[i, j] = (_loss(fit, x + step, kp) - _loss(fit, x - step, kp)) / 2e-6
    assert np.abs(grad).max() > 1.0
    np.testing.assert_allclose(grad, num, atol=1e-4 * np.abs(num).max())
    # at the exact pose of exact keypoints the gradient vanishes
    g0, _ = fit.reprojection_gradient(seq.qpos[20], seq.keypoints[20])
    assert np.abs(g0).max() < 1e-3 * np.abs(grad).max()
    z = refine_features(fit, q, kp)
    assert z.shape == (REFINE_FEATURES,) and np.all(np.isfinite(z))


def test_pose_update_inverts_apply_update(seq: Sequence) -> None:
    h = Humanoid()
    fit = KinematicFit(h, seq.names, seq.calibration, seq.ground)
    a, b = seq.qpos[5], seq.qpos[40]
    dq = pose_update(h, a, b)
    back = apply_update(h, fit, a, dq)
    np.testing.assert_allclose(back[:3], b[:3], atol=1e-9)
    assert abs(abs(float(back[3:7] @ b[3:7])) - 1.0) < 1e-9
    np.testing.assert_allclose(back[7:], fit.limited(b)[7:], atol=1e-9)
    f = control_features(h, a, np.zeros(h.model.nv), b, np.zeros(h.model.nv))
    assert np.all(np.isfinite(f)) and f.shape == (67 + 67 + 28 + 6,)


def test_card_refusals(tmp_path: Path) -> None:
    with pytest.raises(PolicyError, match="no SimPoE model card"):
        read_card(tmp_path)
    (tmp_path / "simpoe.json").write_text("{}")
    with pytest.raises(PolicyError, match="not a valid SimPoE card"):
        read_card(tmp_path)


@pytest.fixture(scope="module")
def quick_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`physpose train simpoe --quick`: every stage on two short sequences (a pipeline check, not a model)."""
    pytest.importorskip("torch")
    from physpose.training import simpoe
    from physpose.training.simpoe_config import SimpoeArgs

    work = tmp_path_factory.mktemp("simpoe-train")
    return simpoe.main(SimpoeArgs(work=str(work / "w"), out=str(work / "model"), quick=True, jobs=2, threads=1))


def test_quick_training_exports_networks_equal_to_the_trained_ones(quick_model: Path, tmp_path: Path) -> None:
    card = json.loads((quick_model / "simpoe.json").read_text())
    assert set(card["files"]) == {"refine", "control", "value"}
    diffs = card["training"]["onnx_max_abs_diff"]
    assert set(diffs) == {"refine", "control", "value"} and max(diffs.values()) < 1e-4
    assert (quick_model / "simpoe_curves.png").stat().st_size > 1000
    stages = card["training"]["stages"]
    assert len(stages["refine"]["rounds"]) == card["refine"]["iterations"]
    assert stages["imitation"]["rounds"] and "kept_val" in stages["ppo"]
    assert stages["fail_safe"]["candidates"] and 0.0 <= card["fail_safe"]["kappa"] < 1.0
    for row in ("SimPoE", "w/o Refine", "w/o Meta-PD", "w/o ResAngle"):
        assert np.isfinite(card["metrics"]["val"][row]["mpjpe_mm"])
    # a tampered network is refused
    import shutil

    copy = Path(shutil.copytree(quick_model, tmp_path / "model"))
    (copy / "value.onnx").write_bytes((copy / "value.onnx").read_bytes() + b"\0")
    with pytest.raises(PolicyError, match="sha256"):
        SimpoePolicy(copy)


def _run(seq: Sequence, settings: BodySettings, policy: Any = None) -> list[Any]:
    est = BodyEstimator(seq.calibration, seq.ground, settings, policy=policy)
    return [est.step(t, {0: (kp, seq.names)})[0] for t, kp in zip(seq.stamps, seq.keypoints, strict=True)]


class _Recorder:
    """A policy whose correction is a fixed vector: what the estimator applies of it is observable."""

    def __init__(self, space: Any, x: np.ndarray) -> None:
        self.action, self.x, self.refined = space, x, 0

    def refine(self, fit: Any, qpos: np.ndarray, keypoints: np.ndarray, iterations: int | None = None) -> np.ndarray:
        self.refined += 1
        return qpos

    def correction(self, feature: np.ndarray) -> np.ndarray:
        return self.x.copy()

    def value(self, feature: np.ndarray) -> float:
        return 0.5


def test_estimator_applies_the_policy_and_its_ablations(seq: Sequence) -> None:
    from physpose.policies.action import ActionSpace

    h = Humanoid()
    space = ActionSpace(np.zeros(h.model.nu), np.full(h.model.nu, 0.05), DEFAULT_BOUND, h.weight, h.substeps)
    x = np.zeros(space.size)
    x[space.nu : space.nu + 3] = 1.0  # the full residual force bound, straight up
    pol = _Recorder(space, x)
    plain = _run(seq, BodySettings())
    pushed = _run(seq, BodySettings(), pol)
    assert pol.refined == len(seq.stamps)
    # the upward push shows in the residual, and the controller still bounds it
    f_plain = np.mean([np.linalg.norm(e.residual[:3]) for e in plain[2:]])
    f_pushed = np.mean([np.linalg.norm(e.residual[:3]) for e in pushed[2:]])
    assert f_pushed > f_plain
    assert max(np.linalg.norm(e.residual[:3]) for e in pushed) <= DEFAULT_BOUND.force_bw * h.weight * (1 + 1e-6)
    assert all(e.value == 0.5 for e in pushed[2:])  # the humanoid starts on the second fit, steps from the third
    # "w/o ResForce": the policy's residual is dropped (and the bound is zero)
    off = _run(seq, BodySettings(residual=False), _Recorder(space, x))
    assert max(np.linalg.norm(e.residual) for e in off) == 0.0
    # "w/o Refine": the refinement unit is not called
    pol2 = _Recorder(space, np.zeros(space.size))
    _run(seq, BodySettings(refine=False), pol2)
    assert pol2.refined == 0
    # "refinement + expert": the policy refines the fit and the expert alone follows it (no push, no value)
    pol3 = _Recorder(space, x)
    expert_only = _run(seq, BodySettings(policy_control=False), pol3)
    assert pol3.refined == len(seq.stamps)
    np.testing.assert_allclose([e.residual for e in expert_only], [e.residual for e in plain], atol=1e-9)
    assert all(np.isnan(e.value) for e in expert_only)


class _Falling(_Recorder):
    """A value that collapses after 30 steps: the value fail-safe (physpose.policies.failsafe) must fire."""

    card = type("Card", (), {"fail_safe_kappa": 0.6, "fail_safe_consecutive": 2})()

    def __init__(self, space: Any) -> None:
        super().__init__(space, np.zeros(space.size))
        self.calls = 0

    def value(self, feature: np.ndarray) -> float:
        self.calls += 1
        return 10.0 if self.calls <= 30 else 1.0


def test_value_fail_safe_resets_the_humanoid(seq: Sequence) -> None:
    from physpose.policies.action import ActionSpace

    h = Humanoid()
    space = ActionSpace(np.zeros(h.model.nu), np.full(h.model.nu, 0.05), DEFAULT_BOUND, h.weight, h.substeps)
    est = _run(seq, BodySettings(), _Falling(space))
    fired = [i for i, e in enumerate(est) if e.fail_safe]
    assert fired and fired[0] == 33  # 30 high values, then two low ones in a row (frames 0-1 have no step)
    assert est[-1].resets >= len(fired)
    off = _run(seq, BodySettings(fail_safe=False), _Falling(space))
    assert not any(e.fail_safe for e in off)


def test_estimator_with_the_trained_quick_model(seq: Sequence, quick_model: Path) -> None:
    h = Humanoid()
    for settings in (BodySettings(policy=str(quick_model)), BodySettings(policy=str(quick_model), meta_pd=False)):
        est = _run(seq, settings)
        assert all(np.all(np.isfinite(e.qpos)) for e in est)
        assert all(e.refined_qpos is not None for e in est)
        assert max(np.linalg.norm(e.residual[:3]) for e in est) <= DEFAULT_BOUND.force_bw * h.weight * (1 + 1e-6)
        assert np.isfinite(est[-1].value)
    with pytest.raises(PolicyError, match="no SimPoE model card"):
        BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=str(quick_model / "nope")))


def test_policy_takes_both_keypoint_layouts(seq: Sequence, quick_model: Path, turn_bag: Any) -> None:
    """BlazePose gives COCO-17 keypoints, the generator 18 sites: the refinement feature is per joint, so
    one policy takes both (trained on both); the estimator runs on COCO-17 keypoints of the same turn."""
    from physpose.keypoints.skeleton import COCO_17
    from physpose.simpoe.training_data import coco17_keypoints

    arrays = np.load(turn_bag.with_suffix(".npz"), allow_pickle=False)
    coco = coco17_keypoints(
        seq.qpos, arrays["cam0_extrinsics"], seq.calibration.k, seq.calibration.width, seq.calibration.height
    )
    assert coco.shape == (len(seq.qpos), 17, 3) and coco[..., 2].mean() > 0.9
    h = Humanoid()
    sites = KinematicFit(h, seq.names, seq.calibration, seq.ground)
    coco_fit = KinematicFit(h, list(COCO_17), seq.calibration, seq.ground)
    q = seq.qpos[10].copy()
    q[7:] += 0.1
    z_sites, z_coco = refine_features(sites, q, seq.keypoints[10]), refine_features(coco_fit, q, coco[10])
    assert z_sites.shape == z_coco.shape == (REFINE_FEATURES,)
    assert np.all(np.isfinite(z_coco)) and np.abs(z_coco[:45]).max() > 0
    est = BodyEstimator(seq.calibration, seq.ground, BodySettings(policy=str(quick_model)))
    out = [est.step(t, {0: (kp, list(COCO_17))})[0] for t, kp in zip(seq.stamps, coco, strict=True)]
    assert all(np.all(np.isfinite(e.qpos)) and e.refined_qpos is not None for e in out)
