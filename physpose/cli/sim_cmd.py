"""`physpose sim generate`: synthetic egocentric and third-person video of the humanoid, as an MCAP bag."""

from __future__ import annotations

import argparse
import os

from physpose.cli import CliError

__all__ = ["add_parser"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser("sim", help="synthetic data: render the physically tracked humanoid into bags")
    sub = parser.add_subparsers(dest="sim_command", metavar="SUBCOMMAND")
    gen = sub.add_parser(
        "generate",
        help="track a motion with the expert, render ego/third-person cameras, write an MCAP bag (+ .npz arrays)",
    )
    gen.add_argument("--motion", required=True, help="clip file (.txt/.json DeepMimic, .npz AMP) or clip name")
    gen.add_argument(
        "--camera",
        action="append",
        choices=("ego", "third"),
        help="camera kind to render (repeat for both; default both)",
    )
    gen.add_argument("--third-cameras", type=int, default=1, help="number of fixed third-person cameras (cam0..)")
    gen.add_argument("--seconds", type=float, default=10.0, help="seconds of sim time (looping clips repeat)")
    gen.add_argument("--seed", type=int, default=0, help="seed of the scene's textures, lights and cameras")
    gen.add_argument("--size", default="320x240", help="render size WxH")
    gen.add_argument("--format", default="jpeg", choices=("jpeg", "png", "raw"), help="image encoding")
    gen.add_argument("--quality", type=int, default=80, help="JPEG quality 1-100")
    gen.add_argument("--no-arrays", action="store_true", help="do not write the training arrays (.npz beside)")
    gen.add_argument(
        "--flow",
        action="store_true",
        help="also compute the ego camera's optical flow into the arrays, as the optical_flow node would",
    )
    gen.add_argument("--data", help="data folder for clip names (default $PHYSPOSE_DATA or ../shared/data)")
    gen.add_argument("--overwrite", action="store_true", help="replace an existing output bag")
    gen.add_argument("-o", "--output", required=True, help="output bag (.mcap)")
    gen.set_defaults(func=_generate)

    def usage(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    parser.set_defaults(func=usage)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        raise CliError(f"--size must be WxH (e.g. 320x240), not {text!r}") from err
    return w, h


def _generate(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported
    from physpose.bag import BagError
    from physpose.sim.generate import GenerateOptions, SimError, generate
    from physpose.sim.render import RenderError

    width, height = _size(args.size)
    cameras = tuple(dict.fromkeys(args.camera or ("ego", "third")))
    opts = GenerateOptions(
        motion=args.motion,
        cameras=cameras,
        seconds=args.seconds,
        seed=args.seed,
        width=width,
        height=height,
        third_cameras=args.third_cameras,
        image_format=args.format,
        jpeg_quality=args.quality,
        arrays=not args.no_arrays,
        flow=args.flow,
        data=args.data,
        overwrite=args.overwrite,
    )
    try:
        r = generate(opts, args.output)
    except (SimError, RenderError, BagError) as err:
        raise CliError(str(err)) from err
    size_mb = os.path.getsize(r.bag) / 1e6
    print(
        f"{r.bag}: {r.frames} steps ({r.sim_s:.2f} s sim), {r.rendered_frames} frames, {size_mb:.1f} MB; "
        f"{r.rendered_frames / r.wall_s:.1f} frames/s overall, {r.render_fps:.1f} rendering only; resets {r.resets}"
    )
    if r.arrays is not None:
        print(f"{r.arrays}: training arrays")
    elif args.flow:
        print("--flow without arrays computes nothing (drop --no-arrays)")
    return 0
