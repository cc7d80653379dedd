"""Opening the process's Zenoh session: loopback-only, no multicast scouting, unless configured.

Processes meet at one rendezvous endpoint (default tcp/127.0.0.1:7447, where rmw_zenoh's router also
listens). The first process that finds it free hosts a Zenoh router there; the others join it as
clients (a router routes for its clients, and clients reconnect by themselves when the router comes
back). The hosted router keeps rmw_zenohd's routing defaults (gossip on, peers autoconnect), so that
ROS 2 nodes on rmw_zenoh, which join it as peers, learn of each other and talk peer to peer.
"""

from __future__ import annotations

import json
import os
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["DEFAULT_ENDPOINT", "ZenohSettings", "open_session"]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class ZenohSettings:
    """How this process joins the Zenoh network.

    endpoint: the rendezvous. config_file: a user's Zenoh JSON5 config, used as it is (multi-machine
    set-ups, TLS, authentication). host_router: host a router at a free loopback endpoint. shm: same-host
    messages through iceoryx2 shared memory as well (physpose.bus.same_host; needs iceoryx2).
    """

    endpoint: str = DEFAULT_ENDPOINT
    config_file: Path | None = None
    host_router: bool = True
    domain_id: int = 0
    shm: bool = False

    @classmethod
    def from_env(cls) -> ZenohSettings:
        config = os.environ.get("PHYSPOSE_ZENOH_CONFIG")
        return cls(
            endpoint=os.environ.get("PHYSPOSE_ZENOH_ENDPOINT", DEFAULT_ENDPOINT),
            config_file=Path(config) if config else None,
            domain_id=int(os.environ.get("ROS_DOMAIN_ID", "0")),
            shm=shm_from_env(),
        )


def shm_from_env() -> bool:
    """PHYSPOSE_SHM=1 (true, yes, on) turns on shared memory between the processes of one host."""
    return os.environ.get("PHYSPOSE_SHM", "").strip().lower() in ("1", "true", "yes", "on")


# rmw_zenohd's defaults (DEFAULT_RMW_ZENOH_ROUTER_CONFIG.json5): the router gossips the peers that join
# it to one another (one hop), peers connect to the peers and routers they hear of, the router connects
# to none; it does not broker between peers, which talk directly.
RMW_ZENOHD_GOSSIP: dict[str, Any] = {
    "enabled": True,
    "multihop": False,
    "target": {"router": ["router", "peer"], "peer": ["router"]},
    "autoconnect": {"router": [], "peer": ["router", "peer"]},
}
RMW_ZENOHD_ROUTING: dict[str, Any] = {"router": {"peers_failover_brokering": False}}


def _config(mode: str, listen: list[str], connect: list[str]) -> dict[str, Any]:
    config: dict[str, Any] = {
        "mode": mode,
        "listen": {"endpoints": listen},
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "timestamping": {"enabled": True},  # zenoh-ext's publication caches (transient local) need it
        # DROP publishers wait up to 10 ms (Zenoh's default: 1 ms) for room in a full queue: a process starved
        # of the CPU for a few ms on a loaded machine then delays a burst rather than losing part of it
        "transport": {"link": {"tx": {"queue": {"congestion_control": {"drop": {"wait_before_drop": 10000}}}}}},
    }
    if mode == "router":
        config["scouting"]["gossip"] = RMW_ZENOHD_GOSSIP
        config["routing"] = RMW_ZENOHD_ROUTING
    return config


def _loopback_port(endpoint: str) -> int | None:
    """The port of a tcp endpoint on the loopback interface, else None."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if proto != "tcp" or host not in ("127.0.0.1", "localhost") or not port.isdigit():
        return None
    return int(port)


def _listening(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.settimeout(0.5)
        return sock.connect_ex(("127.0.0.1", port)) == 0


def open_session(settings: ZenohSettings) -> tuple[Any, str]:
    """Opens the session; returns it with its role ("router", "client" or "config")."""
    import zenoh  # imported here: a process that never leaves its own address space never loads it

    if settings.config_file is not None:
        return zenoh.open(zenoh.Config.from_file(str(settings.config_file))), "config"
    port = _loopback_port(settings.endpoint)
    if settings.host_router and port is not None and not _listening(port):
        try:
            return zenoh.open(zenoh.Config.from_json5(json.dumps(_config("router", [settings.endpoint], [])))), "router"
        except zenoh.ZError:
            pass  # another process won the race for the port: join it instead
    errors = []
    for _ in range(3):
        try:
            config = zenoh.Config.from_json5(json.dumps(_config("client", [], [settings.endpoint])))
            return zenoh.open(config), "client"
        except zenoh.ZError as err:
            errors.append(str(err).split("  at ")[0].split(" at /")[0])
    raise ConnectionError(
        f"cannot reach the Zenoh rendezvous {settings.endpoint} ({errors[-1].rstrip('!. ')}); "
        "start one with `physpose router`, or pass --zenoh-endpoint or a Zenoh config file"
    )
