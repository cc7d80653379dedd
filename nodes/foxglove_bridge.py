"""A live view of the bus in Foxglove: a Foxglove WebSocket server (physpose.viewer.foxglove_ws, on the standard
library) that serves the bus's topics as they are, CDR with their ros2msg schemas, so Foxglove decodes images,
/tf, the scene (nodes/scene.py), poses and forecasts as it does a ROS 2 graph. Connect Foxglove (or Lichtblick)
to ws://HOST:PORT and open launch/foxglove_layout.json: both subprotocols, `foxglove.websocket.v1` and
`foxglove.sdk.v1`, are answered.

Topics are found on the graph (when it changes, and every `discovery_s`): every published topic, or those of `topics`.
The server listens on loopback unless `host` says otherwise. The bridge also publishes `static_transforms` on
/tf_static (transient-local, as tf2's static broadcaster does), so the viewers can place the frames: by default
ground in world (the ground calibration's floor is the world's); a frame that nothing relates to world, such as
ego_pose's odom (where the estimate started), is placed only when a line says where.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import partial
from typing import Any

from physpose.bus import SerializedMessage
from physpose.interfaces import msgdef, serialize, typestore
from physpose.interfaces.messages import TFMessage
from physpose.node import GraphWatcher, Node, NodeOptions, ParameterError, param
from physpose.qos import TRANSIENT_LOCAL, QoS
from physpose.viewer.foxglove_ws import FoxgloveServer
from physpose.viewer.frames import parse_transform, static_transforms

__all__ = ["FoxgloveBridge", "FoxgloveBridgeParams"]


@dataclass
class FoxgloveBridgeParams:
    host: str = param("127.0.0.1", "address the WebSocket server listens on")
    port: int = param(8765, "its port (Foxglove's default)", low=1, high=65535, special={0: "any free one"})
    topics: list[str] = param([], "topics to serve (empty: every published topic)")
    exclude: list[str] = param(["/clock"], "topics never served")
    discovery_s: float = param(1.0, "seconds between looks at the graph for new topics", above=0.0)
    static_transforms: list[str] = param(
        ["world ground 0 0 0 0"], "transforms published on /tf_static, each 'parent child x y z yaw_deg' (empty: none)"
    )
    backlog: int = param(1024, "messages queued per client before its oldest are dropped", low=1)


class FoxgloveBridge(Node):
    Params = FoxgloveBridgeParams
    params: FoxgloveBridgeParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("foxglove_bridge", options)
        p = self.params
        for line in p.static_transforms:
            try:
                parse_transform(line)  # a bad line is refused before anything starts
            except ValueError as err:
                raise ParameterError(f"parameter static_transforms: {err}") from err
        self.server = FoxgloveServer(name="physpose", host=p.host, port=p.port, backlog=p.backlog)
        self.channels: dict[str, int] = {}  # topic -> channel id
        self.served = 0
        self._lock = threading.Lock()
        self._tf_static = None
        self._static: bytes | None = None  # the CDR of what it publishes on /tf_static
        if p.static_transforms:
            self._tf_static = self.create_publisher(TFMessage, "/tf_static", TRANSIENT_LOCAL.with_depth(100))
            message = static_transforms(self.now_ns(), p.static_transforms)
            self._static = serialize(message)
            self._tf_static.publish(message)
        self._discovery = GraphWatcher(
            self.context.bus,
            self.discover,
            p.discovery_s,
            "foxglove-discovery",
            lambda err: self.get_logger().debug("graph query failed: %s", err),
        )
        self.get_logger().info("Foxglove WebSocket server on ws://%s:%d", p.host, self.server.port)

    def discover(self) -> list[str]:
        """Serves the published topics not served yet; returns the new ones."""
        p = self.params
        known = typestore().types
        new = []
        publishers = self.context.bus.publishers(exclude_node=self.fully_qualified_name)
        if self._tf_static is not None:  # its own /tf_static too: Foxglove places the frames from it
            publishers.setdefault("/tf_static", [])
        for topic, endpoints in sorted(publishers.items()):
            types = [e.type_name for e in endpoints if e.type_name in known]
            if topic == "/tf_static" and not types:
                types = [TFMessage.__msgtype__]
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
            qos = TRANSIENT_LOCAL.with_depth(100) if topic == "/tf_static" else QoS(depth=10)
            latched = topic == "/tf_static"  # each new subscriber gets its messages, as a ROS 2 one would
            self.channels[topic] = self.server.add_channel(
                topic, "cdr", type_name, msgdef(type_name), "ros2msg", latched=latched
            )
            if latched and self._static is not None:
                self.server.log(self.channels[topic], self._static, self.now_ns())
            self.create_subscription(type_name, topic, partial(self._forward, topic), qos, raw=True)

    def _forward(self, topic: str, msg: SerializedMessage) -> None:
        self.server.log(self.channels[topic], bytes(msg.data), self.now_ns())
        self.served += 1

    def diagnostic_values(self) -> dict[str, Any]:
        return {"clients": self.server.clients, "channels": len(self.channels), "served": self.served}

    def destroy_node(self) -> None:
        self._discovery.close(timeout_s=3.0)
        self.server.stop()
        super().destroy_node()
