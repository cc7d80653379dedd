"""SimPoE's learned policy (thesis §5.3) at run time: the kinematic refinement unit and the control
generation unit, as ONNX networks with a card, and the features both read.

Refinement unit R (Eq. 5.11-5.13): n = `iterations` times, the feature z is the gradient of the
confidence-weighted reprojection loss with respect to the 3D joints (the 15 bodies' origins: each keypoint
point's gradient goes to the body it is fixed in, whatever the keypoint layout: the generator's 18 sites or
BlazePose's COCO-17) of the current kinematic pose, in the root's frame
(physpose.policies.kinfit.KinematicFit.reprojection_gradient, divided by the focal length), beside that
pose's own joint angles, gravity in the root frame and root height; the MLP U
maps it to a pose update (28 hinge angles, a root rotation vector in the root frame, a root translation in
the heading frame) applied as q <- q (+) dq, inside the joint ranges.

Control generation unit G (Eq. 5.9-5.10), in residual form over the inverse-dynamics expert: the expert
computes the action that drives the humanoid toward the refined pose (PD targets, residual wrench:
physpose.humanoid.expert.Expert.act_to), and G's output corrects it (physpose.policies.action
.ActionSpace.correct): the PD targets offset (u = u_expert(q~(n)) + du: the residual angles), the
residual wrench added (bounded again by the controller), and meta-PD scales of kp and kd per substep
(m = 15). Its feature (`control_features`): the simulated state and the refined target (heading-frame
state features of both), their joint-angle difference and the root's rotation and position from the
simulated root to the target's in the heading frame, normalised by running estimates of mean and
variance frozen at the end of training (stored in the card). A value network on the same feature
estimates the return (the fail-safe reads it).

Numpy only here, plus onnxruntime for the networks; training is physpose.training.simpoe.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from physpose.humanoid import quat
from physpose.humanoid.features import state_features, to_heading_frame
from physpose.humanoid.model import Humanoid
from physpose.policies.action import ActionSpace
from physpose.policies.kinfit import KinematicFit
from physpose.policies.onnx import OnnxNet, PolicyError
from physpose.resources import sha256_file, share_dir

__all__ = [
    "CARD_NAME",
    "CONTROL_FEATURES",
    "NETWORKS",
    "REFINE_FEATURES",
    "REFINE_OUTPUT",
    "Normalizer",
    "RunningNormalizer",
    "SimpoeCard",
    "SimpoePolicy",
    "apply_update",
    "control_features",
    "default_model_dir",
    "pose_update",
    "read_card",
    "refine_features",
    "write_card",
]

Array = NDArray[np.float64]

CARD_NAME = "simpoe.json"
NETWORKS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "refine": (("z",), ("dq",)),
    "control": (("feature",), ("action",)),
    "value": (("feature",), ("value",)),
}
JOINTS = 15  # the humanoid's bodies (HUMANOID_BODIES order)
REFINE_FEATURES = 3 * JOINTS + 28 + 3 + 1  # gradient per joint | hinges | gravity in root frame | root height
REFINE_OUTPUT = 28 + 3 + 3  # hinges | root rotation vector (root frame) | root translation (heading frame)
CONTROL_FEATURES = 67 + 67 + 28 + 3 + 3


def default_model_dir() -> Path:
    return share_dir() / "models" / "simpoe"


# ---- normalisers ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Normalizer:
    """z-score with clipping, from frozen running estimates."""

    mean: Array
    std: Array
    clip: float = 5.0

    def __call__(self, x: Array) -> Array:
        return np.clip((np.asarray(x, dtype=np.float64) - self.mean) / self.std, -self.clip, self.clip)

    def to_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.tolist(), "std": self.std.tolist(), "clip": self.clip}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> Normalizer:
        return Normalizer(np.asarray(d["mean"], dtype=np.float64), np.asarray(d["std"], dtype=np.float64),
                          float(d.get("clip", 5.0)))  # fmt: skip


class RunningNormalizer:
    """Running mean and variance (Chan's parallel update) of feature batches; `frozen()` for use."""

    def __init__(self, size: int) -> None:
        self.count = 0.0
        self.mean = np.zeros(size)
        self.m2 = np.zeros(size)

    def update(self, x: Array) -> None:
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.mean.size)
        n = float(len(x))
        if n == 0:
            return
        mean, m2 = x.mean(0), ((x - x.mean(0)) ** 2).sum(0)
        total = self.count + n
        delta = mean - self.mean
        self.mean = self.mean + delta * n / total
        self.m2 = self.m2 + m2 + delta**2 * self.count * n / total
        self.count = total

    def frozen(self, floor: float = 1e-3) -> Normalizer:
        std = np.sqrt(self.m2 / max(self.count - 1.0, 1.0))
        return Normalizer(self.mean.copy(), np.maximum(std, floor))


# ---- features ---------------------------------------------------------------------------------------------


def refine_features(fit: KinematicFit, qpos: Array, keypoints: Array) -> Array:
    """The refinement unit's input z for kinematic pose `qpos` and one frame's keypoints (K, 3)."""
    grad, _ = fit.reprojection_gradient(qpos, keypoints)
    # a translation of a body moves its keypoint points with it: the joint's gradient is their sum
    per_joint = np.zeros((JOINTS, 3))
    np.add.at(per_joint, np.asarray(fit.points.body_ids) - 1, grad)  # body ids 1..15 (0 is the world)
    r = quat.mat(qpos[3:7])
    focal = float(np.sqrt(fit.calibration.k[0, 0] * fit.calibration.k[1, 1]))  # type: ignore[union-attr]
    z_grad = (per_joint @ r) / focal  # root frame: R^T g per joint
    gravity = r.T @ np.array([0.0, 0.0, -1.0])
    return np.concatenate([z_grad.reshape(-1), qpos[fit.humanoid.actuator_qpos], gravity, qpos[2:3]])


def apply_update(humanoid: Humanoid, fit: KinematicFit, qpos: Array, dq: Array) -> Array:
    """qpos moved by the pose update dq (REFINE_OUTPUT), kept inside the joint ranges."""
    dq = np.asarray(dq, dtype=np.float64).reshape(-1)
    out = np.asarray(qpos, dtype=np.float64).copy()
    out[humanoid.actuator_qpos] += dq[:28]
    out[:3] += quat.heading_rotation(out[3:7]) @ dq[31:34]  # the heading before the update (pose_update's)
    out[3:7] = quat.from_rotation(quat.to_rotation(out[3:7]) * Rotation.from_rotvec(dq[28:31]))
    return fit.limited(out)


def pose_update(humanoid: Humanoid, qpos: Array, target: Array) -> Array:
    """The update that apply_update would need to take qpos to target (the refinement's training label)."""
    out = np.empty(REFINE_OUTPUT)
    out[:28] = target[humanoid.actuator_qpos] - qpos[humanoid.actuator_qpos]
    out[28:31] = (quat.to_rotation(qpos[3:7]).inv() * quat.to_rotation(target[3:7])).as_rotvec()
    out[31:34] = quat.heading_rotation(qpos[3:7]).T @ (target[:3] - qpos[:3])
    return out


def control_features(humanoid: Humanoid, qpos: Array, qvel: Array, target_q: Array, target_v: Array) -> Array:
    """The control generation unit's input: the simulated state and the refined target."""
    hq = humanoid.actuator_qpos
    rel = quat.to_rotation(qpos[3:7]).inv() * quat.to_rotation(target_q[3:7])
    heading = quat.heading_rotation(qpos[3:7])
    return np.concatenate([
        state_features(humanoid, qpos, qvel),
        state_features(humanoid, target_q, target_v),
        target_q[hq] - qpos[hq],
        heading.T @ quat.mat(qpos[3:7]) @ rel.as_rotvec(),
        to_heading_frame(qpos[3:7], target_q[:3] - qpos[:3]),
    ])  # fmt: skip


# ---- the card ---------------------------------------------------------------------------------------------


@dataclass
class SimpoeCard:
    action: ActionSpace
    refine_norm: Normalizer
    control_norm: Normalizer
    iterations: int = 5
    update_scale: Array = field(default_factory=lambda: np.ones(REFINE_OUTPUT))  # dq = U(z) * scale
    value_scale: float = 1.0  # value = V(feature) * scale (returns of rewards in [0, 1])
    fail_safe_kappa: float = 0.0  # value below this for `consecutive` frames resets; 0: off
    fail_safe_consecutive: int = 2
    files: dict[str, str] = field(default_factory=dict)
    sha256: dict[str, str] = field(default_factory=dict)
    training: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "model": "SimPoE (thesis ch. 5): kinematic refinement unit and kinematics-aware control generation "
            "unit over the inverse-dynamics expert; reimplemented from the thesis text",
            "action": self.action.to_dict(),
            "refine": {"iterations": self.iterations, "update_scale": self.update_scale.tolist(),
                       "features": "physpose.simpoe.policy.refine_features", "normalizer": self.refine_norm.to_dict()},
            "control": {"features": "physpose.simpoe.policy.control_features",
                        "normalizer": self.control_norm.to_dict(), "value_scale": self.value_scale},
            "fail_safe": {"kappa": self.fail_safe_kappa, "consecutive": self.fail_safe_consecutive},
            "networks": {k: {"inputs": list(v[0]), "outputs": list(v[1])} for k, v in NETWORKS.items()},
            "files": self.files,
            "sha256": self.sha256,
            "licence": "weights trained by physpose on the shared motion clips (MIT / zlib) in physpose's own "
            "simulation; code written from the thesis text",
            "training": self.training,
            "metrics": self.metrics,
        }  # fmt: skip


def write_card(card: SimpoeCard, folder: str | Path) -> Path:
    folder = Path(folder)
    card.sha256 = {k: sha256_file(folder / f) for k, f in card.files.items()}
    path = folder / CARD_NAME
    path.write_text(json.dumps(card.to_json(), indent=1) + "\n")
    return path


def read_card(folder: str | Path) -> SimpoeCard:
    """The card in `folder`; a missing file, a missing key or a file of another hash is a PolicyError."""
    folder = Path(folder)
    path = folder / CARD_NAME
    if not path.is_file():
        raise PolicyError(f"no SimPoE model card {path} (train one with `physpose train simpoe`)")
    try:
        d = json.loads(path.read_text())
        card = SimpoeCard(
            action=ActionSpace.from_dict(d["action"]),
            refine_norm=Normalizer.from_dict(d["refine"]["normalizer"]),
            control_norm=Normalizer.from_dict(d["control"]["normalizer"]),
            iterations=int(d["refine"]["iterations"]),
            update_scale=np.asarray(d["refine"]["update_scale"], dtype=np.float64),
            value_scale=float(d["control"]["value_scale"]),
            fail_safe_kappa=float(d["fail_safe"]["kappa"]),
            fail_safe_consecutive=int(d["fail_safe"]["consecutive"]),
            files=dict(d["files"]),
            sha256=dict(d["sha256"]),
            training=dict(d.get("training", {})),
            metrics=dict(d.get("metrics", {})),
        )
    except (KeyError, TypeError, ValueError) as err:
        raise PolicyError(f"{path}: not a valid SimPoE card ({err!r})") from err
    missing = [n for n in NETWORKS if n not in card.files]
    if missing:
        raise PolicyError(f"{path}: no file for {', '.join(missing)}")
    if card.refine_norm.mean.size != REFINE_FEATURES or card.control_norm.mean.size != CONTROL_FEATURES:
        raise PolicyError(f"{path}: normalizer sizes do not match this version's features")
    return card


# ---- the policy -------------------------------------------------------------------------------------------


class SimpoePolicy:
    """The three networks of a card folder, in onnxruntime. `refine`, `correction` and `value` are what the
    estimator calls per person and frame (physpose.simpoe.estimator)."""

    def __init__(self, folder: str | Path | None = None, threads: int = 1) -> None:
        self.folder = Path(folder) if folder is not None else default_model_dir()
        self.card = read_card(self.folder)
        self.nets = {n: OnnxNet(self.folder / self.card.files[n], self.card.sha256.get(n), threads) for n in NETWORKS}

    @property
    def action(self) -> ActionSpace:
        return self.card.action

    def update(self, z: Array) -> Array:
        out = self.nets["refine"].run(z=self.card.refine_norm(z)[None])["dq"][0]
        return np.asarray(out, dtype=np.float64) * self.card.update_scale

    def refine(self, fit: KinematicFit, qpos: Array, keypoints: Array, iterations: int | None = None) -> Array:
        """The kinematic pose after n refinement iterations (Eq. 5.11-5.12)."""
        q = np.asarray(qpos, dtype=np.float64)
        for _ in range(self.card.iterations if iterations is None else iterations):
            q = apply_update(fit.humanoid, fit, q, self.update(refine_features(fit, q, keypoints)))
        return q

    def correction(self, feature: Array) -> Array:
        x = self.nets["control"].run(feature=self.card.control_norm(feature)[None])["action"][0]
        return np.asarray(x, dtype=np.float64)

    def value(self, feature: Array) -> float:
        v = self.nets["value"].run(feature=self.card.control_norm(feature)[None])["value"][0]
        return float(np.asarray(v).reshape(-1)[0]) * self.card.value_scale
