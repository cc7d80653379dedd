"""`physpose bag record|play|info|reindex`: MCAP bags (ros2 profile) of a running system."""

from __future__ import annotations

import argparse
import math
import re
import signal
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import replace
from types import FrameType
from typing import Any

from physpose.bag import BagError, Compression, Damage, bag_info, default_output, format_info, reindex
from physpose.bus import BusError
from physpose.cli import CliError
from physpose.cli.common import add_zenoh_arguments, zenoh_settings
from physpose.names import InvalidNameError, parse_remapping
from physpose.node import Context, NodeOptions, ParameterError, SingleThreadedExecutor
from physpose.nodes.bag_nodes import Player, Recorder

_UNITS = {"": 1, "k": 1024, "m": 1024**2, "g": 1024**3, "t": 1024**4}


def _size(text: str) -> int:
    """Bytes from `123`, `64K`, `100M`, `2G` (binary units; an optional trailing `B`/`iB`)."""
    match = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([kmgt]?)(?:i?b)?\s*", text.lower())
    if not match:
        raise argparse.ArgumentTypeError(f"not a size: {text!r} (examples: 1000000, 512K, 100M, 2G)")
    return int(float(match.group(1)) * _UNITS[match.group(2)])


def _positive(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, not {text}")
    return value


def _non_negative(text: str) -> float:
    value = float(text)
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, not {text}")
    return value


def _check_rate(rate: float) -> None:
    """--rate: a finite speed factor > 0 (nan or inf would stop the player's timeline)."""
    if not math.isfinite(rate) or rate <= 0:
        raise CliError(f"--rate must be a finite number > 0, not {rate}")


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "bag",
        help="record, play, inspect and repair bags (MCAP)",
        description="Bags are MCAP files with the ros2 profile: rosbag2, rosbags and Foxglove "
        "read them; rosbag2 .db3 bags and directories play too.",
    )
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    compressions = [c.value for c in Compression]

    rec = verbs.add_parser(
        "record",
        help="record topics into an MCAP bag until Ctrl-C",
        description="Record topics as raw CDR into an MCAP bag. SIGINT or SIGTERM finishes "
        "the file; a bag cut short by SIGKILL is read up to its last chunk and "
        "repaired by `physpose bag reindex`.",
    )
    rec.add_argument("topics", nargs="*", help="topics to record (subscribed when their publisher appears)")
    rec.add_argument("-a", "--all", action="store_true", help="record every topic that has a publisher")
    rec.add_argument("-x", "--exclude", action="append", default=[], metavar="TOPIC", help="topic not to record")
    rec.add_argument("-o", "--output", help="bag file to write (default bag_<date>-<time>.mcap)")
    rec.add_argument("--compression", choices=compressions, default="none", help="chunk compression (default none)")
    rec.add_argument("--chunk-size", type=_size, default=1024 * 1024, metavar="SIZE", help="bytes per chunk (1M)")
    rec.add_argument(
        "--max-bag-size",
        type=_size,
        default=0,
        metavar="SIZE",
        help="start a new file (out_0.mcap, out_1.mcap, ...) after SIZE bytes",
    )
    rec.add_argument(
        "--max-bag-duration",
        type=_non_negative,
        default=0.0,
        metavar="SECONDS",
        help="start a new file after this much recorded time",
    )
    rec.add_argument(
        "--progress",
        type=_non_negative,
        default=0.0,
        metavar="SECONDS",
        help="print 'recorded N messages on T topics' this often, when the count changed (0: never)",
    )
    rec.add_argument(
        "--queue-size",
        type=_size,
        default=512 * 1024**2,
        metavar="SIZE",
        help="memory for messages waiting for the disk; beyond it they are dropped and counted (512M)",
    )
    rec.add_argument("--duration", type=_positive, metavar="SECONDS", help="stop by itself after this long")
    rec.add_argument("--use-sim-time", action="store_true", help="log times from /clock instead of the wall clock")
    add_zenoh_arguments(rec)
    rec.set_defaults(func=_record)

    play = verbs.add_parser(
        "play",
        help="publish a bag's messages on its timeline",
        description="Play a bag: MCAP file(s) of one recording (a split set plays as one), "
        "a rosbag2 .db3 file or a rosbag2 directory.",
    )
    play.add_argument("bag", nargs="+", help="bag file(s) or rosbag2 directory")
    play.add_argument("-r", "--rate", type=float, default=1.0, help="speed factor > 0 (default 1.0)")
    play.add_argument("-l", "--loop", action="store_true", help="start over at the end, until Ctrl-C")
    play.add_argument(
        "--start-offset",
        type=_non_negative,
        default=0.0,
        metavar="SECONDS",
        help="skip the bag's first SECONDS",
    )
    play.add_argument("--topics", nargs="+", default=[], metavar="TOPIC", help="play only these topics")
    play.add_argument(
        "--allow-damaged",
        action="store_true",
        help="exit 0 even when damaged chunks lost messages (they are played as far as they "
        "can be recovered either way, with a warning)",
    )
    play.add_argument(
        "--remap",
        "-m",
        nargs="+",
        action="extend",
        default=[],
        metavar="FROM:=TO",
        help="publish topic FROM as TO",
    )
    play.add_argument(
        "--clock",
        type=_non_negative,
        nargs="?",
        const=40.0,
        default=0.0,
        metavar="HZ",
        help="publish /clock with the bag's time (default 40 Hz when given)",
    )
    play.add_argument(
        "-d",
        "--delay",
        type=_non_negative,
        default=0.0,
        metavar="SECONDS",
        help="wait before the first message",
    )
    play.add_argument(
        "--wait-matching",
        type=_non_negative,
        default=0.0,
        metavar="SECONDS",
        help="wait up to SECONDS for every topic to have a subscriber",
    )
    step = play.add_argument_group(
        "lockstep replay",
        "Feed the bag through the nodes of a launch file, all built in this process on sim time, as fast "
        "as they go: each message waits until every node has finished with the previous one. The same "
        "bag through the same graph gives a byte-identical output bag.",
    )
    step.add_argument("--lockstep", action="store_true", help="replay in lockstep through --graph")
    step.add_argument("--graph", metavar="LAUNCH_FILE", help="launch file whose nodes receive the bag")
    step.add_argument(
        "--graph-arg", action="append", default=[], metavar="NAME:=VALUE", help="an argument of the launch file"
    )
    step.add_argument("-o", "--output", help="bag that records the nodes' outputs")
    step.add_argument(
        "--record",
        nargs="+",
        default=None,
        metavar="TOPIC",
        help="topics to record (default: every topic the nodes publish)",
    )
    step.add_argument("-f", "--overwrite", action="store_true", help="replace the output if it exists")
    add_zenoh_arguments(play)
    play.set_defaults(func=_play)

    info = verbs.add_parser(
        "info",
        help="what a bag holds: duration, topics, types, counts, rates, size",
        description="Show what a bag holds, after checking every chunk's CRC (one pass over the file). "
        "Damaged chunks are listed with what can be recovered from them; the exit status is 1 "
        "when anything is damaged.",
    )
    info.add_argument("bag", nargs="+", help="bag file(s) or rosbag2 directory")
    info.add_argument(
        "--no-check",
        action="store_true",
        help="read only the indexes of complete files (fast; chunk CRCs are not checked)",
    )
    info.set_defaults(func=_info)

    rei = verbs.add_parser(
        "reindex",
        help="write a complete, indexed copy of a damaged or unfinished bag",
        description="Scan a bag (for example one whose recorder was killed) up to its last "
        "complete record and write every message into a new, indexed MCAP file; damaged or "
        "cut-off chunks give up every record that can be trusted. The source is not changed. "
        "The exit status is 1 when messages were lost.",
    )
    rei.add_argument("bag", nargs="+", help="the damaged bag (several files: merged into one)")
    rei.add_argument("-o", "--output", help="file to write (default <bag>.reindexed.mcap)")
    rei.add_argument("--compression", choices=compressions, help="chunk compression (default: the source's)")
    rei.add_argument("-f", "--overwrite", action="store_true", help="replace the output if it exists")
    rei.set_defaults(func=_reindex)


@contextmanager
def _signals() -> Iterator[threading.Event]:
    """An event set by SIGINT/SIGTERM, so that the command shuts down in order instead of dying."""
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _context(args: argparse.Namespace) -> Context:
    try:
        return Context(zenoh_settings(args))
    except BusError as err:
        raise CliError(str(err)) from err


def _mib(n: int) -> str:
    return f"{n / 1024**2:.1f} MiB"


def _record(args: argparse.Namespace) -> int:
    if not args.all and not args.topics:
        raise CliError("give the topics to record, or -a to record all")
    if args.all and args.topics:
        raise CliError("give either topics or -a, not both")
    overrides: dict[str, Any] = {
        "topics": list(args.topics),
        "all_topics": bool(args.all),
        "exclude": list(args.exclude),
        "compression": args.compression,
        "chunk_size": args.chunk_size,
        "max_bag_size": args.max_bag_size,
        "max_bag_duration": args.max_bag_duration,
        "queue_mb": max(1, args.queue_size // 1024**2),
        "use_sim_time": bool(args.use_sim_time),
    }
    if args.output:
        overrides["output"] = args.output
    with _signals() as stop:
        context = _context(args)
        try:
            try:
                recorder = Recorder(NodeOptions(context=context, parameter_overrides=overrides))
            except (BagError, ValueError, ParameterError, InvalidNameError) as err:
                raise CliError(str(err)) from err
            executor = SingleThreadedExecutor()
            executor.add_node(recorder)
            worker = threading.Thread(target=executor.spin, name="physpose-executor", daemon=True)
            worker.start()
            what = "all topics" if args.all else ", ".join(args.topics)
            print(f"recording {what} to {recorder.output} (Ctrl-C to stop)", file=sys.stderr, flush=True)
            end = None if args.duration is None else time.monotonic() + args.duration
            next_progress, shown = time.monotonic() + args.progress, -1
            while not stop.wait(0.1) and worker.is_alive():
                now = time.monotonic()
                if end is not None and now >= end:
                    break
                if args.progress > 0 and now >= next_progress:
                    next_progress = now + args.progress
                    now_stats = recorder.stats()
                    if now_stats.writer.received != shown:
                        shown = now_stats.writer.received
                        line = f"recorded {shown} messages on {len(now_stats.topics)} topics"
                        print(line, file=sys.stderr, flush=True)
            executor.shutdown()
            worker.join(timeout=5.0)
            try:
                recorder.destroy_node()
            except BagError as err:
                print(f"physpose bag record: error: {err}", file=sys.stderr)
                return 1
            stats = recorder.stats()
        finally:
            context.close()
    w = stats.writer
    print(
        f"wrote {', '.join(recorder.paths)}: {w.written} messages on {len(stats.topics)} topics, "
        f"{_mib(w.bytes_written)}"
    )
    if stats.dropped:
        detail = ", ".join(f"{t}: {n}" for t, n in sorted(w.dropped_by_topic.items()))
        print(
            f"dropped {stats.dropped} messages ({w.dropped} by the writer queue"
            f"{' — ' + detail if detail else ''}; {stats.dropped_by_subscriptions} by subscription queues)"
        )
    return 0


def _lockstep(args: argparse.Namespace) -> int:
    from physpose.cli.launch_cmd import find_launch_file
    from physpose.launch import LaunchError, parse_cli_arguments, parse_launch_file
    from physpose.node import build_node, load_node_class, params_of
    from physpose.replay import Lockstep

    if not args.graph:
        raise CliError("--lockstep needs --graph LAUNCH_FILE (the nodes to feed)")
    _check_rate(args.rate)
    if args.loop or args.rate != 1.0 or args.clock or args.delay or args.wait_matching:
        raise CliError(
            "--lockstep runs as fast as the nodes go and drives /clock itself: "
            "--rate, --loop, --clock, --delay and --wait-matching do not apply"
        )
    try:
        graph = parse_launch_file(find_launch_file(args.graph), parse_cli_arguments(args.graph_arg))
        remap = dict(rule.split(":=", 1) for rule in args.remap)
        with Lockstep(
            args.bag,
            output=args.output,
            record=args.record,
            topics=args.topics or None,
            remap=remap,
            overwrite=args.overwrite,
            start_offset_ns=round(args.start_offset * 1e9),
        ) as replay:
            for process in graph.processes:
                for launched in process.nodes:
                    if launched.exec == "player":  # the replay plays the bag: a second player would play it again
                        print(f"lockstep: leaving out {launched.fully_qualified_name} (the replay plays the bag)")
                        continue
                    fixed: dict[str, object] = {"use_sim_time": True}
                    names = {d.name for d in params_of(load_node_class(launched.pkg, launched.exec))}
                    if "background" in names:
                        fixed["background"] = False  # its work in the callback: outputs do not race a worker thread
                    if "detect_async" in names:
                        fixed["detect_async"] = False  # the keypoints node's detector in the frame, not when ready
                    spec = replace(launched, parameters={**launched.parameters, **fixed})
                    replay.add_node(build_node(spec, replay.context))
            result = replay.run()
    except (LaunchError, BagError, ParameterError, ValueError) as err:
        raise CliError(str(err)) from err
    outputs = ", ".join(f"{topic}: {count}" for topic, count in sorted(result.outputs.items())) or "none recorded"
    print(
        f"replayed {result.messages_in} messages in {result.wall_s:.2f} s ({result.messages_per_s:,.0f}/s); "
        f"outputs {outputs}; {result.callback_errors} callback errors, "
        f"{result.decode_errors} undecodable messages, {result.dropped} dropped"
    )
    return 1 if result.callback_errors or result.decode_errors or result.dropped else 0


def _damage_summary(damage: Sequence[Damage], lost: int) -> str:
    """One line of what damaged chunks or regions cost: files, recovered and lost messages."""
    at_least = "" if all(d.exact for d in damage) else "at least "
    files, recovered = len({d.path for d in damage}), sum(d.recovered for d in damage)
    return (
        f"{len(damage)} damaged chunks or regions in {files} file(s): {recovered} messages recovered from them, "
        f"{at_least}{lost} lost"
    )


def _play(args: argparse.Namespace) -> int:
    _check_rate(args.rate)
    if args.lockstep:
        return _lockstep(args)
    try:
        for rule in args.remap:
            parse_remapping(rule)
    except InvalidNameError as err:
        raise CliError(str(err)) from err
    overrides: dict[str, Any] = {
        "bag": list(args.bag),
        "rate": args.rate,
        "loop": bool(args.loop),
        "start_offset": args.start_offset,
        "topics": list(args.topics),
        "clock": args.clock,
        "delay": args.delay,
        "wait_matching": args.wait_matching,
    }
    with _signals() as stop:
        context = _context(args)
        try:
            try:
                player = Player(
                    NodeOptions(context=context, remappings=list(args.remap), parameter_overrides=overrides)
                )
            except (BagError, ValueError, ParameterError) as err:
                raise CliError(str(err)) from err
            warned = len(player.reader.warnings)  # the player logs these itself
            try:
                while not stop.is_set() and not player.wait(0.1):
                    pass
                player.stop()
                # let reliable delivery of the last messages finish before the session closes
                time.sleep(0.2)
            finally:
                player.destroy_node()
        finally:
            context.close()
    total = sum(player.published.values())
    loops = f" ({player.loops} loops)" if args.loop else ""
    reader = player.reader
    for warning in reader.warnings[warned:]:  # damage met while playing
        print(f"WARNING: {warning}", file=sys.stderr)
    print(f"played {total} messages on {len(player.published)} topics{loops}")
    if player.error is not None:
        return 1
    if reader.damaged:
        summary = _damage_summary(reader.damage, reader.lost_messages)
        if reader.skipped_records:
            summary += f"; {reader.skipped_records} other damaged records skipped"
        if args.allow_damaged:
            print(f"WARNING: the bag is damaged ({summary}); exiting 0 (--allow-damaged)", file=sys.stderr)
            return 0
        print(f"physpose bag play: the bag is damaged ({summary}); --allow-damaged exits 0", file=sys.stderr)
        return 1
    return 0


def _info(args: argparse.Namespace) -> int:
    try:
        info = bag_info(args.bag, check=not args.no_check)
    except BagError as err:
        raise CliError(str(err)) from err
    for warning in info.warnings:
        print(f"WARNING: {warning}", file=sys.stderr)
    print(format_info(info))
    return 1 if info.damaged else 0


def _reindex(args: argparse.Namespace) -> int:
    output = args.output or str(default_output(args.bag[0]))
    compression = Compression.parse(args.compression) if args.compression else None
    try:
        result = reindex(args.bag, output, compression=compression, overwrite=args.overwrite)
    except BagError as err:
        raise CliError(str(err)) from err
    for warning in result.warnings:
        print(f"WARNING: {warning}", file=sys.stderr)
    note = ""
    if result.source_truncated:
        note = " (the source was cut short: it was read up to its last complete record)"
    if result.damage:
        summary = _damage_summary(result.damage, result.lost_messages)
        note += f" ({summary})"
    if result.skipped_records:
        note += f" ({result.skipped_records} damaged records skipped)"
    print(f"wrote {result.output}: {result.message_count} messages{note}")
    return 1 if result.damaged else 0
