"""The ego-pose node: the camera wearer's physically simulated pose from head-camera flow, and its forecast.

Inputs: physpose_msgs/OpticalFlow on `optical_flow` (the optical_flow node's output; its method and grid
must be the ones the model was trained on, from its card), or with `input: image` sensor_msgs/Image on
`image`, whose flow this node computes itself with the same code. Per flow frame the estimator
(physpose.egopose.estimator: encoder step, motion matching, inverse dynamics, the policy's correction)
drives the humanoid one 30 Hz control step in MuJoCo (450 Hz) in this process, and a
physpose_msgs/HumanPose goes out on `ego_pose`, stamped with the frame's stamp, with the value estimate,
the fail-safe flag, the reset count and the residual the step took. Every `forecast_period_s` a forecast
runs `forecast_horizon_s` ahead (physpose.egopose.forecast) on a worker thread (or in a process of its own:
`forecast_process: true`) and a physpose_msgs/PoseForecast goes out on `ego_pose_forecast`; the estimator
never waits for it. By default (`forecaster: learned`, in the policy and tracked modes) the card's learned
forecaster reads the last second of estimates, and (with `physical_forecast`) a simulated body of its own
follows that forecast; `forecaster: match` (the policy mode) continues the policy's motion match in a copy
of the simulation instead; the posereg mode has none.

Poses are in `frame_id` (default `odom`): where the estimate started, x forward and z up at its start.
A gap longer than `max_gap_s`, or a stamp going backwards, starts the estimate over from the state
regressor. A frame it cannot use (NaN flow, another grid or method than the card's, a bad image) is skipped,
counted by reason, logged the first time and every 100th, and reported on /node_status.
"""

from __future__ import annotations

import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from physpose.egopose.estimator import ESTIMATOR_MODES, EgoEstimate, EgoEstimator
from physpose.egopose.forecast import FORECASTERS, EgoForecast, ForecastProcess, ForecastStart, forecaster_for
from physpose.egopose.models import EgoModels
from physpose.flow import FlowError, GridFlow
from physpose.humanoid.model import BODY_NAMES
from physpose.interfaces import InterfaceError, header, human_pose, ns_from_time
from physpose.interfaces.messages import HumanPose, Image, OpticalFlow, PoseForecast
from physpose.node import Node, NodeOptions, SkipCounter, param
from physpose.node.parameters import CARD, OFF
from physpose.policies.failsafe import FAIL_SAFE_MODES, FailSafe
from physpose.qos import DEFAULT, SENSOR_DATA

__all__ = ["EgoPoseNode", "EgoPoseParams"]


@dataclass
class EgoPoseParams:
    models: str = param("", "folder of the EgoPose networks and card (empty: the package's models/egopose)")
    input: str = param(
        "flow", "flow: OpticalFlow on optical_flow; image: compute the flow here from image", choices=("flow", "image")
    )
    mode: str = param(
        "tracked",
        "estimator (tracked: PoseReg followed by the body tracker, with the learned forecaster's forecasts; "
        "policy: EgoPose's video-conditioned policy with its value fail-safe; posereg: the kinematic baseline)",
        choices=ESTIMATOR_MODES,
    )
    fail_safe: str = param("value", "the policy mode's fail-safe", choices=FAIL_SAFE_MODES)
    kappa: float = param(
        0.0,
        "value fail-safe: reset when the value drops below kappa times its running mean",
        above=0.0,
        below=1.0,
        special={0.0: CARD},
    )
    consecutive: int = param(0, "value fail-safe: low frames in a row that fire it", low=1, special={0: CARD})
    naive_height: float = param(0.9, "naive fail-safe: reset when the head is below this height (m)", above=0.0)
    forecast: bool = param(True, "publish forecasts on ego_pose_forecast")
    forecaster: str = param(
        "learned",
        "learned: the card's learned forecaster (policy and tracked modes); match: the policy's motion match "
        "continued in a copy of the simulation (also where the card has no learned one)",
        choices=FORECASTERS,
    )
    physical_forecast: bool = param(
        True, "the learned forecast followed by a simulated body of its own (false: kinematic)"
    )
    forecast_period_s: float = param(0.3, "seconds of stream between forecasts", above=0.0)
    forecast_horizon_s: float = param(3.0, "seconds forecast (at most the model's horizon)", above=0.0)
    background: bool = param(True, "forecast in the background (false: in the callback; deterministic)")
    forecast_process: bool = param(False, "forecast in a process of its own (measured slower on 2 cores than a thread)")
    max_gap_s: float = param(0.5, "a longer gap between frames starts the estimate over from the regressor", above=0.0)
    frame_id: str = param("odom", "frame of the published poses")
    threads: int = param(1, "onnxruntime intra-op threads per network", low=1)
    report_s: float = param(
        10.0, "seconds between log lines with rates and per-stage ms", above=0.0, special={0.0: OFF}
    )


class EgoPoseNode(Node):
    Params = EgoPoseParams
    params: EgoPoseParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("ego_pose", options)
        p = self.params
        self.models = EgoModels(p.models or None, p.threads)  # PolicyError names a missing model or card
        card = self.models.card
        fail_safe = FailSafe(
            p.fail_safe,
            p.kappa or card.fail_safe_kappa,
            p.naive_height,
            consecutive=p.consecutive or card.fail_safe_consecutive,
        )
        self.estimator = EgoEstimator(self.models, fail_safe, mode=p.mode)
        steps = min(card.forecast_steps, max(1, round(p.forecast_horizon_s * card.fps)))
        settings = self.estimator.forecast_settings
        physical = p.physical_forecast
        self.forecaster = (
            forecaster_for(self.models, p.mode, steps, kind=p.forecaster, physical=physical, settings=settings)
            if p.forecast
            else None
        )
        if p.forecast and p.mode == "tracked" and self.forecaster is None:
            self.get_logger().warning(
                "no forecasts: the model in %s has no learned forecaster (physpose train ego-forecaster)",
                self.models.folder,
            )
        self._pose_pub = self.create_publisher(HumanPose, "ego_pose", DEFAULT)
        self._forecast_pub = self.create_publisher(PoseForecast, "ego_pose_forecast", DEFAULT)
        self._forecast_cls = PoseForecast
        self._grid = GridFlow(card.flow) if p.input == "image" else None
        if p.input == "image":
            self.create_subscription(Image, "image", self._on_image, SENSOR_DATA)
        else:
            self.create_subscription(OpticalFlow, "optical_flow", self._on_flow, SENSOR_DATA)
        self._prev_image: tuple[npt.NDArray[np.uint8], int] | None = None
        self._last_stamp: int | None = None
        self._last_forecast: int | None = None
        self._worker = ThreadPoolExecutor(1, thread_name_prefix="ego_forecast") if p.background else None
        self._process = (
            ForecastProcess(
                self.models.folder, p.threads, steps, p.mode, kind=p.forecaster, physical=physical, settings=settings
            )
            if self.forecaster is not None and p.background and p.forecast_process
            else None
        )
        self._pending: Future[tuple[EgoForecast, float]] | None = None
        self._pending_for: tuple[int, npt.NDArray[np.float64]] = (0, np.zeros((0, 0)))
        # when a list: every forecast published, with the estimated past it started from (evaluation)
        self.forecast_log: list[tuple[int, EgoForecast, npt.NDArray[np.float64]]] | None = None
        self.poses = 0
        self.forecasts = 0
        self.skipped = SkipCounter(self)
        self.seconds = {"estimate": 0.0, "forecast": 0.0}
        self.publish_s: deque[float] = deque(maxlen=10_000)  # building and publishing each pose
        self._window = (0, 0.0)
        if p.report_s > 0:
            self.create_timer(p.report_s, self._report)

    # ------------------------------------------------------------------ inputs

    def _on_flow(self, msg: OpticalFlow) -> None:
        card = self.models.card
        gh, gw = int(msg.grid_height), int(msg.grid_width)
        if msg.method != card.flow.method or (gh, gw) != (card.flow.grid_height, card.flow.grid_width):
            self.skipped.count(
                "flow_settings",
                f"flow is {msg.method} on {gw}x{gh}; the model was trained on "
                f"{card.flow.method} on {card.flow.grid_width}x{card.flow.grid_height}",
            )
            return
        flow = np.asarray(msg.flow, dtype=np.float32)
        if flow.size != gh * gw * 2:
            self.skipped.count("bad_flow", f"{flow.size} values for a {gw}x{gh} grid")
            return
        self._frame(flow.reshape(gh, gw, 2), ns_from_time(msg.header.stamp), ns_from_time(msg.previous_stamp))

    def _on_image(self, msg: Image) -> None:
        assert self._grid is not None
        try:
            frame = self._grid.prepare(msg)
        except (InterfaceError, FlowError) as err:
            self.skipped.count("bad_image", err)
            return
        stamp = ns_from_time(msg.header.stamp)
        prev, self._prev_image = self._prev_image, (frame, stamp)
        if prev is None or prev[0].shape != frame.shape:
            return
        try:
            grid, _ = self._grid.compute(prev[0], frame)
        except FlowError as err:
            self.skipped.count("bad_flow", err)
            return
        self._frame(grid, stamp, prev[1])

    # ------------------------------------------------------------------ estimation

    def _frame(self, flow: npt.NDArray[np.float32], stamp: int, previous: int) -> None:
        if not np.isfinite(flow).all():
            self.skipped.count("non_finite_flow", f"{int(np.count_nonzero(~np.isfinite(flow)))} non-finite values")
            return
        gap = self.params.max_gap_s
        last = self._last_stamp
        if last is not None and (stamp <= last or (gap > 0 and (stamp - last) / 1e9 > gap)):
            self.get_logger().info("starting the estimate over: %.3f s since the previous frame", (stamp - last) / 1e9)
            self.estimator.reset_stream()
        self._last_stamp = stamp
        start = time.perf_counter()
        estimate = self.estimator.step(flow, stamp)
        elapsed = time.perf_counter() - start
        self.seconds["estimate"] += elapsed
        self._window = (self._window[0] + 1, self._window[1] + elapsed)
        if estimate is not None:
            self._publish_pose(estimate)
            self._maybe_forecast(estimate.stamp_ns)

    def _publish_pose(self, e: EgoEstimate) -> None:
        start = time.perf_counter()
        h = self.estimator.h
        bodies = e.bodies
        self._pose_pub.publish(
            human_pose(
                e.stamp_ns,
                self.params.frame_id,
                list(h.hinge_names),
                e.qpos,
                e.qvel,
                list(BODY_NAMES),
                bodies,
                value=e.value,
                fail_safe=e.fail_safe,
                resets=e.resets,
                residual=e.residual,
                failing=e.failing,
            )
        )
        self.poses += 1
        self.publish_s.append(time.perf_counter() - start)

    def _maybe_forecast(self, stamp: int) -> None:
        if self.forecaster is None:
            return
        if self._pending is not None and self._pending.done():
            pending, self._pending = self._pending, None
            try:
                forecast, seconds = pending.result()
            except Exception as err:  # a dead forecast process: forecasts stop, estimation goes on
                self.skipped.count("forecast_failed", err)
                self.forecaster = None
                return
            self.seconds["forecast"] += seconds
            stamp_for, past_for = self._pending_for
            self._publish_forecast(stamp_for, forecast, past_for)
        due = self._last_forecast is None or (stamp - self._last_forecast) / 1e9 >= self.params.forecast_period_s - 1e-3
        if not due or self._pending is not None:
            return
        snap = self.estimator.snapshot()
        if snap is None:
            return
        self._last_forecast = stamp
        past = snap.past
        if self._worker is None:
            forecast, seconds = self._forecast(snap)
            self.seconds["forecast"] += seconds
            self._publish_forecast(stamp, forecast, past)
            return
        self._pending_for = (stamp, past)
        if self._process is not None:
            self._pending = self._process.submit(snap)
        else:
            self._pending = self._worker.submit(self._forecast, snap)

    def _forecast(self, at: ForecastStart) -> tuple[EgoForecast, float]:
        assert self.forecaster is not None
        start = time.perf_counter()
        out = self.forecaster.forecast(at)
        return out, time.perf_counter() - start

    def _publish_forecast(self, stamp: int, f: EgoForecast, past: npt.NDArray[np.float64]) -> None:
        if self.forecast_log is not None:
            self.forecast_log.append((stamp, f, past))
        steps = f.bodies.shape[0]
        self._forecast_pub.publish(
            self._forecast_cls(
                header=header(stamp, self.params.frame_id),
                body_names=list(BODY_NAMES),
                num_samples=1,
                num_steps=steps,
                dt=1.0 / self.models.card.fps,
                positions=np.ascontiguousarray(f.bodies, dtype=np.float32).reshape(-1),
                weights=np.ones(1, np.float32),
            )
        )
        self.forecasts += 1

    def diagnostic_values(self) -> dict[str, object]:
        return {
            "poses": self.poses,
            "forecasts": self.forecasts,
            "fail-safe resets": self.estimator.resets,
            "skipped": sum(self.skipped.values()),
        }

    def _report(self) -> None:
        count, seconds = self._window
        self._window = (0, 0.0)
        if count:
            self.get_logger().info(
                "%.1f poses/s, %.2f ms per frame, %d resets, %d forecasts, %d skipped",
                count / self.params.report_s,
                1000 * seconds / count,
                self.estimator.resets,
                self.forecasts,
                sum(self.skipped.values()),
            )

    def destroy_node(self) -> None:
        if self._worker is not None:
            self._worker.shutdown(wait=True, cancel_futures=True)
        if self._process is not None:
            self._process.shutdown()
        super().destroy_node()
