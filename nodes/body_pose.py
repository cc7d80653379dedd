"""The third-person body node: every tracked person's physically simulated pose from 2D keypoints.

Inputs: physpose_msgs/Keypoints2D on `keypoints` (the keypoints node's output, or a bag's), and
sensor_msgs/CameraInfo on `camera_info` (or a camera_info YAML: `camera_info_url`) of the same camera; the
camera's ground plane comes from a ground YAML (`ground`, as `physpose calibrate ground` writes it). Per
keypoint frame the estimator (physpose.simpoe: a kinematic fit per person, refined by the SimPoE policy's
refinement unit, then that person's own humanoid driven one 30 Hz control step by the inverse-dynamics
expert toward it, corrected by the policy's control generation unit, in this process) updates
everyone in the frame, by track id, and a physpose_msgs/HumanPoses goes out on `body_poses` stamped with
the frame's stamp, in `frame_id` (the ground frame: z up, z = 0 on the floor). With `publish_first` the
lowest id's pose also goes out as a HumanPose on `body_pose`, for tools that take one person.

A frame it cannot use (no camera_info yet, an uncalibrated camera, keypoints whose size does not match
their names, nobody with a finite keypoint) is skipped, counted by reason, logged the first time and
every 100th, and reported on /node_status. NaN keypoints are left out of the fit, never fatal; a person
none of whose keypoints is finite is left out of the frame.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from physpose.calibration import (
    CameraCalibration,
    calibration_from_camera_info,
    read_camera_info,
    resolve_camera_info_url,
)
from physpose.calibration.ground import read_ground
from physpose.humanoid.model import BODY_NAMES, Humanoid
from physpose.interfaces import human_pose, human_poses, ns_from_time
from physpose.interfaces.messages import CameraInfo, HumanPose, HumanPoses, Keypoints2D
from physpose.node import Node, NodeOptions, ParameterError, SkipCounter, param
from physpose.node.parameters import OFF
from physpose.qos import DEFAULT, SENSOR_DATA
from physpose.simpoe import BodyEstimate, BodyEstimator, BodySettings
from physpose.simpoe.kinfit import KinematicFitError

__all__ = ["BodyPoseNode", "BodyPoseParams"]

_DEFAULT = BodySettings()  # the one home of the estimator's defaults


def _default_model() -> str:
    from physpose.simpoe.card import default_model_dir

    return str(default_model_dir())


@dataclass
class BodyPoseParams:
    ground: str = param("", "ground-plane YAML of the camera (physpose calibrate ground); required")
    camera_info_url: str = param("", "camera_info YAML (path, file:// or package://); empty: the camera_info topic")
    frame_id: str = param("ground", "frame of the published poses (the ground YAML's frame)")
    physics: bool = param(True, "simulate each person (false: the kinematic fit only, KinPose)")
    residual: bool = param(True, "allow the bounded residual root wrench (false: an ablation)")
    policy: str = param(
        "default",
        "SimPoE model folder",
        special={"default": "the package's models/simpoe", "none": "no learned policy: the expert alone"},
    )
    tracker: str = param(
        "",
        "a learned tracker folder (physpose train tracker) acting instead of the expert and the policy's control "
        "(the policy still refines the fit)",
        special={"": "none: the expert, corrected by the policy"},
    )
    contact_lock: bool = param(
        _DEFAULT.contact_lock,
        "hold the fit's feet where they touch the floor before the simulated body follows it (the root shifted: "
        "a stance foot that neither slides nor sinks)",
    )
    timeout_s: float = param(_DEFAULT.timeout_s, "a person unseen this long is dropped", above=0.0)
    max_people: int = param(
        _DEFAULT.max_people, "most people given a simulated body at once: the nearest (tallest in the picture)", low=1
    )
    publish_first: bool = param(True, "also publish the lowest track id's pose as HumanPose on body_pose")
    report_s: float = param(
        10.0, "seconds between log lines with rates and per-stage ms", above=0.0, special={0.0: OFF}
    )


class BodyPoseNode(Node):
    Params = BodyPoseParams
    params: BodyPoseParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("body_pose", options)
        p = self.params
        if not p.ground:
            raise ParameterError(
                "parameter ground: body_pose needs ground, the camera's ground-plane YAML (physpose calibrate ground)"
            )
        self.ground = read_ground(p.ground)  # CalibrationError names the file
        self.settings = replace(
            BodySettings(),
            physics=p.physics,
            residual=p.residual,
            timeout_s=p.timeout_s,
            max_people=p.max_people,
            policy=None if p.policy in ("", "none") or not p.physics else p.policy,
            tracker=p.tracker or None,
            contact_lock=p.contact_lock,
        )
        if self.settings.policy is not None and self.settings.physics:  # a missing model fails at start
            from physpose.simpoe.card import read_card

            folder = self.settings.policy
            read_card(folder if folder != "default" else _default_model())
        if self.settings.tracker is not None and self.settings.physics:  # likewise a missing tracker
            from physpose.policies.tracker import TrackerCard

            TrackerCard.from_file(self.settings.tracker)
        self.calibration: CameraCalibration | None = None
        self.estimator: BodyEstimator | None = None
        self._joint_names = list(Humanoid().hinge_names)
        if p.camera_info_url:
            self._use_calibration(read_camera_info(resolve_camera_info_url(p.camera_info_url)))
        else:
            self.create_subscription(CameraInfo, "camera_info", self._on_info, SENSOR_DATA.with_depth(1))
        self._poses_pub = self.create_publisher(HumanPoses, "body_poses", DEFAULT)
        self._pose_pub = self.create_publisher(HumanPose, "body_pose", DEFAULT) if p.publish_first else None
        # the newest frame only: slower than the camera, it skips frames instead of falling behind
        self.create_subscription(Keypoints2D, "keypoints", self._on_keypoints, SENSOR_DATA.with_depth(1))
        self.skipped = SkipCounter(self)
        self.frames = 0
        self.poses = 0
        self.seconds = 0.0
        self._window = (0, 0, 0.0)
        self._diag_window = (0, 0)  # frames, simulated bodies since the last diagnostics
        self._bad_info: str | None = None
        if p.report_s > 0:
            self.create_timer(p.report_s, self._report)

    # ------------------------------------------------------------------ inputs

    def _use_calibration(self, calibration: CameraCalibration) -> None:
        self.estimator = BodyEstimator(calibration, self.ground, self.settings)  # KinematicFitError if unusable
        self.calibration = calibration

    def _on_info(self, msg: CameraInfo) -> None:
        cal = calibration_from_camera_info(msg)
        old = self.calibration
        if (
            old is not None
            and (old.width, old.height) == (cal.width, cal.height)
            and np.array_equal(old.k, cal.k)
            and np.array_equal(old.d, cal.d)
        ):
            return
        try:
            self._use_calibration(cal)
        except KinematicFitError as err:
            self._bad_info = str(err)
            self.calibration = self.estimator = None
            return
        self._bad_info = None
        if old is not None:
            self.get_logger().info("camera_info changed: everyone starts over")

    def _on_keypoints(self, msg: Keypoints2D) -> None:
        if self.estimator is None:
            self.skipped.count("no_camera_info", self._bad_info or "no camera_info received yet")
            return
        names = [str(n) for n in msg.keypoint_names]
        n = int(msg.num_people)
        flat = np.asarray(msg.keypoints, dtype=np.float64)
        if not names or flat.size != n * len(names) * 3:
            self.skipped.count("bad_keypoints", f"{flat.size} values for {n} people x {len(names)} keypoints x 3")
            return
        kps = flat.reshape(n, len(names), 3)
        ids = np.asarray(msg.track_ids, dtype=np.int64)
        if ids.size != n:
            ids = np.arange(n, dtype=np.int64)  # untracked detections: the index in the frame
        people: dict[int, tuple[npt.NDArray[np.float64], list[str]]] = {}
        for pid, kp in zip(ids.tolist(), kps, strict=True):
            if not np.isfinite(kp[:, :2]).all(axis=1).any():
                self.skipped.count("non_finite_keypoints", f"person {pid}: no finite keypoint")
                continue
            if not (np.nan_to_num(kp[:, 2]) > 0).any():
                continue  # a person the keypoint node reports by the box alone (beyond its landmark budget)
            people[int(pid)] = (kp, names)
        if n and not people:
            return
        stamp = ns_from_time(msg.header.stamp)
        start = time.perf_counter()
        try:
            estimates = self.estimator.step(stamp, people)
        except KinematicFitError as err:
            self.skipped.count("bad_keypoints", err)
            return
        elapsed = time.perf_counter() - start
        self.seconds += elapsed
        self.frames += 1
        self._window = (self._window[0] + 1, self._window[1] + len(estimates), self._window[2] + elapsed)
        self._diag_window = (self._diag_window[0] + 1, self._diag_window[1] + len(estimates))
        self._publish(stamp, estimates)

    # ------------------------------------------------------------------ output

    def _pose(self, stamp: int, e: BodyEstimate) -> Any:
        return human_pose(
            stamp,
            self.params.frame_id,
            self._joint_names,
            e.qpos,
            e.qvel,
            list(BODY_NAMES),
            e.bodies,
            value=0.0 if np.isnan(e.value) else e.value,
            fail_safe=e.failing or e.fail_safe,
            resets=e.resets,
            residual=e.residual,
            failing=e.failing,
        )

    def _publish(self, stamp: int, estimates: dict[int, BodyEstimate]) -> None:
        ids = sorted(estimates)
        poses = [self._pose(stamp, estimates[i]) for i in ids]
        self._poses_pub.publish(human_poses(stamp, self.params.frame_id, ids, poses))
        if self._pose_pub is not None and poses:
            self._pose_pub.publish(poses[0])
        self.poses += len(poses)

    def diagnostic_values(self) -> dict[str, object]:
        est = self.estimator
        people = est.people.values() if est is not None else ()
        frames, bodies = self._diag_window
        self._diag_window = (0, 0)
        per_frame = {"bodies per frame": round(bodies / frames, 2)} if frames else {}
        return per_frame | {
            "frames": self.frames,
            "poses": self.poses,
            "people": len(people),
            "fail-safe resets": sum(p.resets for p in people),
            "skipped": sum(self.skipped.values()),
        }

    def _report(self) -> None:
        frames, people, seconds = self._window
        self._window = (0, 0, 0.0)
        if frames:
            est = self.estimator
            resets = sum(p.resets for p in est.people.values()) if est is not None else 0
            self.get_logger().info(
                "%.1f frames/s, %.1f poses/s, %.2f ms per frame, %d people, %d resets, %d skipped",
                frames / self.params.report_s,
                people / self.params.report_s,
                1000 * seconds / frames,
                len(est.people) if est is not None else 0,
                resets,
                sum(self.skipped.values()),
            )
