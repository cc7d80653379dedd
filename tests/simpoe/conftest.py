"""SimPoE-style body estimation tests: a generated third-person turn (the kinematic fit's own test sequence)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from physpose.bag import BagReader
from physpose.calibration import CameraCalibration, calibration_from_camera_info
from physpose.calibration.ground import GroundPlane
from physpose.interfaces import deserialize, ns_from_time
from physpose.simpoe.kinfit import ground_from_extrinsics


@dataclass
class Sequence:
    calibration: CameraCalibration
    ground: GroundPlane
    names: list[str]
    stamps: list[int]
    keypoints: np.ndarray  # (T, K, 3) ground truth u, v, visible
    qpos: np.ndarray  # (T, nq) ground truth
    qvel: np.ndarray  # (T, nv) ground truth
    joints: np.ndarray  # (T, 15, 3) ground truth body positions


@pytest.fixture(scope="session")
def turn_bag(tmp_path_factory: pytest.TempPathFactory) -> Any:
    from physpose.sim.generate import GenerateOptions, generate

    out = tmp_path_factory.mktemp("simpoe") / "turn.mcap"
    generate(GenerateOptions("walker/turn_right0", cameras=("third",), seconds=2.0, seed=3), out, progress=None)
    return out


@pytest.fixture(scope="session")
def seq(turn_bag: Any) -> Sequence:
    by_topic: dict[str, list[Any]] = {}
    with BagReader(turn_bag) as reader:
        for m in reader.messages(["/human_pose", "/cam0/keypoints", "/cam0/camera_info"]):
            by_topic.setdefault(m.topic, []).append(deserialize(m.data, m.type_name))
    arrays = np.load(turn_bag.with_suffix(".npz"), allow_pickle=False)
    kps = by_topic["/cam0/keypoints"]
    names = list(kps[0].keypoint_names)
    keypoints = np.array([np.asarray(k.keypoints, dtype=np.float64).reshape(len(names), 3) for k in kps])
    ext = arrays["cam0_extrinsics"]
    return Sequence(
        calibration_from_camera_info(by_topic["/cam0/camera_info"][0]),
        ground_from_extrinsics(ext[0]),
        names,
        [ns_from_time(k.header.stamp) for k in kps],
        keypoints,
        np.array([p.qpos for p in by_topic["/human_pose"]]),
        np.array([p.qvel for p in by_topic["/human_pose"]]),
        np.asarray(arrays["body_positions"]),
    )
