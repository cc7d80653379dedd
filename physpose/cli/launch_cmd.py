"""`physpose launch FILE name:=value ...`: start a YAML launch file and supervise its processes."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from physpose.cli import CliError
from physpose.cli.common import add_zenoh_arguments, int_at_least, zenoh_settings
from physpose.launch import (
    DEFAULT_MAX_PROCESSES,
    LaunchError,
    declared_arguments,
    parse_cli_arguments,
    parse_launch_file,
    run_launch,
)
from physpose.resources import share_dir

EPILOG = """\
launch file actions (ROS 2 launch YAML; `container` is the physpose way to compose nodes):
  arg                 name, default, description          (set from the command line: name:=value)
  let                 name, value
  node                pkg, exec, name, namespace, param, remap, env, output (screen|log|both),
                      respawn, respawn_delay, respawn_delay_max, respawn_burst, respawn_interval,
                      respawn_max_retries, required (or on_exit: shutdown), sigterm_timeout, if, unless
  container           name, composable_node: [node keys: pkg, exec, name, namespace, param, remap,
                      if, unless], and the process keys of node
  group               a list of actions, or: children, namespace, scoped, forwarding, keep, if, unless
  push_ros_namespace  namespace
  include             file (relative to the including file), arg: [{name, value}], if, unless
  param entries       {name, value} | {name, param: [...]} (nested, dotted names) | {from: FILE}
substitutions: $(var NAME) $(env NAME [DEFAULT]) $(optenv NAME [DEFAULT]) $(find-pkg-share physpose)
               $(dirname) $(filename)
respawn: the n-th restart in a row waits respawn_delay * 2^(n-1) s (default 0.1), at most
  respawn_delay_max (default 10); a run lasting respawn_interval s (default 10) resets the doubling; a
  process started respawn_burst times (default 5) within respawn_interval s is given up (exit code 1),
  as is one restarted respawn_max_retries times (default -1: no limit)
env: variables that change what code a child loads (PYTHON* but for a few, LD_*, DYLD_*, HOME,
  GCONV_PATH, OPENSSL_CONF/ENGINES/MODULES, PHYSPOSE_ZENOH_CONFIG) need --allow-loader-env
"""


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "launch",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        help="start the nodes of a YAML launch file",
        description="Start the nodes and containers of a YAML launch file (ROS 2 launch YAML syntax) and "
        "supervise them until they exit or Ctrl-C. The file is checked completely before anything starts. "
        "Exit code: 0 when nothing failed, 1 when a process failed, 2 for an invalid launch file.",
    )
    p.add_argument("file", help="launch file: a path, or a file name in the package's launch/ folder")
    # argparse cannot mix positionals and options after a `*` positional, so the rest is parsed in _run
    p.add_argument("rest", nargs=argparse.REMAINDER, metavar="NAME:=VALUE", help="launch arguments")
    _add_options(p)
    p.set_defaults(func=_run)


def _add_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--show-args", action="store_true", help="list the file's arguments and exit")
    p.add_argument("--print", action="store_true", help="print the resolved graph without starting it")
    p.add_argument(
        "--sigterm-timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds a process has to stop after SIGTERM before SIGKILL (default 5; per process: sigterm_timeout)",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="shut the launch down in order after S seconds (exit 0 if nothing failed)",
    )
    p.add_argument(
        "--max-processes",
        type=int_at_least(1),
        default=DEFAULT_MAX_PROCESSES,
        metavar="N",
        help=f"refuse a launch that would start more than N processes (default {DEFAULT_MAX_PROCESSES})",
    )
    p.add_argument(
        "--allow-loader-env",
        action="store_true",
        help="let the file's env entries set variables that change what code a child loads "
        "(PYTHONPATH, LD_PRELOAD, ...); without it they are an error",
    )
    p.add_argument(
        "--log-dir",
        type=Path,
        help="where processes with output: log or both write NAME.log "
        "(default $PHYSPOSE_LOG_DIR or ~/.physpose/log, in a folder per launch)",
    )
    add_zenoh_arguments(p)


def _parse_rest(args: argparse.Namespace) -> list[str]:
    """Options given after FILE, and the NAME:=VALUE arguments, in any order."""
    inner = argparse.ArgumentParser(prog="physpose launch FILE", add_help=False)
    inner.add_argument("arguments", nargs="*")
    _add_options(inner)
    defaults = {a.dest: a.default for a in inner._actions if a.dest != "arguments"}
    given = {k: v for k, v in vars(args).items() if k in defaults and v != defaults[k]}
    parsed, unknown = inner.parse_known_intermixed_args(args.rest)
    if unknown:
        raise CliError(f"unrecognized arguments: {' '.join(unknown)}")
    for key in defaults:
        setattr(args, key, given.get(key, getattr(parsed, key)))
    return list(parsed.arguments)


def find_launch_file(name: str) -> Path:
    """A path as given, else the file of that name in the package's launch/ folder."""
    path = Path(name)
    if path.is_file():
        return path
    try:
        packaged = share_dir() / "launch" / name
    except FileNotFoundError:
        packaged = None
    if packaged is not None and packaged.is_file():
        return packaged
    raise CliError(f"no such launch file: {name}")


def _log_dir(args: argparse.Namespace) -> Path:
    if args.log_dir is not None:
        return Path(args.log_dir)
    base = Path(os.environ.get("PHYSPOSE_LOG_DIR") or Path.home() / ".physpose" / "log")
    return base / f"{time.strftime('%Y-%m-%d-%H-%M-%S')}-{os.getpid()}"


def _show_args(path: Path) -> str:
    arguments = declared_arguments(path)
    if not arguments:
        return "No arguments."
    lines = ["Arguments (pass arguments as '<name>:=<value>'):"]
    for arg in arguments:
        lines.append(f"    '{arg.name}':")
        lines.append(f"        {arg.description or 'no description given'}")
        lines.append("        (required)" if arg.default is None else f"        (default: '{arg.default}')")
    return "\n".join(lines)


def _run(args: argparse.Namespace) -> int:
    arguments = _parse_rest(args)
    path = find_launch_file(args.file)
    try:
        if args.show_args:
            print(_show_args(path))
            return 0
        description = parse_launch_file(
            path,
            parse_cli_arguments(arguments),
            max_processes=args.max_processes,
            allow_loader_env=args.allow_loader_env,
        )
        if args.print:
            print(description.describe())
            return 0
        return run_launch(
            description,
            zenoh_settings(args),
            log_dir=_log_dir(args),
            sigterm_timeout=args.sigterm_timeout,
            duration=args.duration,
        )
    except LaunchError as err:
        raise CliError(str(err)) from err
