"""An example downstream planner: go / slow / stop for a planned robot path against forecast people.

It reads AgentTrajectories (K weighted joint samples of people on the floor) and, when present,
PoseForecast (K weighted samples of one person's body), drives the robot along its planned path, and
takes each person's collision probability as the summed weight of the samples in which they come
within the safety radius (for a body: any body point, on the floor plane). A people forecast older
than `max_age_s` is a stop; a stale or foreign-frame body forecast is left out, with a log line.

One decision per new forecast: the trajectories node republishes its latest forecast at 30 Hz with a
new header.stamp and the same forecast_stamp, and deciding again on a republished forecast would give
the same answer (the robot's path is placed from the forecast's own stamp), so a message whose
forecast_stamp was already decided on is counted (`republished`) and skipped. While no fresh forecast
comes, the staleness check publishes a stop `check_hz` times a second. The path is a parameter, fixed
for the node's life.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from physpose.interfaces import ns_from_time, time_from_ns
from physpose.interfaces.messages import AgentTrajectories, Header, PoseForecast, SafetyDecision
from physpose.node import Node, NodeOptions, ParameterError, param
from physpose.qos import DEFAULT
from physpose.trajectories.risk import STOP, closest_body_points, collision_probabilities, decide, path_positions

Risk = tuple[Sequence[int], np.ndarray, np.ndarray]  # person ids, collision probabilities, seconds to first conflict
NO_RISK: Risk = ((), np.zeros(0), np.zeros(0))


@dataclass
class PlannerParams:
    path: list[float] = param(
        [0.0, 0.0, 5.0, 0.0], "planned path x0, y0, x1, y1, ... in metres (forecast frame)", low=-1e4, high=1e4
    )
    speed: float = param(1.0, "robot speed along the path (m/s)", low=0.0)
    path_start_s: float = param(
        0.0,
        "sim/wall time (s) at which the robot is at the path's start",
        above=0.0,
        special={0.0: "each forecast's own stamp"},
    )
    safety_radius: float = param(0.8, "metres between robot and person counted as a conflict", above=0.0)
    horizon_s: float = param(4.8, "seconds of forecast considered", above=0.0)
    p_stop: float = param(0.3, "collision probability for a stop (when also within stop_within_s)", low=0.0, high=1.0)
    p_slow: float = param(0.1, "collision probability for slowing down", low=0.0, high=1.0)
    stop_within_s: float = param(2.4, "a likely conflict sooner than this is a stop", low=0.0)
    max_age_s: float = param(1.0, "a forecast older than this (by forecast_stamp) is a stop", above=0.0)
    check_hz: float = param(10.0, "staleness checks per second when no forecast arrives", above=0.0)
    pose_agent_id: int = param(1_000_000, "id under which the PoseForecast's person is reported", low=0)


class Planner(Node):
    """Publishes physpose_msgs/SafetyDecision on `decision` for each new forecast on `trajectories`.

    New: a forecast_stamp not decided on before (republished copies are skipped). A PoseForecast on
    `pose_forecast` joins the next decision as one more person; with no people forecast at all, each
    new PoseForecast (by header.stamp) gets a decision of its own.
    """

    Params = PlannerParams
    params: PlannerParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("planner", options)
        p = self.params
        if len(p.path) < 2 or len(p.path) % 2:
            raise ParameterError(f"parameter path must be x, y pairs, got {len(p.path)} numbers")
        self._pub = self.create_publisher(SafetyDecision, "decision", DEFAULT)
        self.create_subscription(AgentTrajectories, "trajectories", self._on_forecast, DEFAULT)
        self.create_subscription(PoseForecast, "pose_forecast", self._on_pose, DEFAULT)
        self.create_timer(1.0 / p.check_hz, self._check_stale)
        self._last_forecast_ns: int | None = None
        self._decided_pose_ns: int | None = None
        self._pose: Any = None
        self.republished = 0  # messages skipped: their forecast was already decided on
        self._warned: set[str] = set()
        self.decisions: list[tuple[int, str]] = []

    def _robot(self, ref_ns: int, stamp_ns: int, steps: int, dt: float) -> np.ndarray:
        """Robot positions at steps 1..`steps` of `dt` after `stamp_ns`.

        The robot is at the path's start at path_start_s, or else at `ref_ns` (the people forecast's stamp).
        """
        p = self.params
        origin = p.path_start_s if p.path_start_s > 0 else ref_ns * 1e-9
        return path_positions(p.path, p.speed, stamp_ns * 1e-9 - origin + np.arange(1, steps + 1) * dt)

    def _risk(self, ids: Sequence[int], samples: np.ndarray, weights: Any, robot: np.ndarray, dt: float) -> Risk:
        """Collision probabilities and seconds to the first conflict (-1: none) within the horizon."""
        p = self.params
        horizon = int(np.floor(p.horizon_s / dt + 1e-9))
        prob, first = collision_probabilities(samples, np.asarray(weights), robot, p.safety_radius, horizon)
        return ids, prob, np.where(first >= 0, (first + 1) * dt, -1.0)

    def _agent_risk(self, msg: AgentTrajectories) -> Risk:
        """The people forecast's risk; samples are steps of dt after forecast_stamp."""
        n, k, t = int(msg.num_agents), int(msg.num_samples), int(msg.num_steps)
        if n == 0 or k == 0:
            return NO_RISK
        fstamp = ns_from_time(msg.forecast_stamp)
        samples = np.asarray(msg.samples, dtype=np.float64).reshape(k, n, t, 2)
        return self._risk(
            np.asarray(msg.agent_ids).tolist(), samples, msg.weights, self._robot(fstamp, fstamp, t, msg.dt), msg.dt
        )

    def _pose_risk(self, now: int, ref_ns: int, frame_id: str) -> Risk:
        """The latest PoseForecast's person, or nothing when stale, empty or in another frame."""
        msg, p = self._pose, self.params
        if msg is None:
            return NO_RISK
        stamp = ns_from_time(msg.header.stamp)
        k, t, b = int(msg.num_samples), int(msg.num_steps), len(msg.body_names)
        if stamp <= 0:  # its age is unknown, not `now` seconds
            self._warn_once("unstamped", "ignoring a PoseForecast without a header.stamp")
            return NO_RISK
        if (now - stamp) * 1e-9 > p.max_age_s or k == 0 or t == 0 or b == 0:
            self._warn_once("stale", f"ignoring a PoseForecast {(now - stamp) * 1e-9:.2f} s old or empty")
            return NO_RISK
        if frame_id and msg.header.frame_id and msg.header.frame_id != frame_id:
            self._warn_once(
                "frame", f"ignoring PoseForecast in frame {msg.header.frame_id!r}: people are in {frame_id!r}"
            )
            return NO_RISK
        robot = self._robot(ref_ns, stamp, t, msg.dt)
        bodies = closest_body_points(np.asarray(msg.positions, dtype=np.float64).reshape(k, t, b, 3), robot)
        return self._risk([p.pose_agent_id], bodies, msg.weights, robot, msg.dt)

    def _on_forecast(self, msg: AgentTrajectories) -> None:
        p = self.params
        now = self.now_ns()
        fstamp = ns_from_time(msg.forecast_stamp)
        n = int(msg.num_agents)
        ids = np.asarray(msg.agent_ids).tolist()
        if fstamp <= 0:  # no forecast_stamp: its age is unknown (not `now` seconds); a stop, never a go
            self._publish(now, fstamp, STOP, "forecast has no forecast_stamp", ids, np.ones(n), -np.ones(n))
            return
        if fstamp == self._last_forecast_ns:
            self.republished += 1
            return
        self._last_forecast_ns = fstamp
        age = (now - fstamp) * 1e-9
        if age > p.max_age_s:
            self._publish(
                now, fstamp, STOP, f"forecast is {age:.2f} s old (max {p.max_age_s} s)", ids, np.ones(n), -np.ones(n)
            )  # unknown risk: every person counts as a conflict
            return
        self._decide(now, fstamp, [self._agent_risk(msg), self._pose_risk(now, fstamp, msg.header.frame_id)])

    def _on_pose(self, msg: PoseForecast) -> None:
        self._pose = msg
        if self._last_forecast_ns is None:  # no people forecast: the body forecast decides alone
            now, stamp = self.now_ns(), ns_from_time(msg.header.stamp)
            if stamp <= 0:
                self._pose_risk(now, stamp, "")  # logs it once
                return
            if stamp == self._decided_pose_ns:
                self.republished += 1
                return
            self._decided_pose_ns = stamp
            self._decide(now, stamp, [self._pose_risk(now, stamp, "")])

    def _decide(self, now: int, fstamp: int, risks: list[Risk]) -> None:
        p = self.params
        ids = [i for r in risks for i in r[0]]
        prob = np.concatenate([r[1] for r in risks])
        first_s = np.concatenate([r[2] for r in risks])
        d = decide(ids, prob, first_s, p.p_stop, p.p_slow, p.stop_within_s)
        self._publish(now, fstamp, d.level, d.reason, ids, prob, first_s)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning("%s", text)

    def _check_stale(self) -> None:
        now = self.now_ns()
        if self._last_forecast_ns is not None and (now - self._last_forecast_ns) * 1e-9 > self.params.max_age_s:
            age = (now - self._last_forecast_ns) * 1e-9
            self._publish(
                now, self._last_forecast_ns, STOP, f"no fresh forecast for {age:.2f} s", [], np.zeros(0), np.zeros(0)
            )

    def _publish(
        self, now: int, fstamp: int, level: int, reason: str, ids: list[int], prob: np.ndarray, first_s: np.ndarray
    ) -> None:
        p = self.params
        header = Header(stamp=time_from_ns(now), frame_id="")
        self._pub.publish(
            SafetyDecision(
                header=header,
                forecast_stamp=time_from_ns(fstamp),
                decision=level,
                reason=reason,
                safety_radius=p.safety_radius,
                horizon_s=p.horizon_s,
                agent_ids=np.asarray(ids, dtype=np.uint32),
                probabilities=np.asarray(prob, dtype=np.float32),
                min_time_s=np.asarray(first_s, dtype=np.float32),
            )
        )
        if not self.decisions or self.decisions[-1][0] != level:
            self.get_logger().info("%s: %s", ("go", "slow", "stop")[level], reason)
        self.decisions.append((level, reason))
