"""The router physpose hosts plays rmw_zenohd's role: rmw_zenoh peers that join it discover each other
(gossip) and then talk directly, peer to peer, as they do through `ros2 run rmw_zenoh_cpp rmw_zenohd`."""

from __future__ import annotations

import signal
import threading
from typing import Any

from bushelpers import open_peer

from physpose.bus import ZenohSettings
from physpose.node import Context
from physpose.testing import wait_for


def peers_meet(router: str) -> None:
    """Two rmw_zenoh-configured peers connected only to `router` find each other and exchange data."""
    first, second = open_peer(router), open_peer(router)
    try:
        got: list[bytes] = []
        arrived = threading.Event()

        def on_sample(sample: Any) -> None:
            got.append(sample.payload.to_bytes())
            arrived.set()

        sub = first.declare_subscriber("0/chatter/**", on_sample)
        second_zid = str(second.info.zid())
        # peer to peer: the first peer learns of the second from the router's gossip and connects to it
        assert wait_for(lambda: second_zid in {str(z) for z in first.info.peers_zid()}), list(first.info.peers_zid())
        assert wait_for(lambda: second.put("0/chatter/x", b"hello") is None and arrived.wait(0.2))
        assert got[0] == b"hello"
        sub.undeclare()
    finally:
        second.close()
        first.close()


def test_peers_joined_to_a_hosted_router_discover_each_other(zenoh_endpoint: str) -> None:
    with Context(ZenohSettings(endpoint=zenoh_endpoint)) as ctx:
        assert ctx.bus.role == "router"
        peers_meet(zenoh_endpoint)


def test_physpose_router_command_brokers_discovery(processes: Any, zenoh_endpoint: str) -> None:
    router = processes.start("router")
    assert router.stdout is not None
    line = router.stdout.readline()
    assert f"listening at {zenoh_endpoint}" in line, line
    peers_meet(zenoh_endpoint)
    router.send_signal(signal.SIGINT)
    assert router.wait(timeout=15) == 0
