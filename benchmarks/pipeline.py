"""The whole graph (launch/physpose.launch.yaml) on the demo bag: every output's rate and frame-to-output
latency, CPU % per process, fail-safe resets and error, for the whole mission and for each half alone
(the baselines, in the same run), from the summary node's medians (nodes/summary.py, which reads every
node's /diagnostics).

    .venv/bin/python benchmarks/pipeline.py [--seconds 20] [--configs whole ego body people]

Each configuration is a fresh `physpose launch` of `--seconds` (counted once every node is up) on this
machine's cores; the table's values are medians over the run's one-second summaries (resets: the last).

With `--video`, the graph on real footage instead (issue 24): the main launch with cam0 from the video file
(`cam0_live:=true`, looped, played at `--fps`, resized to each of `--sizes`), a guessed camera (`--hfov`,
`--cam-height`, `--pitch`, as `physpose calibrate intrinsics --fov` and `calibrate ground --height --pitch`
write them) and, for each of `--people`, landmarks for that many of the tallest (`max_people`) and a
simulated body for the `--bodies` nearest of them: per run the keypoints' rate, people per frame and how
often the person detector's people were merged (its thread runs below the frames' priority: on a busy
machine it runs less often than every 3rd frame), body_pose's rate, latency and bodies per frame, the
trajectories' rate and the CPU in all.

    .venv/bin/python benchmarks/pipeline.py --video [FILE] [--sizes 640x480 1280x720] [--people 1 3 5 10]
        [--bodies 3] [--fps 30] [--seconds 20]

FILE defaults to TUD-Stadtmitte (real, 640x480, up to 8 people; ../shared/data/real/tud, --data DIR).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from physpose.nodes.summary import read_medians

from physpose.resources import data_dir, share_dir

CONFIGS = {
    "whole": [],
    "ego": ["body:=false", "people:=false"],
    "body": ["ego:=false", "people:=false"],
    "people": ["ego:=false"],  # body + people: trajectories need the third-person half
}
OUTPUTS = (
    "ego_pose",
    "body_pose",
    "/pose_forecast",
    "/trajectories",
    "/decision",
    "/perception/object_recognition/objects",
    "/humans/bodies/tracked",
)


def run(config: str, seconds: float, args: list[str] | None = None) -> dict[str, dict[str, float]]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "summary.json"
        cmd = [
            sys.executable,
            "-m",
            "physpose",
            "launch",
            str(share_dir() / "launch" / "physpose.launch.yaml"),
            "--duration",
            str(seconds),
            f"summary_json:={out}",
            *(CONFIGS[config] if args is None else args),
        ]
        started = time.monotonic()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 180)
        if proc.returncode != 0 or not out.is_file():
            sys.exit(f"{config}: launch failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
        medians: dict[str, dict[str, float]] = read_medians(out)
        print(f"{config}: {time.monotonic() - started:.0f} s", file=sys.stderr, flush=True)
        return medians


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"{text!r}: a size is WIDTHxHEIGHT, e.g. 640x480") from err
    if w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: width and height must be positive")
    return w, h


def real_video(a: argparse.Namespace) -> None:
    """The graph on a real video at each size and number of people (see the module's doc)."""
    from physpose.calibration.camera_info import write_camera_info
    from physpose.calibration.ground import ground_from_height_pitch, write_ground
    from physpose.calibration.people import intrinsics_from_fov

    video = Path(a.video) if a.video else data_dir(a.data) / "real" / "tud" / "TUD-Stadtmitte" / "TUD-Stadtmitte.mp4"
    if not video.is_file():
        sys.exit(f"{video}: no such video")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        ground = write_ground(ground_from_height_pitch(a.cam_height, a.pitch), Path(tmp) / "ground.yaml")
        for w, h in a.sizes:
            info = write_camera_info(intrinsics_from_fov(w, h, a.hfov), Path(tmp) / f"cam0_{w}x{h}.yaml")
            for n in a.people:
                bodies = min(a.bodies, n)
                args = [
                    "cam0_live:=true",
                    f"video:={video}",
                    "video_loop:=true",
                    f"video_fps:={a.fps}",
                    f"width:={w}",
                    f"height:={h}",
                    f"camera_info:={info}",
                    f"ground:={ground}",
                    f"max_people:={n}",
                    f"bodies:={bodies}",
                ]
                r = run(f"{w}x{h}, {n} people", a.seconds, args)
                kp, body = r.get("node /keypoints", {}), r.get("node /body_pose", {})
                pose = r.get("body_pose", {})
                procs = sum(v["cpu %"] for k, v in r.items() if k.startswith("process "))
                rows.append(
                    [
                        f"{w}x{h}",
                        n,
                        r.get("/cam0/detections", {}).get("rate Hz", ""),
                        kp.get("people per frame", ""),
                        kp.get("with keypoints per frame", ""),
                        kp.get("detector runs per frame", ""),
                        bodies,
                        pose.get("rate Hz", ""),
                        body.get("bodies per frame", ""),
                        pose.get("latency p50 ms", ""),
                        pose.get("latency p99 ms", ""),
                        r.get("/trajectories", {}).get("rate Hz", ""),
                        f"{procs:.0f}",
                    ]
                )
    print(
        f"\n{video.name} at {a.fps:g} frames/s (looped), camera guessed (hfov {a.hfov:g} deg, {a.cam_height:g} m,"
        f" pitch {a.pitch:g} deg), {a.seconds:g} s a run, {os.cpu_count()} cores; medians of the one-second"
        " summaries:\n"
    )
    print(
        "| size | max_people | keypoints Hz | people per frame | with keypoints per frame | detector runs per frame |"
        " bodies | body_pose Hz | bodies per frame | frame-to-pose p50 ms | p99 ms | /trajectories Hz | CPU % in all |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(str(c) for c in row) + " |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seconds", type=float, default=20.0, help="seconds of each launch once every node is up")
    p.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS), help="graphs to run")
    p.add_argument(
        "--video",
        nargs="?",
        const="",
        default=None,
        help="real footage instead of the demo bag (default file: TUD-Stadtmitte)",
    )
    p.add_argument("--data", default=None, help="data directory (default $PHYSPOSE_DATA, else ../shared/data)")
    p.add_argument("--sizes", type=_size, nargs="+", default=[(640, 480), (1280, 720)], help="with --video: WxH each")
    p.add_argument("--people", type=int, nargs="+", default=[1, 3, 5, 10], help="with --video: max_people each")
    p.add_argument("--bodies", type=int, default=3, help="with --video: simulated bodies (the nearest)")
    p.add_argument("--fps", type=float, default=30.0, help="with --video: played at this rate")
    p.add_argument("--hfov", type=float, default=60.0, help="with --video: guessed horizontal field of view, deg")
    p.add_argument("--cam-height", type=float, default=2.0, help="with --video: guessed camera height, m")
    p.add_argument("--pitch", type=float, default=10.0, help="with --video: guessed pitch below the horizon, deg")
    a = p.parse_args()
    if a.video is not None:
        real_video(a)
        return
    results = {c: run(c, a.seconds) for c in a.configs}
    base = {c: r for c, r in results.items() if c != "whole"}
    print("| output | graph | rate Hz | latency p50 ms | p99 ms | fail-safe resets | MPJPE mm | rate vs alone |")
    print("|---|---|---|---|---|---|---|---|")
    for output in OUTPUTS:
        alone = next((r[output]["rate Hz"] for r in base.values() if output in r and "rate Hz" in r[output]), None)
        for config, r in results.items():
            row = r.get(output)
            if not row:
                continue
            ratio = f"{row['rate Hz'] / alone:.2f}" if alone and config == "whole" and "rate Hz" in row else ""
            cells = [
                row.get(k, "") for k in ("rate Hz", "latency p50 ms", "latency p99 ms", "fail-safe resets", "MPJPE mm")
            ]
            print(f"| {output} | {config} | " + " | ".join(str(c) for c in cells) + f" | {ratio} |")
    print("\n| graph | process | CPU % of one core |\n|---|---|---|")
    for config, r in results.items():
        procs = {k: v["cpu %"] for k, v in r.items() if k.startswith("process ")}
        for name, cpu in procs.items():
            print(f"| {config} | {name.removeprefix('process ')} | {cpu:.0f} |")
        print(f"| {config} | all | {sum(procs.values()):.0f} |")
    print(
        "\nWhere the time goes: each node's callbacks (CPU of the thread that runs them, median of the one-second"
        "\nwindows); the rest of a process's CPU is Zenoh, (de)serialisation, and threads of its own.\n"
    )
    print("| graph | node | callback CPU % of one core |\n|---|---|---|")
    for config, r in results.items():
        nodes = sorted(
            (
                (k.removeprefix("node "), v["callback cpu %"])
                for k, v in r.items()
                if k.startswith("node ") and "callback cpu %" in v
            ),
            key=lambda kv: -kv[1],
        )
        for name, cpu in nodes:
            if cpu >= 0.5:
                print(f"| {config} | {name} | {cpu:.1f} |")
        print(f"| {config} | all callbacks | {sum(c for _, c in nodes):.0f} |")
    print(
        "\nEvery thread of each process (CPU % of one core, median; Python threads by name: physpose:<node> runs a"
        "\nnode's callbacks; the others by their kernel names), where a process's CPU goes in all:\n"
    )
    print("| graph | process | thread | CPU % of one core |\n|---|---|---|---|")
    for config, r in results.items():
        for process, values in r.items():
            if not process.startswith("process "):
                continue
            threads = sorted(
                (
                    (k.removeprefix("thread ").removesuffix(" cpu %"), v)
                    for k, v in values.items()
                    if k.startswith("thread ")
                ),
                key=lambda kv: -kv[1],
            )
            for name, cpu in threads:
                if cpu >= 1.0:
                    print(f"| {config} | {process.removeprefix('process ')} | {name} | {cpu:.1f} |")


if __name__ == "__main__":
    main()
