"""A summary of an estimator's output, for people to read: rate, frame-to-pose latency, fail-safe resets
and teleports per minute of the stream, the residual it took (mean and p95, body weights), forecasts, and
the error against ground truth when a bag carries it.

Latency is wall time from the arrival of a camera frame (on `frame`, any message with a header: the
image the pipeline starts from) to the arrival of the pose with the same stamp; run it in the same
process as the pipeline (a container) so that both arrivals are timed on one clock. Errors are against
`ground_truth` (physpose_msgs/HumanPose, e.g. /human_pose of a `physpose sim generate` bag) at the same
stamp: MPJPE (root-centred in each root's heading frame, mm: an egocentric estimate lives in its own
odometry frame) and E_pose (thesis §7.4.3, the pose vector of physpose.humanoid.features).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from physpose.humanoid.features import POSE_DIMS, state_features
from physpose.humanoid.metrics import heading_centred, mpjpe
from physpose.humanoid.model import Humanoid
from physpose.interfaces import ns_from_time
from physpose.interfaces.messages import CompressedImage, HumanPose, PoseForecast
from physpose.node import Node, NodeOptions, param
from physpose.qos import DEFAULT, SENSOR_DATA

__all__ = ["PoseMonitor", "PoseMonitorParams"]


@dataclass
class PoseMonitorParams:
    frame_type: str = param(CompressedImage.__msgtype__, "message type on `frame` (any with a header)")
    report_s: float = param(1.0, "seconds between summary lines", above=0.0)
    label: str = param("ego_pose", "name printed at the start of each line")
    print_lines: bool = param(True, "print the summary line (false: only in diagnostic_values, for /diagnostics)")


class PoseMonitor(Node):
    Params = PoseMonitorParams
    params: PoseMonitorParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("pose_monitor", options)
        p = self.params
        self._h = Humanoid()
        self._frames: dict[int, float] = {}
        self._truth: dict[int, Any] = {}
        self._order: deque[int] = deque()
        self.create_subscription(p.frame_type, "frame", self._on_frame, SENSOR_DATA)
        self.create_subscription(HumanPose, "pose", self._on_pose, DEFAULT)
        self.create_subscription(HumanPose, "ground_truth", self._on_truth, DEFAULT)
        self.create_subscription(PoseForecast, "forecast", self._on_forecast, DEFAULT)
        self._first: tuple[int, int] | None = None  # (stamp, resets) of the first pose
        self._latest_stamp = 0
        self._reset_window()
        self.lines: list[str] = []
        self.figures: dict[str, object] = {"output": p.label}
        self._start = time.monotonic()
        self._last = self._start
        self.create_timer(p.report_s, self._report)  # on wall time unless use_sim_time is set

    def _reset_window(self) -> None:
        self.poses = 0
        self.forecasts = 0
        self.latency_ms: list[float] = []
        self.mpjpe_mm: list[float] = []
        self.pose_error: list[float] = []
        self.force_bw: list[float] = []
        self.resets = getattr(self, "resets", 0)

    def _remember(self, table: dict[int, Any], stamp: int, value: Any) -> None:
        table[stamp] = value
        self._order.append(stamp)
        while len(self._order) > 600:
            old = self._order.popleft()
            self._frames.pop(old, None)
            self._truth.pop(old, None)

    def _on_frame(self, msg: Any) -> None:
        self._remember(self._frames, ns_from_time(msg.header.stamp), time.perf_counter())

    def _on_truth(self, msg: HumanPose) -> None:
        self._remember(self._truth, ns_from_time(msg.header.stamp), msg)

    def _on_forecast(self, msg: PoseForecast) -> None:
        self.forecasts += 1

    def _on_pose(self, msg: HumanPose) -> None:
        now = time.perf_counter()
        stamp = ns_from_time(msg.header.stamp)
        self.poses += 1
        self.resets = int(msg.resets)
        if self._first is None or self.resets < self._first[1] or stamp < self._first[0]:
            self._first = (stamp, self.resets)  # the run's start (or a stream that started over)
        self._latest_stamp = stamp
        self.force_bw.append(
            float(np.linalg.norm([msg.residual.force.x, msg.residual.force.y, msg.residual.force.z])) / self._h.weight
        )
        if stamp in self._frames:
            self.latency_ms.append(1e3 * (now - self._frames[stamp]))
        truth = self._truth.get(stamp)
        if truth is not None and not truth.failing:
            est = np.asarray(msg.body_positions).reshape(1, -1, 3)
            ref = np.asarray(truth.body_positions).reshape(1, -1, 3)
            if est.shape == ref.shape:
                q, qt = np.asarray(msg.qpos)[None, 3:7], np.asarray(truth.qpos)[None, 3:7]
                self.mpjpe_mm.append(mpjpe(heading_centred(est, q), heading_centred(ref, qt)))
                p = state_features(self._h, np.asarray(msg.qpos), np.asarray(msg.qvel))[:POSE_DIMS]
                g = state_features(self._h, np.asarray(truth.qpos), np.asarray(truth.qvel))[:POSE_DIMS]
                self.pose_error.append(float(np.linalg.norm(p - g)))

    def _report(self) -> None:
        now = time.monotonic()
        span = max(now - self._last, 1e-6)
        self._last = now
        lat = np.asarray(self.latency_ms)
        parts = [f"[{self.params.label}] {self.poses / span:.1f} Hz"]
        if lat.size:
            parts.append(f"latency p50 {np.percentile(lat, 50):.1f} ms p99 {np.percentile(lat, 99):.1f} ms")
        parts.append(f"fail-safe resets {self.resets}")
        rate = self.teleports_per_min()
        if rate is not None:
            parts.append(f"teleports {rate:.1f}/min")
        if self.force_bw:
            parts.append(f"residual {np.mean(self.force_bw):.3f} BW (p95 {np.percentile(self.force_bw, 95):.3f})")
        parts.append(f"forecasts {self.forecasts / span:.1f} Hz")
        if self.mpjpe_mm:
            parts.append(f"MPJPE {np.mean(self.mpjpe_mm):.0f} mm, E_pose {np.mean(self.pose_error):.3f}")
        line = ", ".join(parts)
        self.lines.append(line)
        if self.params.print_lines:
            print(line, flush=True)
        self.figures = {
            "output": self.params.label,
            "rate Hz": f"{self.poses / span:.1f}",
            "fail-safe resets": self.resets,
            "forecasts Hz": f"{self.forecasts / span:.1f}",
        }
        if lat.size:
            self.figures |= {
                "latency p50 ms": f"{np.percentile(lat, 50):.1f}",
                "latency p99 ms": f"{np.percentile(lat, 99):.1f}",
            }
        if rate is not None:
            self.figures["teleports/min"] = f"{rate:.1f}"
        if self.force_bw:
            self.figures["residual BW"] = f"{np.mean(self.force_bw):.3f}"
            self.figures["residual p95 BW"] = f"{np.percentile(self.force_bw, 95):.3f}"
        if self.mpjpe_mm:
            self.figures["MPJPE mm"] = f"{np.mean(self.mpjpe_mm):.0f}"
        self._reset_window()

    def teleports_per_min(self) -> float | None:
        """Resets (teleports onto the fit) per minute of the stream's own time since the first pose, once
        it spans a second (None before)."""
        if self._first is None:
            return None
        span_s = (self._latest_stamp - self._first[0]) / 1e9
        return 60.0 * (self.resets - self._first[1]) / span_s if span_s >= 1.0 else None

    def diagnostic_values(self) -> dict[str, object]:
        return dict(self.figures)
