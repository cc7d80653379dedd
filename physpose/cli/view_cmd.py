"""`physpose view`: a bag's HumanPose stream as an MP4 or a PNG contact sheet; or, with --rerun, a bag or the
live graph in Rerun (cameras, keypoints, simulated bodies, forecasts and paths on one timeline)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from physpose.cli import CliError
from physpose.cli.common import add_zenoh_arguments, zenoh_settings

__all__ = ["add_parser"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "view",
        help="render a bag's poses to MP4 / PNG contact sheet, or show a bag or the live graph in Rerun",
        description="physpose view BAG -o out.mp4|sheet.png; physpose view BAG --rerun [-o FILE.rrd|serve|URL]; "
        "physpose view --rerun --live [-o serve|URL|FILE.rrd] [--duration S]",
    )
    parser.add_argument("bag", nargs="?", help="bag with a physpose_msgs/HumanPose topic (none with --live)")
    parser.add_argument(
        "-o",
        "--output",
        help="out.mp4 or sheet.png; with --rerun: FILE.rrd (default BAG.rrd), 'serve' / 'serve:PORT' (a gRPC "
        "server a viewer connects to, the default with --live) or a running viewer's rerun+http://HOST:PORT/relay",
    )
    parser.add_argument("--topic", default="/human_pose", help="HumanPose topic")
    parser.add_argument(
        "--camera", default="auto", help="image beside the pose: cam0, ego, ..., 'none' (default: cam0, else ego)"
    )
    parser.add_argument("--size", default="320x240", help="size of each panel WxH")
    parser.add_argument("--truth", metavar="TOPIC", help="HumanPose topic of ground truth, a third panel (/human_pose)")
    parser.add_argument("--ground", metavar="YAML", help="the camera's ground plane: the estimate drawn on the image")
    parser.add_argument("--every", type=int, default=1, help="MP4: keep every n-th pose")
    parser.add_argument("--tiles", type=int, default=12, help="contact sheet: number of frames")
    parser.add_argument("--columns", type=int, default=4, help="contact sheet: columns")
    parser.add_argument(
        "--rerun", action="store_true", help="show it in Rerun (a recording, a server, a viewer); needs physpose[view]"
    )
    parser.add_argument("--live", action="store_true", help="with --rerun: the running graph (Zenoh) instead of a bag")
    parser.add_argument("--duration", type=float, help="with --live: stop after this many seconds (default: Ctrl-C)")
    parser.add_argument(
        "--topics", default="", help="with --rerun: the topics to show, comma separated (default: all it can draw)"
    )
    add_zenoh_arguments(parser)
    parser.set_defaults(func=_view)


def _rerun_view(args: argparse.Namespace) -> int:
    from physpose.viewer.errors import ViewError
    from physpose.viewer.rerun_log import RerunLogger, log_bag, open_recording, rerun_module

    try:
        rerun_module()
    except ViewError as err:
        raise CliError(str(err)) from err
    topics = [t for t in args.topics.split(",") if t]
    if args.live:
        from physpose.node import NodeSpec, run_nodes

        if args.bag:
            raise CliError("--live shows the running graph: give no bag")
        if args.duration is not None and not args.duration > 0:
            raise CliError(f"--duration must be positive, got {args.duration}")
        sink = args.output or "serve"
        _check_sink(sink)
        spec = NodeSpec(exec="rerun_view", parameters={"sink": sink, "topics": topics})
        return run_nodes([spec], zenoh_settings(args), duration_s=args.duration)
    if not args.bag:
        raise CliError("give a bag, or --live for the running graph")
    if not Path(args.bag).exists():
        raise CliError(f"bag {args.bag} does not exist")
    sink = args.output or str(Path(args.bag).with_suffix(".rrd"))
    _check_sink(sink)
    try:
        rec, where = open_recording(sink)
        try:
            counts = log_bag(args.bag, RerunLogger(rec), topics or None)
        finally:
            rec.disconnect()
    except ViewError as err:
        raise CliError(str(err)) from err
    shown = ", ".join(f"{t} {n}" for t, n in sorted(counts.items()))
    print(f"{where}: Rerun recording of {sum(counts.values())} messages ({shown})")
    if where.endswith(".rrd"):
        print(f"open with: rerun {where}")
    return 0


def _check_sink(sink: str) -> None:
    if not (
        sink == "serve"
        or sink.startswith(("serve:", "rerun://", "rerun+http://", "rerun+https://"))
        or sink.endswith(".rrd")
    ):
        raise CliError(f"-o {sink!r}: with --rerun give FILE.rrd, 'serve', 'serve:PORT' or a rerun+http:// URL")


def _view(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported
    import physpose.viewer  # noqa: F401  (before mujoco: quiets PyOpenGL's OpenGL_accelerate line)
    from physpose.sim.render import RenderError
    from physpose.viewer.video import ViewError, ViewOptions, read_bag, write_mp4, write_sheet

    if args.rerun:
        return _rerun_view(args)
    if args.live:
        raise CliError("--live needs --rerun")
    if not args.bag:
        raise CliError("give a bag")
    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError as err:
        raise CliError(f"--size must be WxH, not {args.size!r}") from err
    out = Path(args.output) if args.output else None
    if out is None or out.suffix.lower() not in (".mp4", ".png"):
        raise CliError("-o must name an .mp4 video or a .png contact sheet (or pass --rerun)")
    opts = ViewOptions(
        pose_topic=args.topic,
        camera=None if args.camera == "none" else args.camera,
        width=width,
        height=height,
        every=args.every,
        tiles=args.tiles,
        columns=args.columns,
        truth_topic=args.truth,
        ground=args.ground,
    )
    if not Path(args.bag).exists():
        raise CliError(f"bag {args.bag} does not exist")
    try:
        frames, _ = read_bag(args.bag, opts)
        if out.suffix.lower() == ".mp4":
            n = write_mp4(frames, out, opts)
            print(f"{out}: {n} frames")
        else:
            n = write_sheet(frames, out, opts)
            print(f"{out}: contact sheet of {n} frames")
    except (ViewError, RenderError) as err:
        raise CliError(str(err)) from err
    return 0
