"""The trajectory forecaster node: agent positions in, AgentTrajectories out at a steady rate.

Inputs arrive on `agents` (AgentTrajectories with one history step per agent and no samples: the
tracker's output or a replayed bag). The forecast is recomputed at most every 1/recompute_hz seconds
when new positions have come in, on a worker thread (onnxruntime releases the GIL) so that a slow
forecast never holds up the output; every output tick publishes the latest forecast re-stamped with
the current time (header.stamp), its forecast_stamp unchanged, so a consumer can tell how old it is.
"""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from physpose.interfaces import ns_from_time, time_from_ns
from physpose.interfaces.messages import AgentTrajectories, Header
from physpose.node import Node, NodeOptions, param
from physpose.node.parameters import OFF
from physpose.qos import DEFAULT
from physpose.trajectories.eth_ucy import DT, FUTURE_STEPS, PAST_STEPS
from physpose.trajectories.forecaster import Forecaster, make_forecaster
from physpose.trajectories.history import AgentHistory


@dataclass
class TrajectoriesParams:
    forecaster: str = param(
        "agentformer",
        "agentformer (models/agentformer/<fold>.onnx), cv, cv_noise or cvm_s (Schöller et al.)",
        choices=("agentformer", "cv", "cv_noise", "cvm_s"),
    )
    fold: str = param("eth", "which fold's AgentFormer model to load")
    models: str = param("", "folder of <fold>.onnx (empty: the package's models/agentformer)")
    rate_hz: float = param(30.0, "AgentTrajectories published per second", above=0.0)
    recompute_hz: float = param(
        3.0, "forecasts recomputed per second while new positions come in (if compute keeps up)", above=0.0
    )
    min_history_steps: int = param(
        2, "0.4 s steps an agent needs to be forecast (8: only full histories)", low=1, high=PAST_STEPS
    )
    stale_s: float = param(0.5, "agents not seen for this long are not forecast", above=0.0)
    reset_gap_s: float = param(1.0, "an agent unseen for longer starts a new history", above=0.0)
    threads: int = param(1, "onnxruntime intra-op threads", low=1, special={0: "onnxruntime's default"})
    max_group: int = param(
        16, "more agents than this are forecast as groups of nearby agents", low=1, special={0: f"{OFF}: one group"}
    )
    frame_id: str = param("", "frame of the output (empty: the input's)")
    background: bool = param(
        True, "forecast on a worker thread so the output keeps its rate (false: inside the tick, deterministic)"
    )


class TrajectoriesNode(Node):
    """Keeps agent histories at 0.4 s steps, forecasts K joint futures, republishes at `rate_hz`."""

    Params = TrajectoriesParams
    params: TrajectoriesParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("trajectories", options)
        p = self.params
        self.forecaster: Forecaster = make_forecaster(p.forecaster, p.fold, p.models or None, p.threads, p.max_group)
        self.history = AgentHistory(p.reset_gap_s, p.min_history_steps)
        self._pub = self.create_publisher(AgentTrajectories, "trajectories", DEFAULT)
        self.create_subscription(AgentTrajectories, "agents", self._on_agents, DEFAULT)
        self.create_timer(1.0 / p.rate_hz, self._tick)
        self._latest: Any = None
        self._fresh = False
        self._next_compute_ns: int | None = None  # the recompute grid: due times 1/recompute_hz apart
        self._frame_id = p.frame_id
        self.forecasts = 0
        self.compute_s: list[float] = []
        self._worker = ThreadPoolExecutor(1, thread_name_prefix="forecast") if p.background else None
        self._pending: Future[Any] | None = None

    def _on_agents(self, msg: AgentTrajectories) -> None:
        n = int(msg.num_agents)
        steps = int(msg.history_steps) or 1
        hist = np.asarray(msg.history, dtype=np.float64).reshape(n, steps, 2)
        stamp = ns_from_time(msg.forecast_stamp) or ns_from_time(msg.header.stamp)
        if not stamp:  # an unstamped message says nothing of when: no forecast is made of it
            return
        self.history.observe(stamp)
        for i, agent in enumerate(np.asarray(msg.agent_ids).tolist()):
            self.history.add(stamp, int(agent), float(hist[i, -1, 0]), float(hist[i, -1, 1]))
        self._frame_id = self.params.frame_id or msg.header.frame_id
        self._fresh = True

    def _tick(self) -> None:
        now = self.now_ns()
        # forecasts are due on a grid 1/recompute_hz apart, with half an output period of slack (ticks fall on
        # the output grid): a late tick does not push the later ones back, so the rate is recompute_hz as long
        # as a forecast takes less than its period; after a longer gap the grid starts again from now
        period = int(1e9 / self.params.recompute_hz)
        slack = int(0.5e9 / self.params.rate_hz)
        if self._pending is not None and self._pending.done():
            self._latest, self._pending = self._pending.result(), None
        due = self._next_compute_ns is None or now >= self._next_compute_ns - slack
        if self._fresh and due and self._pending is None:
            self._fresh = False
            grid = self._next_compute_ns
            self._next_compute_ns = (now if grid is None or now - grid > period else grid) + period
            end = self.history.latest_ns
            self.history.prune(end)
            ids, past = self.history.resampled(end, self.params.stale_s)
            if self._worker is None:
                self._latest = self._compute(now, end, ids, past)
            else:
                self._pending = self._worker.submit(self._compute, now, end, ids, past)
        if self._latest is not None:
            # a new message each tick: a published message is shared in-process and never mutated
            header = Header(stamp=time_from_ns(now), frame_id=self._latest.header.frame_id)
            self._pub.publish(dataclasses.replace(self._latest, header=header))

    def _compute(self, now: int, end: int, ids: list[int], past: np.ndarray) -> Any:
        start = time.perf_counter()
        samples, weights = self.forecaster.forecast(past, seed=seed_of(end))
        self.compute_s.append(time.perf_counter() - start)
        self.forecasts += 1
        return trajectories_msg(self, now, end, ids, past, samples, weights, self._frame_id)

    def destroy_node(self) -> None:
        if self._worker is not None:
            self._worker.shutdown(wait=True, cancel_futures=True)
        super().destroy_node()


def seed_of(stamp_ns: int) -> int:
    """The sampling seed of a forecast: its stamp in ms (the same history gives the same samples)."""
    return int(stamp_ns // 1_000_000) & 0x7FFFFFFF


def trajectories_msg(
    node: Node,
    now: int,
    forecast_ns: int,
    ids: list[int],
    past: np.ndarray,
    samples: np.ndarray,
    weights: np.ndarray,
    frame_id: str,
) -> Any:
    cls = AgentTrajectories
    header = Header(stamp=time_from_ns(now), frame_id=frame_id)
    k = int(samples.shape[0]) if len(ids) else 0
    return cls(
        header=header,
        forecast_stamp=time_from_ns(forecast_ns),
        agent_ids=np.asarray(ids, dtype=np.uint32),
        num_agents=len(ids),
        history_steps=PAST_STEPS,
        num_samples=k,
        num_steps=FUTURE_STEPS,
        dt=DT,
        history=np.asarray(past, dtype=np.float32).reshape(-1),
        samples=np.asarray(samples[:k], dtype=np.float32).reshape(-1),
        weights=np.asarray(weights[:k], dtype=np.float32),
    )
