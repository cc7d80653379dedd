"""Where the time of ego-pose estimation goes, at 30 Hz on this machine, and the frame-to-pose latency.

The pipeline of launch/ego.launch.yaml in one process, on wall time: the player replays the bag's head
camera at its rate, image_decoder -> optical_flow -> ego_pose (MuJoCo in process, forecasting on a worker
thread every 0.3 s), one thread per node. Per frame: the flow (decode excluded), the encoder (CNN + LSTM
step), the policy, the simulation (15 substeps at 450 Hz, meta-PD), the value, the publish; latency is
from the compressed image's arrival to the pose's; CPU is the share of the two cores taken by the process
and the forecast process (its start included).
Rows: the policy mode with forecasting off (the baseline), forecasting on a thread of the node's process,
in a process of its own; PoseReg (no physics); PoseReg tracked physically (the body tracker's time in the
simulation column) without forecasts, and with its learned forecast followed physically on the worker
thread (the node's default since 2026-12-25). Prints a table.

    python benchmarks/ego.py [--bag recordings/demo_walk.mcap] [--seconds 20]
"""

from __future__ import annotations

import argparse
import os
import resource
import time
from typing import Any

import numpy as np
from physpose.nodes.bag_nodes import Player
from physpose.nodes.camera import ImageDecoder
from physpose.nodes.ego_pose import EgoPoseNode
from physpose.nodes.optical_flow import OpticalFlowNode

from physpose.interfaces import ns_from_time
from physpose.node import Context, MultiThreadedExecutor, Node, NodeOptions
from physpose.qos import DEFAULT, SENSOR_DATA
from physpose.resources import share_dir


class Stopwatch(Node):
    """Wall arrival times of frames and poses, by stamp."""

    def __init__(self, options: NodeOptions) -> None:
        super().__init__("stopwatch", options)
        self.frames: dict[int, float] = {}
        self.poses: dict[int, float] = {}
        self.create_subscription(
            "sensor_msgs/msg/CompressedImage", "/ego/image_raw/compressed", self._frame, SENSOR_DATA
        )
        self.create_subscription("physpose_msgs/msg/HumanPose", "/ego_pose", self._pose, DEFAULT)

    def _frame(self, msg: Any) -> None:
        self.frames[ns_from_time(msg.header.stamp)] = time.perf_counter()

    def _pose(self, msg: Any) -> None:
        self.poses[ns_from_time(msg.header.stamp)] = time.perf_counter()


def run(bag: str, seconds: float, params: dict[str, Any]) -> dict[str, Any]:
    ctx = Context()

    def opts(name: str, remaps: list[str], **p: Any) -> NodeOptions:
        return NodeOptions(context=ctx, name=name, remappings=remaps, parameter_overrides=p)

    player = Player(opts("player", [], bag=[bag], topics=["/ego/image_raw/compressed"]))
    decoder = ImageDecoder(
        opts("image_decoder", ["image_raw/compressed:=/ego/image_raw/compressed", "image:=/ego/image"])
    )
    flow = OpticalFlowNode(opts("optical_flow", ["image:=/ego/image", "optical_flow:=/ego/optical_flow"], report_s=0.0))
    ego = EgoPoseNode(
        opts("ego_pose", ["optical_flow:=/ego/optical_flow", "ego_pose:=/ego_pose"], report_s=0.0, **params)
    )
    watch = Stopwatch(NodeOptions(context=ctx))
    ex = MultiThreadedExecutor()
    for n in (watch, ego, flow, decoder, player):
        ex.add_node(n)
    cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    import threading

    thread = threading.Thread(target=ex.spin, daemon=True)
    thread.start()
    time.sleep(seconds)
    ex.shutdown()
    thread.join(timeout=10)
    cpu1, wall1 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    ego.destroy_node()  # ends the forecast process, whose time then counts as a child's
    kids1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime) / (wall1 - wall0)
    cpu += (kids1.ru_utime + kids1.ru_stime - kids0.ru_utime - kids0.ru_stime) / (wall1 - wall0)
    lat = np.array([1e3 * (t - watch.frames[s]) for s, t in watch.poses.items() if s in watch.frames])
    times = ego.estimator.times
    return {
        "rate": len(watch.poses) / (wall1 - wall0),
        "latency": lat,
        "flow": np.asarray(flow.frame_s) * 1e3,
        "encoder": np.asarray(times.encoder) * 1e3,
        "policy": np.asarray(times.policy) * 1e3,
        "simulation": np.asarray(times.simulation) * 1e3,
        "value": np.asarray(times.value) * 1e3,
        "publish": np.asarray(ego.publish_s) * 1e3,
        "forecast": ego.seconds["forecast"] / max(ego.forecasts, 1) * 1e3,
        "forecasts": ego.forecasts / (wall1 - wall0),
        "cpu": 100 * cpu / (os.cpu_count() or 1),
    }


def fmt(x: np.ndarray) -> str:
    return f"{np.median(x):.2f} / {np.percentile(x, 99):.2f}" if len(x) else "-"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bag", default=str(share_dir() / "recordings" / "demo_walk.mcap"), help="head-camera bag")
    parser.add_argument("--seconds", type=float, default=20.0, help="wall seconds per row")
    args = parser.parse_args()
    rows: dict[str, dict[str, Any]] = {
        "policy, forecasting off (baseline)": {"mode": "policy", "forecast": False},
        "policy, forecasting on a thread": {"mode": "policy", "forecast": True},
        "policy, forecasting in its own process": {"mode": "policy", "forecast": True, "forecast_process": True},
        "PoseReg (no physics)": {"mode": "posereg", "forecast": False},
        "PoseReg tracked physically, forecasting off": {"mode": "tracked", "forecast": False},
        "tracked, learned forecast followed physically on a thread (default)": {"mode": "tracked", "forecast": True},
    }
    results = {name: run(args.bag, args.seconds, p) for name, p in rows.items()}
    base = results["policy, forecasting off (baseline)"]
    print(f"{args.bag}, {args.seconds:.0f} s per row, {os.cpu_count()} cores; ms per frame, median / p99")
    print(
        "| row | poses/s | flow | encoder | policy | simulation | value | publish | forecast (ms each, /s) "
        "| frame-to-pose p50 / p99 (ms) | p99 vs baseline | CPU % of all cores |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for name, r in results.items():
        ratio = np.percentile(r["latency"], 99) / np.percentile(base["latency"], 99) if len(r["latency"]) else np.nan
        fc = f"{r['forecast']:.0f}, {r['forecasts']:.1f}/s" if r["forecasts"] else "-"
        print(
            f"| {name} | {r['rate']:.1f} | {fmt(r['flow'])} | {fmt(r['encoder'])} | {fmt(r['policy'])} "
            f"| {fmt(r['simulation'])} | {fmt(r['value'])} | {fmt(r['publish'])} | {fc} | {fmt(r['latency'])} "
            f"| {ratio:.2f} | {r['cpu']:.0f} |"
        )


if __name__ == "__main__":
    main()
