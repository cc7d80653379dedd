"""The person tracker: per-frame detections (Keypoints2D) to ground-plane tracks with stable ids.

Each person's feet (the ankles when confident, else the bottom centre of the box) are projected onto
the floor with the camera calibration, each with its floor covariance (the feet pixel noise through the
projection: it grows with the distance from the camera); tracks are constant-velocity Kalman filters
on the floor, matched ByteTrack-style by Hungarian assignment with a Mahalanobis gate (confirmed
tracks first: high-score detections, then low-score ones; then tentative tracks; see
physpose.trajectories.tracking). Confirmed tracks are published on `agents` as AgentTrajectories with one
history step per agent and no samples: positions in metres in the ground frame, with their ids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from physpose.calibration import read_camera_info, resolve_camera_info_url
from physpose.calibration.ground import pixel_to_ground, read_ground
from physpose.interfaces import ns_from_time
from physpose.interfaces.messages import AgentTrajectories, Keypoints2D
from physpose.node import Node, NodeOptions, ParameterError, param
from physpose.qos import DEFAULT, SENSOR_DATA
from physpose.trajectories.bags import agents_msg
from physpose.trajectories.tracking import GATINGS, GroundTracker, TrackerConfig, ground_covariances

ANKLES = ("left_ankle", "right_ankle")
_DEFAULT = TrackerConfig()  # the one home of the tracker's defaults


@dataclass
class TrackerParams:
    camera_info_url: str = param("", "camera_info YAML of the detections' image (file path, file:// or package://)")
    ground: str = param("", "ground-plane extrinsics YAML (physpose calibrate ground)")
    frame_id: str = param("ground", "frame of the published positions")
    high_score: float = param(
        _DEFAULT.high_score, "detections at or above this score are matched first", low=0.0, high=1.0
    )
    low_score: float = param(_DEFAULT.low_score, "detections below this score are ignored", low=0.0, high=1.0)
    gate_m: float = param(
        _DEFAULT.gate_m, "largest distance (m) between a track's prediction and its detection", above=0.0
    )
    gating: str = param(
        _DEFAULT.gating, "mahalanobis (prediction + detection covariance) or euclidean (gate_m only)", choices=GATINGS
    )
    gate_chi2: float = param(_DEFAULT.gate_chi2, "Mahalanobis gate (squared; 9.21: 99 % of a 2-D Gaussian)", above=0.0)
    pixel_noise_px: float = param(
        _DEFAULT.pixel_noise_px, "feet pixel noise (px) that gives each detection's floor covariance", low=0.0
    )
    meas_noise_m: float = param(
        _DEFAULT.meas_noise_m, "floor noise (m) added to every detection's covariance", above=0.0
    )
    accel_noise: float = param(_DEFAULT.accel_noise, "process noise (m/s²) of the constant-velocity model", low=0.0)
    max_missed_s: float = param(_DEFAULT.max_missed_s, "a confirmed track unseen for this long is dropped", above=0.0)
    min_hits: int = param(
        _DEFAULT.min_hits, "detections before a track is published (a tentative track missed once is dropped)", low=1
    )
    ankle_confidence: float = param(0.3, "ankle keypoints above this confidence give the feet", low=0.0, high=1.0)


def feet_pixels(msg: Keypoints2D, min_conf: float) -> np.ndarray:
    """(M, 2) feet pixel of each person: mean of the confident ankles, else the box's bottom centre."""
    n = int(msg.num_people)
    boxes = np.asarray(msg.boxes, dtype=np.float64).reshape(n, 4) if len(msg.boxes) else np.full((n, 4), np.nan)
    feet = np.column_stack([(boxes[:, 0] + boxes[:, 2]) / 2, boxes[:, 3]])
    names = list(msg.keypoint_names)
    if n and len(msg.keypoints) and all(a in names for a in ANKLES):
        kp = np.asarray(msg.keypoints, dtype=np.float64).reshape(n, len(names), 3)
        ank = kp[:, [names.index(a) for a in ANKLES]]
        ok = ank[:, :, 2] >= min_conf
        count = ok.sum(axis=1)
        mean = (ank[:, :, :2] * ok[:, :, None]).sum(axis=1) / np.maximum(count, 1)[:, None]
        feet = np.where((count > 0)[:, None], mean, feet)
    return feet


class Tracker(Node):
    """Keypoints2D on `keypoints` in; AgentTrajectories positions on `agents` out, one per frame."""

    Params = TrackerParams
    params: TrackerParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("tracker", options)
        p = self.params
        if not p.camera_info_url or not p.ground:
            raise ParameterError(
                "parameters camera_info_url and ground: the tracker needs the calibration of the detections' camera"
            )
        self.calibration = read_camera_info(resolve_camera_info_url(p.camera_info_url))
        self.ground = read_ground(p.ground)
        self.tracker = GroundTracker(
            TrackerConfig(
                high_score=p.high_score,
                low_score=p.low_score,
                gate_m=p.gate_m,
                max_missed_s=p.max_missed_s,
                min_hits=p.min_hits,
                accel_noise=p.accel_noise,
                meas_noise_m=p.meas_noise_m,
                gating=p.gating,
                gate_chi2=p.gate_chi2,
                pixel_noise_px=p.pixel_noise_px,
            )
        )
        self._pub = self.create_publisher(AgentTrajectories, "agents", DEFAULT)
        self.create_subscription(Keypoints2D, "keypoints", self._on_detections, SENSOR_DATA)

    def _on_detections(self, msg: Keypoints2D) -> None:
        stamp = ns_from_time(msg.header.stamp)
        n = int(msg.num_people)
        if n:
            pixels = feet_pixels(msg, self.params.ankle_confidence)
            positions = pixel_to_ground(self.ground, self.calibration, pixels)[:, :2]
            cov = ground_covariances(self.ground, self.calibration, pixels, self.params.pixel_noise_px)
            scores = np.asarray(msg.scores, dtype=np.float64) if len(msg.scores) else np.ones(n)
        else:
            positions, scores, cov = np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2, 2))
        tracks = self.tracker.update(stamp, positions, scores, cov)
        ids = [t.id for t in tracks]
        pos = np.array([t.position for t in tracks]).reshape(-1, 2)
        self._pub.publish(agents_msg(stamp, ids, pos, self.params.frame_id))
