"""`physpose topic list|echo|hz|pub`: look at and poke the topics of a running system.

`echo`, `hz` and `pub` join the rendezvous as `physpose run` does, hosting it when it is free, so that
`topic pub` in one shell and `topic echo` in another meet with nothing else running (the rendezvous
lasts as long as the process that hosts it; `physpose router` keeps one up). `topic list` only joins.
"""

from __future__ import annotations

import argparse
import itertools
import os
import statistics
import sys
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import yaml

from physpose.bus import BusError, EndpointInfo
from physpose.cli import CliError
from physpose.cli.common import add_zenoh_arguments, zenoh_settings
from physpose.interfaces import InterfaceError, message_from_dict, message_to_dict, serialize, type_name
from physpose.names import InvalidNameError, expand_topic_name
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
from physpose.qos import DEFAULT, Durability, QoS, Reliability, subscription_qos_for


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("topic", help="list, echo, measure and publish topics")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)

    ls = verbs.add_parser("list", help="topics of the running system")
    ls.add_argument("-t", "--show-types", action="store_true", help="print each topic's type")
    ls.add_argument("-v", "--verbose", action="store_true", help="publishers and subscribers of each topic")
    ls.set_defaults(func=_list)

    echo = verbs.add_parser("echo", help="print a topic's messages as YAML")
    echo.add_argument("topic")
    echo.add_argument("type", nargs="?", help="message type (default: the publisher's)")
    echo.add_argument("-n", "--count", type=int, help="exit after this many messages")
    echo.add_argument("--once", action="store_true", help="exit after the first message")
    echo.add_argument("--full-length", action="store_true", help="print arrays whole")
    echo.add_argument("--best-effort", action="store_true", help="same as --qos-reliability best_effort")
    _add_qos_arguments(echo, "(default: what the topic's publishers offer, as ros2 topic echo)")
    echo.set_defaults(func=_echo)

    hz = verbs.add_parser("hz", help="rate of a topic")
    hz.add_argument("topic")
    hz.add_argument("-w", "--window", type=int, default=10000, help="messages in the statistics window")
    hz.add_argument("--duration", type=float, help="exit after this many seconds")
    hz.set_defaults(func=_hz)

    pub = verbs.add_parser("pub", help="publish a message given as YAML")
    pub.add_argument("topic")
    pub.add_argument("type", help="message type, e.g. std_msgs/msg/String")
    pub.add_argument("values", nargs="?", default="{}", help="YAML mapping of field values")
    pub.add_argument("-r", "--rate", type=float, default=1.0, help="messages per second")
    pub.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    pub.add_argument("-t", "--times", type=int, help="publish this many messages and exit")
    pub.add_argument(
        "-w",
        "--wait-matching",
        type=float,
        default=2.0,
        help="seconds to wait for a subscriber before the first message",
    )
    pub.add_argument(
        "--keep-alive",
        type=float,
        default=0.2,
        metavar="S",
        help="seconds to stay on the network after the last message (a transient-local late joiner still gets it)",
    )
    _add_qos_arguments(pub, "(default: reliable, volatile, depth 10)")
    pub.set_defaults(func=_pub)

    for verb in (ls, echo, hz, pub):
        verb.add_argument("--wait", type=float, default=1.5, help="seconds to wait for the network's graph")
        add_zenoh_arguments(verb)


def _add_qos_arguments(parser: argparse.ArgumentParser, defaults: str) -> None:
    group = parser.add_argument_group("quality of service", defaults)
    group.add_argument("--qos-depth", type=int, metavar="N", help="keep-last history depth")
    group.add_argument("--qos-reliability", choices=[r.value for r in Reliability], help="reliability")
    group.add_argument("--qos-durability", choices=[d.value for d in Durability], help="durability")


def _qos(args: argparse.Namespace, offered: list[EndpointInfo] | None = None) -> QoS:
    """The QoS the options ask for; what they leave open follows the publishers `offered` (echo)."""
    if args.qos_depth is not None and args.qos_depth < 1:
        raise CliError(f"--qos-depth must be at least 1, not {args.qos_depth}")
    base = DEFAULT
    if offered:
        base = subscription_qos_for([q for e in offered if (q := QoS.from_rmw_zenoh_string(e.qos)) is not None])
    reliability = args.qos_reliability or ("best_effort" if getattr(args, "best_effort", False) else None)
    return QoS(
        depth=args.qos_depth or base.depth,
        reliability=Reliability(reliability) if reliability else base.reliability,
        durability=Durability(args.qos_durability) if args.qos_durability else base.durability,
    )


@contextmanager
def _cli_node(args: argparse.Namespace, role: str, *, host: bool = True) -> Iterator[Node]:
    """A node of this command on the network; it hosts the rendezvous when that is free and `host`."""
    try:
        context = Context(zenoh_settings(args, host_router=host))
    except BusError as err:
        raise CliError(f"{err} — is anything running?") from err
    try:
        yield Node(f"physpose_{role}_{os.getpid()}", NodeOptions(context=context))
    finally:
        context.close()


def _absolute(topic: str) -> str:
    try:
        return expand_topic_name(topic, "physpose_cli", "/")
    except InvalidNameError as err:
        raise CliError(str(err)) from err


def _publishers(node: Node, topic: str) -> list[EndpointInfo]:
    return [e for e in node.context.bus.endpoints(timeout_s=0.5) if e.topic == topic and e.kind == "publisher"]


def _publisher_type(node: Node, topic: str, wait_s: float) -> str:
    deadline = time.monotonic() + wait_s
    while True:
        types = {e.type_name for e in _publishers(node, topic)}
        if len(types) == 1:
            return types.pop()
        if len(types) > 1:
            raise CliError(f"{topic} has publishers of several types ({', '.join(sorted(types))}); give the type")
        if time.monotonic() > deadline:
            raise CliError(f"no publisher on {topic}; give the type to wait for one")
        time.sleep(0.1)


def _list(args: argparse.Namespace) -> int:
    with _cli_node(args, "topic_list", host=False) as node:  # a snapshot: nothing to wait for
        time.sleep(min(args.wait, 0.3))
        endpoints = [
            e for e in node.context.bus.endpoints(timeout_s=args.wait) if not e.node.startswith("/physpose_topic_list_")
        ]
    topics: dict[str, dict[str, Any]] = {}
    for e in endpoints:
        entry = topics.setdefault(e.topic, {"types": set(), "publisher": set(), "subscription": set()})
        entry["types"].add(e.type_name)
        entry[e.kind].add(e.node)
    for topic in sorted(topics):
        entry = topics[topic]
        line = topic + (f" [{', '.join(sorted(entry['types']))}]" if args.show_types or args.verbose else "")
        print(line)
        if args.verbose:
            print(f"  publishers: {', '.join(sorted(entry['publisher'])) or '-'}")
            print(f"  subscribers: {', '.join(sorted(entry['subscription'])) or '-'}")
    return 0


def _echo(args: argparse.Namespace) -> int:
    topic = _absolute(args.topic)
    limit = 1 if args.once else args.count
    _qos(args)  # bad options fail before the network is joined
    with _cli_node(args, "topic_echo") as node:
        try:
            msg_type = type_name(args.type) if args.type else _publisher_type(node, topic, args.wait)
        except InterfaceError as err:
            raise CliError(str(err)) from err
        qos = _qos(args, [e for e in _publishers(node, topic) if e.type_name == msg_type])
        executor = SingleThreadedExecutor()
        printed = 0

        def show(msg: Any) -> None:
            nonlocal printed
            printed += 1
            data = message_to_dict(msg, None if args.full_length else 16)
            sys.stdout.write(yaml.safe_dump(data, sort_keys=False, default_flow_style=None) + "---\n")
            sys.stdout.flush()
            if limit is not None and printed >= limit:
                executor.shutdown()

        node.create_subscription(msg_type, topic, show, qos)
        executor.add_node(node)
        executor.spin()
    return 0


def _hz(args: argparse.Namespace) -> int:
    topic = _absolute(args.topic)
    with _cli_node(args, "topic_hz") as node:
        msg_type = _publisher_type(node, topic, args.wait)
        arrivals: deque[int] = deque(maxlen=args.window + 1)
        node.create_subscription(msg_type, topic, lambda m: arrivals.append(time.monotonic_ns()), DEFAULT, raw=True)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        end = None if args.duration is None else time.monotonic() + args.duration
        while end is None or time.monotonic() < end:
            executor.spin_for(1.0)
            if len(arrivals) < 2:
                print("no new messages", flush=True)
                continue
            stamps = list(arrivals)
            periods = [(b - a) / 1e9 for a, b in itertools.pairwise(stamps)]
            mean = statistics.fmean(periods)
            std = statistics.pstdev(periods)
            print(
                f"average rate: {1.0 / mean:.3f}\n\tmin: {min(periods):.3f}s max: {max(periods):.3f}s "
                f"std dev: {std:.5f}s window: {len(periods)}",
                flush=True,
            )
    return 0


def _pub(args: argparse.Namespace) -> int:
    topic = _absolute(args.topic)
    try:
        msg_type = type_name(args.type)
        values = yaml.safe_load(args.values) or {}
        if not isinstance(values, dict):
            raise CliError(f"values must be a YAML mapping, not {args.values!r}")
        msg = message_from_dict(msg_type, values)  # checks every field's type and range
        data = serialize(msg, msg_type)
    except (InterfaceError, yaml.YAMLError) as err:
        raise CliError(str(err)) from err
    if args.rate <= 0:
        raise CliError("--rate must be positive")
    if args.keep_alive < 0:
        raise CliError("--keep-alive must not be negative")
    qos = _qos(args)
    count = 1 if args.once else args.times
    with _cli_node(args, "topic_pub") as node:
        pub = node.create_publisher(msg_type, topic, qos)
        deadline = time.monotonic() + args.wait_matching
        while pub.subscription_count == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        sent = 0
        while count is None or sent < count:
            pub.publish_serialized(data)
            sent += 1
            print(f"publishing #{sent}: {message_to_dict(msg)}", flush=True)
            if count is None or sent < count:
                time.sleep(1.0 / args.rate)
        time.sleep(args.keep_alive)  # reliable delivery finishes, late joiners get the transient-local cache
    return 0
