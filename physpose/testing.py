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

import re
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from typing import IO, Any, Protocol, Self

from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor

__all__ = ["NodeRig", "OutputLines", "wait_for"]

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


class OutputLines:
    """A child process's output, read line by line on a thread, so that a test can wait for a line.

    `wait_for(pattern, after=k)` looks from line k on and leaves the lines where they are (several waits can
    find the same line); `next(pattern)` looks from where the last `next` stopped and moves past the line it
    returns (successive reports of a counter). Both fail the test with the output so far when the time is
    up, or at once when the stream has ended without the line.
    """

    def __init__(self, stream: IO[str] | IO[bytes] | Iterable[str | bytes]) -> None:
        self.lines: list[str] = []
        self._cursor = 0
        self._changed = threading.Condition()
        self._ended = False
        self._reader = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._reader.start()

    def _read(self, stream: IO[str] | IO[bytes] | Iterable[str | bytes]) -> None:
        try:
            for raw in stream:
                line = raw.decode(errors="replace") if isinstance(raw, bytes) else raw
                with self._changed:
                    self.lines.append(line.rstrip("\n"))
                    self._changed.notify_all()
        finally:
            with self._changed:
                self._ended = True
                self._changed.notify_all()

    @property
    def text(self) -> str:
        with self._changed:
            return "\n".join(self.lines)

    def join(self, timeout: float = 10.0) -> str:
        """Every line, once the stream has ended (or after `timeout`)."""
        self._reader.join(timeout)
        return self.text

    def wait_for(self, pattern: str, timeout: float = 60.0, after: int = 0) -> re.Match[str]:
        """The first line from index `after` on that matches `pattern` (re.search)."""
        return self._find(re.compile(pattern), timeout, after)[0]

    def next(self, pattern: str, timeout: float = 60.0) -> re.Match[str]:
        """The first line after the previous `next`'s that matches `pattern`; the cursor moves past it."""
        match, index = self._find(re.compile(pattern), timeout, self._cursor)
        self._cursor = index + 1
        return match

    def _find(self, regex: re.Pattern[str], timeout: float, after: int) -> tuple[re.Match[str], int]:
        deadline = time.monotonic() + timeout
        with self._changed:
            while True:
                for index in range(after, len(self.lines)):
                    match = regex.search(self.lines[index])
                    if match:
                        return match, index
                remaining = deadline - time.monotonic()
                if remaining <= 0 or self._ended:
                    tail = "\n".join(self.lines)[-4000:]
                    why = "the output ended" if self._ended else f"not within {timeout:g} s"
                    raise AssertionError(f"no line matching {regex.pattern!r} ({why}); output:\n{tail}")
                self._changed.wait(min(remaining, 0.2))
