"""A stalled remote subscriber never blocks a reliable publisher (congestion control DROP, as rmw_zenoh
uses for keep-last history), and the subscriber is still served once it catches up."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

from bushelpers import open_client

from physpose.bus import ZenohSettings
from physpose.interfaces import msg_class
from physpose.node import Context, Node, NodeOptions
from physpose.qos import DEFAULT, Durability, QoS
from physpose.testing import wait_for

String = msg_class("std_msgs/msg/String")
MESSAGES = 20_000  # 2 KB each (under the shared-memory threshold): far more than socket buffers and Zenoh's queues hold


def test_a_stalled_subscriber_does_not_block_reliable_publishers(tmp_path: Path, zenoh_endpoint: str) -> None:
    # A router whose blocked publications would wait 120 s before giving up on the link (Zenoh's
    # default is 5 s): a publisher declared with congestion control BLOCK would stall the whole time.
    config = {
        "mode": "router",
        "listen": {"endpoints": [zenoh_endpoint]},
        "scouting": {"multicast": {"enabled": False}},
        "timestamping": {"enabled": True},
        "transport": {"link": {"tx": {"queue": {"congestion_control": {"block": {"wait_before_close": 120_000_000}}}}}},
    }
    path = tmp_path / "router.json5"
    path.write_text(json.dumps(config))
    with Context(ZenohSettings(endpoint=zenoh_endpoint, config_file=path)) as ctx:
        node = Node("talker", NodeOptions(context=ctx))
        publishers = [
            node.create_publisher("std_msgs/msg/String", "/flood", DEFAULT),
            node.create_publisher(
                "std_msgs/msg/String", "/latched", QoS(depth=10, durability=Durability.TRANSIENT_LOCAL)
            ),
        ]
        slow = open_client(zenoh_endpoint)
        release = threading.Event()
        seen: dict[str, list[str]] = {"flood": [], "latched": []}

        def stalled(sample: Any) -> None:
            seen[str(sample.key_expr).split("/")[1]].append(sample.payload.to_bytes().rstrip(b"\0")[-4:].decode())
            release.wait(60)  # blocks the session's receiving thread: nothing more is read from the socket

        try:
            subs = [slow.declare_subscriber(f"0/{name}/**", stalled) for name in seen]
            assert wait_for(lambda: all(pub.subscription_count == 1 for pub in publishers))
            for pub in publishers:
                done = threading.Event()
                message = String(data="x" * 2000 + "flow")

                def flood(pub: Any = pub, done: threading.Event = done, message: Any = message) -> None:
                    for _ in range(MESSAGES):
                        pub.publish(message)
                    done.set()

                started = time.monotonic()
                threading.Thread(target=flood, daemon=True).start()
                assert done.wait(60), f"{pub.topic}: publishing blocked on a stalled subscriber"
                print(
                    f"{pub.topic}: {MESSAGES} publishes in {time.monotonic() - started:.2f} s with a stalled subscriber"
                )
            release.set()
            # the subscriber is still connected and served: a message sent now reaches it
            for pub in publishers:
                assert wait_for(
                    lambda pub=pub: pub.publish(String(data="last")) is None and "last" in seen[pub.topic[1:]]
                )
            for sub in subs:
                sub.undeclare()
        finally:
            release.set()
            slow.close()
