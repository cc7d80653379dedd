"""Entry point of `physpose`: dispatches to the command modules."""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

# numpy's OpenBLAS threads spin while they wait for work: for the nodes' small matrix products they only burn
# CPU (45 % of a core in the ego process on 2 cores, measured with benchmarks/pipeline.py). Set before any
# command imports numpy; launched processes inherit it; a user's own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from physpose.errors import PhysposeError

# Each module defines add_parser(subparsers); the chosen subparser sets `func(args) -> int`.
COMMANDS = [
    "run",
    "launch",
    "topic",
    "node",
    "interface",
    "bag",
    "calibrate",
    "container",
    "router",
    "motion",
    "sim",
    "view",
    "train",
    "eval",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="physpose", description="physpose: real-time human perception nodes")
    parser.add_argument("--log-level", default="INFO", help="logging level (DEBUG, INFO, WARNING, ERROR)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"physpose.cli.{name}_cmd")
        except ModuleNotFoundError as err:
            if err.name != f"physpose.cli.{name}_cmd":
                raise
            continue
        module.add_parser(sub)
    return parser


# Commands that open a bus session (Zenoh, through PyO3) and run its native threads until they end.
BUS_COMMANDS = frozenset({"run", "container", "launch", "topic", "node", "bag", "router"})


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    return _dispatch(parser, parser.parse_args(argv))


def entry() -> None:
    """The `physpose` executable (and `python -m physpose`): main(), then out of the process.

    A command that had a bus session leaves without the interpreter's finalization once its work is done and
    its session closed: a native thread (Zenoh's) that calls back into Python while daemon threads are being
    torn down is killed by a forced unwind, which aborts the process ("FATAL: exception not rethrown",
    SIGABRT), seen in CI at a serial bridge's stop and at `bag record`'s SIGINT.
    """
    parser = build_parser()
    args = parser.parse_args()
    code = _dispatch(parser, args)
    if getattr(args, "command", None) in BUS_COMMANDS:
        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    raise SystemExit(code)


def _dispatch(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.INFO),
        format="[%(levelname)s] [%(name)s] %(message)s",
        stream=sys.stderr,
    )
    # INFO from a library is not for our user: `import mujoco` under MUJOCO_GL=egl (offscreen rendering, as
    # the README sets it) makes PyOpenGL log "No OpenGL_accelerate module loaded" on every command
    logging.getLogger("OpenGL").setLevel(logging.WARNING)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except PhysposeError as err:  # CliError and every package's error: one line, exit 2
        print(f"physpose {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
