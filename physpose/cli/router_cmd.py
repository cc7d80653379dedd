"""`physpose router`: a standalone Zenoh router at the rendezvous, in the role of rmw_zenohd and with its
routing defaults (gossip on, so that rmw_zenoh peers joined to it connect to each other)."""

from __future__ import annotations

import argparse
import signal
import threading
from dataclasses import replace

from physpose.bus import Bus, BusError
from physpose.cli import CliError
from physpose.cli.common import add_zenoh_arguments, zenoh_settings


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "router",
        help="host the Zenoh rendezvous until Ctrl-C",
        description="Host a Zenoh router at the rendezvous endpoint, so that processes "
        "started later find each other even when the first one exits.",
    )
    add_zenoh_arguments(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    settings = replace(zenoh_settings(args), host_router=True)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        bus = Bus(settings)
    except BusError as err:
        raise CliError(str(err)) from err
    try:
        if bus.role == "config":  # the user's config says where it listens (and whether it is a router)
            print(f"physpose router running with {settings.config_file}", flush=True)
        elif bus.role != "router":
            raise CliError(f"something already listens at {settings.endpoint}")
        else:
            print(f"physpose router listening at {settings.endpoint}", flush=True)
        stop.wait()
        return 0
    finally:
        bus.close()
