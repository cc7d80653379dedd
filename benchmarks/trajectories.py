"""Forecast cost for 5, 20 and 50 agents, and whether the trajectories node keeps 30 Hz around it.

Times one forecast (K = 20 joint samples of 12 steps) of the AgentFormer ONNX model of a fold, and
of the constant-velocity baselines, with onnxruntime on 1 and 2 threads, as one group of all agents
(the baseline) and as groups of at most 16 nearby agents (the default); then runs the node on wall
time for a few seconds with 5, 20 and 50 walking agents fed at 30 Hz and reports its output rate,
gaps and recomputations per second.

    python benchmarks/trajectories.py [--fold zara1] [--repeats 20] [--node-seconds 5] [--models DIR]

--models DIR times DIR/<fold>.onnx beside the package's model in the same run (a new training's output, before
it replaces the committed one) and runs the node with it.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
from physpose.nodes.trajectories import TrajectoriesNode

from physpose.interfaces import ns_from_time
from physpose.node import Context, MultiThreadedExecutor, Node, NodeOptions
from physpose.qos import DEFAULT
from physpose.trajectories.bags import agents_msg
from physpose.trajectories.forecaster import AgentFormerForecaster, ConstantVelocity, Forecaster, model_path


def walkers(n: int, rng: np.random.Generator) -> np.ndarray:
    start = rng.uniform(-8, 8, (n, 2))
    v = rng.normal(0, 0.5, (n, 2))
    return start[:, None] + np.arange(8)[None, :, None] * v[:, None]


def time_forecast(f: Forecaster, n: int, repeats: int) -> float:
    past = walkers(n, np.random.default_rng(n))
    f.forecast(past)  # warm-up
    start = time.perf_counter()
    for i in range(repeats):
        f.forecast(past, seed=i)
    return (time.perf_counter() - start) / repeats * 1e3


class Feeder(Node):
    """Publishes n walkers' positions on /agents at 30 Hz, and counts the node's output."""

    def __init__(self, n: int, options: NodeOptions) -> None:
        super().__init__("feeder", options)
        self.pub = self.create_publisher("physpose_msgs/msg/AgentTrajectories", "/agents", DEFAULT)
        self.create_subscription("physpose_msgs/msg/AgentTrajectories", "/trajectories", self._on_out, DEFAULT)
        rng = np.random.default_rng(0)
        self.pos, self.vel = rng.uniform(-8, 8, (n, 2)), rng.normal(0, 1.0, (n, 2))
        self.arrivals: list[float] = []
        self.new_forecasts: list[float] = []  # arrival times of messages with a new forecast_stamp
        self.forecast_stamps: list[int] = []  # those stamps (ns): when, on the stream, each forecast was made
        self._last_stamp: int | None = None
        self.create_timer(1 / 30, self._tick)

    def _tick(self) -> None:
        self.pos = self.pos + self.vel / 30
        self.pub.publish(agents_msg(self.now_ns(), list(range(len(self.pos))), self.pos))

    def _on_out(self, msg: Any) -> None:
        now = time.perf_counter()
        self.arrivals.append(now)
        stamp = ns_from_time(msg.forecast_stamp)
        if stamp != self._last_stamp:
            self._last_stamp = stamp
            self.new_forecasts.append(now)
            self.forecast_stamps.append(stamp)


def node_rate(kind: str, fold: str, n: int, seconds: float, threads: int, models: str = "") -> str:
    context = Context()
    node = TrajectoriesNode(
        NodeOptions(
            context=context,
            remappings=["agents:=/agents", "trajectories:=/trajectories"],
            parameter_overrides={"forecaster": kind, "fold": fold, "threads": threads, "models": models},
        )
    )
    feeder = Feeder(n, NodeOptions(context=context))
    ex = MultiThreadedExecutor()
    ex.add_node(node)
    ex.add_node(feeder)
    import threading

    thread = threading.Thread(target=ex.spin, daemon=True)
    thread.start()
    time.sleep(seconds)
    ex.shutdown()
    thread.join(2)
    a = np.array(feeder.arrivals[5:])
    gaps = np.diff(a) * 1e3 if len(a) > 1 else np.array([np.nan])
    rate = (len(a) - 1) / (a[-1] - a[0]) if len(a) > 1 else 0.0
    comp = np.array(node.compute_s) * 1e3
    # steady state, from the first forecast on, on the stream's clock (the forecasts' stamps: arrival times
    # add each forecast's own compute time, which varies)
    f = np.array(feeder.forecast_stamps[1:], dtype=np.float64) / 1e9
    recompute = (len(f) - 1) / (f[-1] - f[0]) if len(f) > 1 else 0.0
    return (
        f"{kind}, {n} agents: output {rate:.1f} Hz, gap p50 {np.median(gaps):.1f} ms, max {gaps.max():.1f} ms; "
        f"{node.forecasts} forecasts, {recompute:.2f}/s after the first, compute p50 {np.median(comp):.1f} ms"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fold", default="zara1", help="fold whose AgentFormer model is timed")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--node-seconds", type=float, default=5.0, help="0 skips the node run")
    p.add_argument("--models", default="", help="a folder with another <fold>.onnx to time beside the package's")
    a = p.parse_args()
    forecasters: dict[str, Forecaster] = {"constant velocity + heading noise": ConstantVelocity(20)}
    paths = {"": model_path(a.fold)}
    if a.models:
        paths[f" ({a.models})"] = model_path(a.fold, Path(a.models))
    for where, path in paths.items():
        if not path.is_file():
            continue
        for threads in (1, 2):
            for group in (0, 16):
                label = "one group" if group == 0 else f"groups of <= {group}"
                forecasters[f"AgentFormer {a.fold}{where}, {threads} thread(s), {label}"] = AgentFormerForecaster(
                    path, threads, group
                )
    path = paths[f" ({a.models})"] if a.models else paths[""]
    print("| forecaster (K=20, 12 steps) | 5 agents | 20 agents | 50 agents |")
    print("|---|---|---|---|")
    for name, f in forecasters.items():
        cells = [f"{time_forecast(f, n, a.repeats):.1f} ms" for n in (5, 20, 50)]
        print(f"| {name} | " + " | ".join(cells) + " |")
    if a.node_seconds > 0:
        kind = "agentformer" if path.is_file() else "cv_noise"
        for n in (5, 20, 50):
            print(node_rate(kind, a.fold, n, a.node_seconds, threads=1, models=a.models))


if __name__ == "__main__":
    main()
