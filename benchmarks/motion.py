"""Cost of body-motion forecasts (models/motion) and what the motion_forecast node holds for 1 and 5 people.

1. One forecast (one person: the past's normalisation, the networks, DSF's greedy MAP, back to the world),
   per sampler, median / p99 ms over `--repeat` forecasts of val windows, one onnxruntime thread.
2. The node, fed HumanPoses of N people at 30 Hz of wall time for `--seconds` (each person a walk of the
   demo bag shifted sideways), forecasting every `--period-s` per person on its worker thread: the
   recomputations per second it achieved per person (the asked rate is 1 / period_s), the output rate, and
   the ms each input callback took (where the output would stall: it never waits for a forecast).

    .venv/bin/python benchmarks/motion.py [--people 1 5] [--period-s 0.1] [--seconds 6] [--repeat 200]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from physpose.bag import BagReader
from physpose.forecasting.forecaster import SAMPLERS, MotionForecaster
from physpose.forecasting.windows import load_windows
from physpose.interfaces import deserialize, header, msg_class, ns_from_time
from physpose.node import Context, NodeOptions
from physpose.resources import share_dir
from physpose.testing import NodeRig


def forecast_costs(repeat: int) -> None:
    w = load_windows("val", stride=10)
    rows = np.random.default_rng(0).choice(len(w), size=min(repeat, len(w)), replace=True)
    print("| sampler | K | ms per forecast p50 | p99 |\n|---|---|---|---|")
    for sampler in SAMPLERS:
        f = MotionForecaster(sampler=sampler)
        times = []
        for r in rows:
            s, a = w.index[r]
            pos = w.positions[s][a : a + f.past_frames]
            heading = float(w.yaws[s][a + f.past_frames - 1])
            t0 = time.perf_counter()
            f.forecast(pos, heading, np.random.default_rng(int(r)))
            times.append(1e3 * (time.perf_counter() - t0))
        v = np.asarray(times[5:])
        print(f"| {sampler} | {f.k} | {np.median(v):.2f} | {np.percentile(v, 99):.2f} |")


def node_rates(people: list[int], period_s: float, seconds: float) -> None:
    from physpose.nodes.motion_forecast import MotionForecastNode

    with BagReader(share_dir() / "recordings" / "demo_walk.mcap") as r:
        truth = [deserialize(m.data, "physpose_msgs/msg/HumanPose") for m in r.messages(["/human_pose"])]
    many = msg_class("physpose_msgs/msg/HumanPoses")
    asked = f"{period_s} s per person (asked: {1 / period_s:.1f}/s)"
    print(f"\nmotion_forecast at 30 Hz input, forecasts every {asked}:\n")
    print("| people | forecasts/s per person | outputs/s | callback ms p50 | p99 | ms per forecast p50 |")
    print("|---|---|---|---|---|---|")
    for n in people:
        params = {"period_s": period_s, "report_s": 0.0, "background": True}
        node = MotionForecastNode(NodeOptions(context=Context(), parameter_overrides=params))
        rig = NodeRig(
            node,
            inputs={"/body_poses": "physpose_msgs/msg/HumanPoses"},
            outputs={"/pose_forecasts": "physpose_msgs/msg/PoseForecasts"},
        )
        frames = int(seconds * 30)
        callback = []
        start = time.perf_counter()
        for i in range(frames):
            due = start + i / 30.0
            while time.perf_counter() < due:
                time.sleep(0.0005)
            m = truth[i % len(truth)]  # every person the same walk (the cost does not depend on where)
            stamp = ns_from_time(m.header.stamp) + (i // len(truth)) * 21 * 10**9  # a new lap: a gap
            msg = many(header=header(stamp, "ground"), ids=np.arange(n, dtype=np.uint32), poses=[m] * n)
            t0 = time.perf_counter()
            rig.send(msg, "/body_poses")
            callback.append(1e3 * (time.perf_counter() - t0))
        wall = time.perf_counter() - start
        c = np.asarray(callback[30:])
        ms = 1e3 * float(np.median(node.forecast_s)) if node.forecast_s else float("nan")
        print(
            f"| {n} | {node.forecasts / n / wall:.1f} | {len(rig.received['/pose_forecasts']) / wall:.1f} | "
            f"{np.median(c):.2f} | {np.percentile(c, 99):.2f} | {ms:.2f} |"
        )
        node.destroy_node()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--people", type=int, nargs="+", default=[1, 5])
    ap.add_argument("--period-s", type=float, default=0.1, help="the node's period_s (seconds between forecasts)")
    ap.add_argument("--seconds", type=float, default=6.0, help="seconds of 30 Hz input per row")
    ap.add_argument("--repeat", type=int, default=200, help="forecasts per sampler in the first table")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity") and len(os.sched_getaffinity(0)) > 2:
        os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:2])
    print(f"cores: {len(os.sched_getaffinity(0))}\n")
    forecast_costs(args.repeat)
    node_rates(args.people, args.period_s, args.seconds)


if __name__ == "__main__":
    main()
