"""Testing a node in-process: a peer publishes its inputs and collects its outputs, spun in lockstep.

    rig = NodeRig.of(OpticalFlowNode, context, inputs={"/image": "sensor_msgs/msg/Image"},
                     outputs={"/optical_flow": "physpose_msgs/msg/OpticalFlow"}, report_s=0.0)
    rig.send(image)                       # publishes, then spins until nothing is left to do
    assert len(rig.received["/optical_flow"]) == 1

The node and the peer share the node's Context, so messages pass zero-copy on the in-process bus. Whatever
arrives from outside the bus (another process, a device, a timer) is waited for with `wait_for`: a
condition polled until it holds, never a fixed sleep.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol, Self

from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor

__all__ = ["NodeRig", "wait_for"]

NODE_STATUS = "/node_status"


class _Spinning(Protocol):
    def spin_once(self, timeout_s: float | None = None) -> bool: ...


def wait_for(
    condition: Callable[[], object], timeout: float = 30.0, spin: _Spinning | None = None, interval: float = 0.01
) -> bool:
    """Polls `condition()` until it is true or `timeout` seconds pass: True when it held. Between polls it
    spins `spin` (an executor, up to `interval` s: callbacks run meanwhile) or else sleeps `interval` s.
    Callers assert the result, with what they waited for: `assert wait_for(lambda: len(got) == 3), got`."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return bool(condition())  # a last look: the condition may have come true during the last pause
        if spin is not None:
            spin.spin_once(interval)
        else:
            time.sleep(interval)
    return True


class NodeRig:
    """The node under test, a peer node with a publisher per input and a list per output topic; the node's
    /node_status reports are kept in `statuses`."""

    def __init__(self, node: Node, inputs: Mapping[str, str], outputs: Mapping[str, str]) -> None:
        self.node = node
        self.peer = Node("peer", NodeOptions(context=node.context))
        self.publishers = {topic: self.peer.create_publisher(kind, topic) for topic, kind in inputs.items()}
        outputs = {NODE_STATUS: "physpose_msgs/msg/NodeStatus", **outputs}
        self.received: dict[str, list[Any]] = {topic: [] for topic in outputs}
        for topic, kind in outputs.items():
            self.peer.create_subscription(kind, topic, self.received[topic].append)
        self.statuses = self.received[NODE_STATUS]
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(node)
        self.executor.add_node(self.peer)

    @classmethod
    def of(
        cls,
        node_class: Callable[[NodeOptions], Node],
        context: Context,
        inputs: Mapping[str, str],
        outputs: Mapping[str, str],
        **parameters: Any,
    ) -> Self:
        """The rig of a node built on `context` with these parameter overrides (one it does not declare is a
        ParameterError, as in a launch file)."""
        node = node_class(NodeOptions(context=context, parameter_overrides=parameters))
        node.check_overrides()
        return cls(node, inputs, outputs)

    def send(self, msg: Any, topic: str | None = None) -> None:
        """Publishes `msg` on `topic` (default: the only input) and spins until idle."""
        if topic is None:
            (topic,) = self.publishers  # more than one input: name the topic
        self.publishers[topic].publish(msg)
        self.executor.spin_until_idle()

    def spin_until(self, condition: Callable[[], bool], timeout: float = 3.0) -> None:
        """Spins until `condition()` holds (for nodes fed from outside the bus: devices, timers)."""
        if not wait_for(condition, timeout, spin=self.executor, interval=0.005):
            raise TimeoutError(f"condition not met within {timeout} s")

    def close(self) -> None:
        """Destroys the node under test (its threads and devices stop) and the peer."""
        self.node.destroy_node()
        self.peer.destroy_node()
