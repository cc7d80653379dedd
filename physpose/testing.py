"""Testing a node in-process: a peer publishes its inputs and collects its outputs, spun in lockstep.

    rig = NodeRig(node, inputs={"/image": "sensor_msgs/msg/Image"},
                  outputs={"/optical_flow": "physpose_msgs/msg/OpticalFlow"})
    rig.send(image)                       # publishes, then spins until nothing is left to do
    assert len(rig.received["/optical_flow"]) == 1

The node and the peer share the node's Context, so messages pass zero-copy on the in-process bus.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any

from physpose.node import Node, NodeOptions, SingleThreadedExecutor

__all__ = ["NodeRig"]


class NodeRig:
    """The node under test, a peer node with a publisher per input and a list per output topic."""

    def __init__(self, node: Node, inputs: Mapping[str, str], outputs: Mapping[str, str]) -> None:
        self.node = node
        self.peer = Node("peer", NodeOptions(context=node.context))
        self.publishers = {topic: self.peer.create_publisher(kind, topic) for topic, kind in inputs.items()}
        self.received: dict[str, list[Any]] = {topic: [] for topic in outputs}
        for topic, kind in outputs.items():
            self.peer.create_subscription(kind, topic, self.received[topic].append)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.executor.add_node(self.peer)

    def send(self, msg: Any, topic: str | None = None) -> None:
        """Publishes `msg` on `topic` (default: the only input) and spins until idle."""
        if topic is None:
            (topic,) = self.publishers  # more than one input: name the topic
        self.publishers[topic].publish(msg)
        self.executor.spin_until_idle()

    def spin_until(self, condition: Callable[[], bool], timeout: float = 3.0) -> None:
        """Spins until `condition()` holds (for nodes fed from outside the bus: devices, timers)."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise TimeoutError(f"condition not met within {timeout} s")
            self.executor.spin_once(0.005)
