"""A live view of the bus in Foxglove: a Foxglove WebSocket server (the `foxglove-sdk` package, extra
`physpose[view]`) that serves the bus's topics as they are, CDR with their ros2msg schemas, so Foxglove
decodes images, /tf, the scene (nodes/scene.py), poses and forecasts as it does a ROS 2 graph. Connect
Foxglove to ws://HOST:PORT and open launch/foxglove_layout.json.

Topics are found on the graph (when it changes, and every `discovery_s`): every published topic, or those of `topics`.
The server listens on loopback unless `host` says otherwise.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import partial
from typing import Any

from physpose.bus import SerializedMessage
from physpose.interfaces import msgdef, typestore
from physpose.node import GraphWatcher, Node, NodeOptions, param
from physpose.qos import QoS

__all__ = ["FoxgloveBridge", "FoxgloveBridgeParams"]


@dataclass
class FoxgloveBridgeParams:
    host: str = param("127.0.0.1", "address the WebSocket server listens on")
    port: int = param(8765, "its port (Foxglove's default)")
    topics: list[str] = param([], "topics to serve (empty: every published topic)")
    exclude: list[str] = param(["/clock"], "topics never served")
    discovery_s: float = param(1.0, "seconds between looks at the graph for new topics")


class FoxgloveBridge(Node):
    Params = FoxgloveBridgeParams
    params: FoxgloveBridgeParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("foxglove_bridge", options)
        try:
            import foxglove
        except ImportError as err:
            raise RuntimeError("foxglove_bridge needs foxglove-sdk: pip install 'physpose[view]'") from err
        self._fox = foxglove
        p = self.params
        self.server = foxglove.start_server(name="physpose", host=p.host, port=p.port)
        self.channels: dict[str, Any] = {}
        self.served = 0
        self._lock = threading.Lock()
        self._discovery = GraphWatcher(
            self.context.bus, self.discover, p.discovery_s, "foxglove-discovery",
            lambda err: self.get_logger().debug("graph query failed: %s", err),
        )  # fmt: skip
        self.get_logger().info("Foxglove WebSocket server on ws://%s:%d", p.host, self.server.port)

    def discover(self) -> list[str]:
        """Serves the published topics not served yet; returns the new ones."""
        p = self.params
        known = typestore().types
        new = []
        for topic, endpoints in sorted(self.context.bus.publishers(exclude_node=self.fully_qualified_name).items()):
            types = [e.type_name for e in endpoints if e.type_name in known]
            if not types or topic in self.channels or topic in p.exclude or (p.topics and topic not in p.topics):
                continue
            self.serve(topic, types[0])
            new.append(topic)
        return new

    def serve(self, topic: str, type_name: str) -> None:
        """A Foxglove channel of `topic` fed by a raw subscription (the bytes go out as received)."""
        with self._lock:
            if topic in self.channels:
                return
            schema = self._fox.Schema(name=type_name, encoding="ros2msg", data=msgdef(type_name).encode())
            self.channels[topic] = self._fox.Channel(topic, message_encoding="cdr", schema=schema)
            self.create_subscription(type_name, topic, partial(self._forward, topic), QoS(depth=10), raw=True)

    def _forward(self, topic: str, msg: SerializedMessage) -> None:
        self.channels[topic].log(bytes(msg.data), log_time=self.now_ns())
        self.served += 1

    def destroy_node(self) -> None:
        self._discovery.close(timeout_s=3.0)
        self.server.stop()
        super().destroy_node()
