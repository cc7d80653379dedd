"""`physpose view`: a bag's HumanPose stream as an MP4 or a PNG contact sheet, or a Rerun recording."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from physpose.cli import CliError

__all__ = ["add_parser"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser("view", help="render a bag's poses to MP4 / PNG contact sheet, or log to Rerun")
    parser.add_argument("bag", help="bag with a physpose_msgs/HumanPose topic")
    parser.add_argument("-o", "--output", help="out.mp4 or sheet.png (or .rrd with --rerun)")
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
        "--rerun", action="store_true", help="write a Rerun recording (.rrd, default BAG.rrd); needs physpose[view]"
    )
    parser.set_defaults(func=_view)


def _view(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported
    from physpose.sim.render import RenderError
    from physpose.viewer.video import ViewError, ViewOptions, read_bag, write_mp4, write_sheet

    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError as err:
        raise CliError(f"--size must be WxH, not {args.size!r}") from err
    out = Path(args.output) if args.output else None
    if args.rerun:
        out = out or Path(args.bag).with_suffix(".rrd")
    elif out is None or out.suffix.lower() not in (".mp4", ".png"):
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
        frames, cam = read_bag(args.bag, opts)
        if args.rerun:
            from physpose.viewer.rerun_log import log_to_rerun

            log_to_rerun(frames, out, cam)
            print(f"{out}: Rerun recording of {len(frames)} poses (open with: rerun {out})")
        elif out.suffix.lower() == ".mp4":
            n = write_mp4(frames, out, opts)
            print(f"{out}: {n} frames")
        else:
            n = write_sheet(frames, out, opts)
            print(f"{out}: contact sheet of {n} frames")
    except (ViewError, RenderError) as err:
        raise CliError(str(err)) from err
    return 0
