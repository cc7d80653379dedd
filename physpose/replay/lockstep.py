"""Deterministic lockstep replay: a bag fed through nodes of this process, one message at a time.

Sim time advances message by message: before each bag message, /clock is set to its log time and
every node finishes what that caused; then the message is published and every node finishes with
it (`SingleThreadedExecutor.spin_until_idle`) before the next one. Nothing depends on wall time or
thread timing, so the same bag through the same graph gives byte-identical output bags. This is what
the regression tests stand on: record once, replay in lockstep, compare outputs.

    with Lockstep("input.mcap", output="out.mcap", record=["/keypoints"]) as replay:
        replay.add_node(KeypointsNode(replay.options(name="keypoints")))
        result = replay.run()
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from physpose.bag.errors import BagError
from physpose.bag.model import Compression
from physpose.bag.reader import BagReader, PathArg
from physpose.bag.writer import BagWriter, WriterOptions
from physpose.bus import Publisher, SerializedMessage
from physpose.interfaces import time_from_ns
from physpose.interfaces.messages import Clock
from physpose.names import expand_topic_name
from physpose.node import Context, Node, NodeOptions, SingleThreadedExecutor
from physpose.qos import LATEST, QoS

__all__ = ["Lockstep", "LockstepResult"]

CLOCK_TOPIC = "/clock"


@dataclass
class LockstepResult:
    """What one replay did. `outputs` counts recorded messages per topic."""

    messages_in: int
    outputs: dict[str, int] = field(default_factory=dict)
    callback_errors: int = 0  # failed callbacks of the replayed nodes (each logged by its node)
    decode_errors: int = 0  # messages no callback saw: their bytes could not be decoded (bad input)
    dropped: int = 0  # messages no callback saw: a subscription's queue was full
    wall_s: float = 0.0
    output_paths: list[Path] = field(default_factory=list)

    @property
    def messages_per_s(self) -> float:
        return self.messages_in / self.wall_s if self.wall_s > 0 else float("inf")


class Lockstep:
    """Replays `bag` into the nodes added to it, in this process, on simulated time.

    record: topics whose messages go to `output` (an MCAP file), stamped with the sim time at which
    they were published; `None` records every topic a node publishes except /clock and the bag's own.
    remap: bag topic → topic it is published on. topics: only these bag topics are replayed;
    start_offset_ns: the bag's first nanoseconds are skipped.
    """

    def __init__(
        self,
        bag: PathArg | Sequence[PathArg],
        *,
        output: str | Path | None = None,
        record: Iterable[str] | None = None,
        topics: Iterable[str] | None = None,
        remap: Mapping[str, str] | None = None,
        compression: Compression = Compression.NONE,
        overwrite: bool = False,
        start_offset_ns: int = 0,
    ) -> None:
        self.context = Context()
        self.executor = SingleThreadedExecutor()
        self._reader = BagReader(bag)
        self._topics = None if topics is None else set(topics)
        self._start_offset_ns = start_offset_ns
        self._remap = dict(remap or {})
        self._record = None if record is None else {expand_topic_name(t, "lockstep", "/") for t in record}
        self._output = Path(output) if output is not None else None
        self._writer_options = WriterOptions(compression=compression, chunk_interval_ns=None, overwrite=overwrite)
        self._player = Node("lockstep_player", NodeOptions(context=self.context))
        self._recorder = Node("lockstep_recorder", NodeOptions(context=self.context))
        self._publishers: dict[str, Publisher] = {}
        self._clock: Publisher = self._player.create_publisher(Clock, CLOCK_TOPIC, LATEST)
        self._clock_msg = Clock
        self._nodes: list[Node] = []
        self._now_ns = 0
        self._writer: BagWriter | None = None
        self._counts: dict[str, int] = {}

    def options(self, name: str | None = None, remappings: Sequence[str] = (), **parameters: Any) -> NodeOptions:
        """NodeOptions for a node of this replay: its context, sim time on, the given parameters."""
        return NodeOptions(
            context=self.context,
            name=name,
            remappings=remappings,
            parameter_overrides={"use_sim_time": True, **parameters},
        )

    def add_node(self, node: Node) -> Node:
        if node.context is not self.context:
            raise BagError(f"node {node.fully_qualified_name} was not built with this replay's options()")
        if not node.get_clock().sim:
            raise BagError(f"node {node.fully_qualified_name} must run on sim time (use_sim_time: true)")
        self._nodes.append(node)
        self.executor.add_node(node)
        return node

    def _publisher(self, topic: str, type_name: str) -> Publisher:
        pub = self._publishers.get(topic)
        if pub is None:
            pub = self._player.create_publisher(type_name, self._remap.get(topic, topic), QoS(depth=1000))
            self._publishers[topic] = pub
        return pub

    def _subscribe_outputs(self) -> None:
        """Raw subscriptions on what the nodes publish; written with the sim time of publishing."""
        bag_topics = {self._remap.get(t, t) for t in self._reader.topics}
        published: dict[str, tuple[str, QoS]] = {}
        for node in self._nodes:
            for pub in node.publishers:
                published.setdefault(pub.topic, (pub.type_name, pub.qos))
        wanted = set(published) - bag_topics - {CLOCK_TOPIC} if self._record is None else self._record
        missing = sorted(wanted - set(published))
        if missing:
            raise BagError(f"no node publishes {', '.join(missing)} (published: {', '.join(sorted(published))})")
        if self._output is None:
            return
        self._writer = BagWriter(self._output, self._writer_options)
        for topic in sorted(wanted):
            type_name, qos = published[topic]
            self._writer.add_channel(topic, type_name, qos)
            self._counts[topic] = 0
            self._recorder.create_subscription(
                type_name, topic, self._writer_callback(topic), QoS(depth=100_000), raw=True
            )
        self.executor.add_node(self._recorder)

    def _writer_callback(self, topic: str) -> Callable[[SerializedMessage], None]:
        def write(message: SerializedMessage) -> None:
            assert self._writer is not None
            self._writer.write(topic, self._now_ns, message.data)
            self._counts[topic] += 1

        return write

    def _settle(self, timeout_s: float) -> None:
        try:
            self.executor.spin_until_idle(timeout_s)
        except TimeoutError as err:
            raise BagError(f"nodes did not finish within {timeout_s} s at sim time {self._now_ns} ns") from err

    def run(self, timeout_per_message_s: float = 60.0) -> LockstepResult:
        """Feeds every bag message; returns counts and the wall time it took."""
        self._subscribe_outputs()
        start = time.perf_counter()
        count = 0
        for message in self._reader.messages(self._topics, self._start_offset_ns):
            if message.log_time_ns != self._now_ns or count == 0:
                self._now_ns = message.log_time_ns
                self._clock.publish(self._clock_msg(clock=time_from_ns(self._now_ns)))
                self._settle(timeout_per_message_s)
            self._publisher(message.topic, message.type_name).publish_serialized(message.data)
            self._settle(timeout_per_message_s)
            count += 1
        errors = sum(node.callback_errors for node in self._nodes)
        lost = [node.messages_lost for node in (*self._nodes, self._recorder)]
        result = LockstepResult(
            count,
            dict(self._counts),
            errors,
            decode_errors=sum(undecodable for _, undecodable in lost),
            dropped=sum(dropped for dropped, _ in lost),
            wall_s=time.perf_counter() - start,
        )
        if self._writer is not None:
            self._writer.close()
            result.output_paths = self._writer.paths
            self._writer = None
        return result

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        self._reader.close()
        self.executor.shutdown()
        self.context.close()

    def __enter__(self) -> Lockstep:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
