"""A live view of the bus in Rerun (the `rerun-sdk` package, extra `physpose[view]`): the cameras' images and
keypoints, the simulated bodies, the body forecasts and the predicted paths on one timeline of header
stamps, drawn by physpose.viewer.rerun_log (as `physpose view --rerun` draws a bag).

Topics are found on the graph (when it changes, and every `discovery_s`): every published topic of a type the
view draws, or those of `topics`; each body and forecast once (a single-person topic such as /body_pose gives
way to its per-id /body_poses, as a camera's decoded image gives way to its compressed one). The view shows
the latest of each (queues of depth 1: what it had no time for is counted in /diagnostics, not warned about);
/tf_static is read as transient-local, so a frame placed before the view started is placed too.

`sink` says where the recording goes: `serve` (a gRPC server on loopback;
connect a viewer with `rerun --connect URL`, the URL is logged), a running viewer's URL
(rerun+http://127.0.0.1:9876/relay, what `rerun` listens on), or a FILE.rrd.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import partial
from typing import Any

from physpose.interfaces import deserialize
from physpose.interfaces.messages import CompressedImage, Image
from physpose.node import GraphWatcher, Node, NodeOptions, param
from physpose.qos import LATEST, TRANSIENT_LOCAL
from physpose.viewer.rerun_log import (  # rerun-sdk only when one is opened
    RerunLogger,
    camera_of,
    duplicate_of,
    open_recording,
)

__all__ = ["RerunView", "RerunViewParams"]

COMPRESSED, RAW = CompressedImage.__msgtype__, Image.__msgtype__


@dataclass
class RerunViewParams:
    sink: str = param(
        "serve", "'serve' / 'serve:PORT' (a gRPC server viewers connect to), a viewer's rerun+http:// URL, or FILE.rrd"
    )
    topics: list[str] = param([], "topics to show (empty: every published topic of a type the view draws)")
    exclude: list[str] = param([], "topics never shown")
    discovery_s: float = param(1.0, "seconds between looks at the graph for new topics", above=0.0)


class RerunView(Node):
    Params = RerunViewParams
    params: RerunViewParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("rerun_view", options)
        p = self.params
        self.recording, self.where = open_recording(p.sink)
        self.logger = RerunLogger(self.recording)
        self._subscriptions: dict[str, Any] = {}  # by topic: what the view shows
        self._discover_lock = threading.Lock()
        self.errors = 0
        self._wanted = {self.resolve_topic(t) for t in p.topics}
        self._excluded = {self.resolve_topic(t) for t in p.exclude}
        self._discovery = GraphWatcher(
            self.context.bus,
            self.discover,
            p.discovery_s,
            "rerun-discovery",
            lambda err: self.get_logger().debug("graph query failed: %s", err),
        )
        self.get_logger().info("Rerun recording to %s", self.where)

    def discover(self) -> list[str]:
        """Subscribes to the published topics the view draws and does not show yet; returns them."""
        with self._discover_lock:  # the graph watcher's thread, or anyone's
            return self._discover()

    def _discover(self) -> list[str]:
        new = []
        me = self.fully_qualified_name
        endpoints = [e for e in self.context.bus.endpoints() if e.node != me and self._drawn(e.topic)]
        found: dict[str, list[str]] = {}
        for e in endpoints:
            if e.kind == "publisher" and self.logger.knows(e.type_name):
                found.setdefault(e.topic, []).append(e.type_name)
        # a camera's compressed image rather than its decoded copy (the images of one camera share an entity):
        # a compressed topic anyone publishes or subscribes to (a decoder's input, its player not up yet) counts
        compressed = {camera_of(e.topic) for e in endpoints if e.type_name == COMPRESSED}
        compressed |= {camera_of(t) for t, ty in self.shown.items() if ty == COMPRESSED}
        graph = {t: types[0] for t, types in found.items()} | self.shown
        for topic, type_name in list(self.shown.items()):
            if type_name == RAW and camera_of(topic) in compressed:  # its compressed image came up later
                self.destroy_subscription(self._subscriptions.pop(topic))
                self.get_logger().info("%s: showing %s's compressed image instead", topic, camera_of(topic))
            elif (plural := duplicate_of(topic, type_name, graph)) is not None:  # its per-id topic came up
                self.destroy_subscription(self._subscriptions.pop(topic))
                self.get_logger().info("%s: showing %s instead (each body once)", topic, plural)
        for topic, types in sorted(found.items()):
            if topic in self._subscriptions or (types[0] == RAW and camera_of(topic) in compressed):
                continue
            if duplicate_of(topic, types[0], graph) is not None:
                continue
            callback = partial(self._on_message, topic, types[0])
            qos = TRANSIENT_LOCAL.with_depth(100) if topic.endswith("/tf_static") else LATEST
            self._subscriptions[topic] = self.create_subscription(types[0], topic, callback, qos, raw=True)
            new.append(topic)
            self.get_logger().info("showing %s [%s]", topic, types[0])
        return new

    @property
    def shown(self) -> dict[str, str]:
        """The topics shown, with their types."""
        return {topic: sub.type_name for topic, sub in self._subscriptions.items()}

    def _drawn(self, topic: str) -> bool:
        return topic not in self._excluded and (not self._wanted or topic in self._wanted)

    def _on_message(self, topic: str, type_name: str, msg: Any) -> None:
        try:
            self.logger.log(topic, type_name, deserialize(msg.data, type_name))
        except Exception as err:  # one bad message: counted and said once per topic, the view goes on
            self.errors += 1
            if self.errors <= len(self._subscriptions):
                self.get_logger().warning("cannot show a %s on %s: %s", type_name, topic, err)

    def diagnostic_values(self) -> dict[str, object]:
        return {"sink": self.where, "topics": str(len(self._subscriptions)), "undrawable": str(self.errors)}

    def destroy_node(self) -> None:
        self._discovery.close(timeout_s=3.0)
        super().destroy_node()
        self.logger.flush()
        self.recording.disconnect()
