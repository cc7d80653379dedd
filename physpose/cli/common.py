"""Options shared by the commands: how to join the Zenoh network; argument types."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from physpose.bus import ZenohSettings

__all__ = ["add_zenoh_arguments", "int_at_least", "zenoh_settings"]


def int_at_least(low: int) -> Callable[[str], int]:
    """An argparse type: a whole number >= `low` (argparse turns the refusal into exit code 2)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = low - 1
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {text!r}")
        return value

    return parse


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("network")
    group.add_argument(
        "--zenoh-endpoint",
        metavar="ENDPOINT",
        help="Zenoh rendezvous (default $PHYSPOSE_ZENOH_ENDPOINT or tcp/127.0.0.1:7447)",
    )
    group.add_argument(
        "--zenoh-config",
        metavar="FILE",
        type=Path,
        help="Zenoh JSON5 config file, used as it is (multi-machine, TLS, authentication)",
    )
    group.add_argument("--domain-id", type=int, help="ROS domain id (default $ROS_DOMAIN_ID or 0)")


def zenoh_settings(args: argparse.Namespace, *, host_router: bool = True) -> ZenohSettings:
    settings = replace(ZenohSettings.from_env(), host_router=host_router)
    if args.zenoh_endpoint:
        settings = replace(settings, endpoint=args.zenoh_endpoint)
    if args.zenoh_config:
        settings = replace(settings, config_file=args.zenoh_config)
    if args.domain_id is not None:
        settings = replace(settings, domain_id=args.domain_id)
    return settings
