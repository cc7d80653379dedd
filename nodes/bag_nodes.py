"""Recording and playing bags as nodes: `Recorder` writes topics into MCAP, `Player` publishes a bag.

Both handle raw CDR only. The recorder subscribes with `raw=True` and hands the bytes to a writer
thread behind a bounded queue (the callback never waits for the disk; overflow is dropped and counted);
the player publishes the stored bytes with `publish_serialized`, on the bag's timeline scaled by
`rate`. `physpose bag record` and `physpose bag play` run them; they also compose into containers.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from datetime import datetime
from functools import partial
from typing import Any

from physpose.bag import (
    BagError,
    BagReader,
    BagWriter,
    Compression,
    SplitPolicy,
    ThreadedWriter,
    WriterOptions,
    WriterStats,
    register_definitions,
)
from physpose.bus import Publisher, SerializedMessage, Subscription
from physpose.interfaces import time_from_ns, typestore
from physpose.interfaces.messages import Clock
from physpose.names import InvalidNameError
from physpose.node import GraphWatcher, Node, NodeOptions, ParameterError, param
from physpose.node.parameters import OFF
from physpose.qos import DEFAULT, Durability, QoS, Reliability

__all__ = ["Player", "PlayerParams", "Recorder", "RecorderParams", "RecorderStats", "TickSchedule"]


def default_bag_name() -> str:
    return datetime.now().strftime("bag_%Y_%m_%d-%H_%M_%S.mcap")


@dataclass
class RecorderParams:
    output: str = param("", "bag file to write (default bag_<date>-<time>.mcap in the working directory)")
    topics: list[str] = param([], "topics to record (they are subscribed when a publisher appears)")
    all_topics: bool = param(False, "record every topic that has a publisher")
    exclude: list[str] = param([], "topics never recorded")
    compression: str = param("none", "MCAP chunk compression: none, zstd or lz4")
    chunk_size: int = param(1024 * 1024, "bytes per MCAP chunk", low=1)
    max_bag_size: int = param(0, "start a new file after this many bytes", low=1, special={0: f"{OFF}: one file"})
    max_bag_duration: float = param(
        0.0, "start a new file after this many seconds", above=0.0, special={0.0: f"{OFF}: one file"}
    )
    queue_mb: int = param(512, "MiB of messages waiting for the disk; beyond that messages are dropped", low=1)
    depth: int = param(100, "subscription queue depth per topic", low=1)
    discovery_period: float = param(
        2.0,
        "seconds between looks at the graph when nothing announced a change (changes are looked at at once)",
        above=0.0,
    )


@dataclass(frozen=True)
class RecorderStats:
    topics: dict[str, str]  # recorded topic -> type
    writer: WriterStats
    dropped_by_subscriptions: int  # keep-last overflow before the recorder took them

    @property
    def dropped(self) -> int:
        return self.writer.dropped + self.dropped_by_subscriptions


class Recorder(Node):
    """Records topics into an MCAP bag (ros2 profile) as raw CDR; stopping it finishes the file."""

    Params = RecorderParams
    params: RecorderParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("recorder", options)
        p = self.params
        if not p.all_topics and not p.topics:
            raise ParameterError("parameter topics: give the topics to record, or all_topics:=true")
        split = SplitPolicy(
            max_bytes=p.max_bag_size or None,
            max_duration_ns=round(p.max_bag_duration * 1e9) or None,
        )
        options_ = WriterOptions(compression=Compression.parse(p.compression), chunk_size=p.chunk_size, split=split)
        self.output = p.output or default_bag_name()
        self._writer = ThreadedWriter(BagWriter(self.output, options_), max_queue_bytes=p.queue_mb * 1024 * 1024)
        self._wanted = {self.resolve_topic(t) for t in p.topics}
        self._excluded = {self.resolve_topic(t) for t in p.exclude}
        self._lock = threading.Lock()
        self._subs: dict[str, Subscription] = {}
        self._types: dict[str, str] = {}
        self._warned: set[str] = set()
        self._stop = threading.Event()
        self._final: WriterStats | None = None
        # looks at the graph when a liveliness token comes or goes (and every discovery_period anyway)
        self._discovery = GraphWatcher(
            self.context.bus,
            self.discover,
            self.params.discovery_period,
            "recorder-discovery",
            lambda err: self._warn_once(f"discovery:{type(err).__name__}", f"graph query failed: {err}"),
        )

    # -- discovery ---------------------------------------------------------------------------------

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def discover(self) -> list[str]:
        """Subscribes to the publishers' topics that are wanted and not yet recorded; returns them."""
        publishers = self.context.bus.publishers(exclude_node=self.fully_qualified_name)
        started = []
        for topic, endpoints in sorted(publishers.items()):
            if topic in self._subs or topic in self._excluded:
                continue
            if not self.params.all_topics and topic not in self._wanted:
                continue
            types = sorted({e.type_name for e in endpoints})
            if len(types) > 1:
                self._warn_once(f"types:{topic}", f"{topic} is published with types {types}; recording {types[0]}")
            msg_type = types[0]
            if msg_type not in typestore().types:
                self._warn_once(f"type:{topic}", f"cannot record {topic}: type {msg_type} is unknown here")
                continue
            offered: list[QoS] = []
            for e in endpoints:
                q = QoS.from_rmw_zenoh_string(e.qos)
                if q is not None and e.type_name == msg_type and q not in offered:
                    offered.append(q)
            self._record(topic, msg_type, offered)
            started.append(topic)
        return started

    def _record(self, topic: str, msg_type: str, offered: list[QoS]) -> None:
        # Request what every publisher can serve (rosbag2's rule): reliable / transient local only if all are.
        reliable = bool(offered) and all(q.reliability is Reliability.RELIABLE for q in offered)
        transient = bool(offered) and all(q.durability is Durability.TRANSIENT_LOCAL for q in offered)
        qos = QoS(
            depth=self.params.depth,
            reliability=Reliability.RELIABLE if reliable else Reliability.BEST_EFFORT,
            durability=Durability.TRANSIENT_LOCAL if transient else Durability.VOLATILE,
        )
        with self._lock:
            if topic in self._subs or self._stop.is_set():
                return
            self._writer.add_channel(topic, msg_type, offered)  # queued ahead of the topic's messages
            self._subs[topic] = self.create_subscription(
                msg_type, topic, partial(self._on_message, topic), qos, raw=True
            )
            self._types[topic] = msg_type
        self.get_logger().info("recording %s [%s]", topic, msg_type)

    # -- messages ----------------------------------------------------------------------------------

    def _on_message(self, topic: str, msg: SerializedMessage) -> None:
        now = self.now_ns()
        self._writer.write(topic, now, msg.data, msg.source_timestamp_ns or now)

    def stats(self) -> RecorderStats:
        with self._lock:
            subs = dict(self._subs)
            types = dict(self._types)
        return RecorderStats(
            topics=types,
            writer=self._final or self._writer.stats(),
            dropped_by_subscriptions=sum(s.dropped for s in subs.values()),
        )

    @property
    def paths(self) -> list[str]:
        return [str(p) for p in self._writer.writer.paths]

    def destroy_node(self) -> None:
        """Stops subscribing, records what is still queued, and finishes the bag (a complete file)."""
        self._stop.set()
        self._discovery.close()
        super().destroy_node()
        with self._lock:
            subs = dict(self._subs)
        for topic, sub in subs.items():
            while (item := sub.take()) is not None:
                self._on_message(topic, item)
        if self._final is None:
            try:
                self._final = self._writer.close()
            except BagError as err:
                self.get_logger().error("%s", err)
                self._final = self._writer.stats()
                raise


class TickSchedule:
    """Ticks at absolute times start + k·period (k = 0, 1, ...): a late tick never delays the next ones.

    `deadline` is where tick `index` is due, computed from the start each time (no summed rounding);
    `advance(now)` moves past the tick just done and, when `now` is already more than a period past
    the next deadline, skips the ticks that are over, counting them in `skipped`.
    """

    def __init__(self, start_ns: int, rate_hz: float) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"tick rate must be a finite number of Hz > 0, not {rate_hz}")
        self.start_ns, self.rate_hz = start_ns, rate_hz
        self.index = 0
        self.skipped = 0

    def at(self, k: int) -> int:
        return self.start_ns + round(k * 1e9 / self.rate_hz)

    @property
    def deadline(self) -> int:
        return self.at(self.index)

    def advance(self, now_ns: int) -> int:
        """After tick `index` was done at `now_ns`: the next deadline (ticks already over are skipped)."""
        self.index += 1
        late = now_ns - self.deadline
        period = 1e9 / self.rate_hz
        if late > period:
            skip = int(late // period)
            self.index += skip
            self.skipped += skip
        return self.deadline


@dataclass
class PlayerParams:
    bag: list[str] = param([], "the bag: MCAP file(s) of one recording, a .db3 file or a rosbag2 directory")
    rate: float = param(1.0, "playback speed factor (2.0: twice as fast)", above=0.0)
    loop: bool = param(False, "start over when the end is reached")
    start_offset: float = param(0.0, "seconds of the bag to skip", low=0.0)
    topics: list[str] = param([], "topics to play (empty: every topic)")
    clock: float = param(
        0.0, "publish /clock at this rate in Hz, following the bag's time", above=0.0, special={0.0: OFF}
    )
    delay: float = param(0.0, "seconds to wait before the first message", low=0.0)
    wait_matching: float = param(
        0.0, "wait up to this many seconds for every topic (and each of wait_subscribed) to have a subscriber", low=0.0
    )
    wait_subscribed: list[str] = param(
        [],
        "with wait_matching: topics it does not play that must also have a subscription in the graph first "
        "(the inputs of nodes in other processes, so that a slow-starting process does not miss the bag); "
        "empty entries are skipped (a launch file's conditional ones)",
    )


class Player(Node):
    """Publishes a bag's messages (raw CDR) on the bag's timeline, with the recorded QoS."""

    Params = PlayerParams
    params: PlayerParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("player", options)
        p = self.params
        if not p.bag:
            raise ParameterError("parameter bag: give the bag to play")
        try:  # resolved once; a bad name is an error at start-up, not a silent wait
            self._wait_subscribed = [self.resolve_topic(t) for t in p.wait_subscribed if t]
        except InvalidNameError as err:
            raise ParameterError(f"parameter wait_subscribed: {err}") from err
        self.reader = BagReader(p.bag)
        log = self.get_logger()
        for warning in self.reader.warnings:
            log.warning("%s", warning)
        wanted = set(p.topics)
        if unknown := sorted(wanted - set(self.reader.topics)):
            log.warning("the bag has no topic %s", ", ".join(unknown))
        infos = [i for t, i in sorted(self.reader.topics.items()) if not wanted or t in wanted]
        added, problems = register_definitions(infos)
        if added:
            log.info("types taken from the bag: %s", ", ".join(added))
        for problem in problems:
            log.warning("%s", problem)
        self._publishers: dict[str, Publisher] = {}
        for info in infos:
            if info.message_encoding != "cdr" or info.type_name not in typestore().types:
                log.warning("skipping %s: %s messages of type %r", info.topic, info.message_encoding, info.type_name)
                continue
            qos = info.offered_qos[0] if info.offered_qos else DEFAULT
            self._publishers[info.topic] = self.create_publisher(info.type_name, info.topic, qos)
        self._clock_pub = self.create_publisher(Clock, "/clock") if p.clock > 0 else None
        self._clock_cls = Clock
        self.published: dict[str, int] = dict.fromkeys(self._publishers, 0)
        self.loops = 0
        self.error: BaseException | None = None
        self.done = threading.Event()
        self._stop = threading.Event()
        self.clock_schedule: TickSchedule | None = None  # /clock at start + k / clock (monotonic ns), per play
        self.clock_published = 0
        self.clock_skipped = 0  # /clock ticks skipped because the player was late by more than a period
        self._thread = threading.Thread(target=self._run, name="player", daemon=True)
        self._thread.start()

    @property
    def topics(self) -> dict[str, str]:
        """Topics being played (as published, after remapping) -> type."""
        return {pub.topic: pub.type_name for pub in self._publishers.values()}

    def _publish_clock(self, bag_ns: int) -> None:
        if self._clock_pub is not None:
            self._clock_pub.publish(self._clock_cls(clock=time_from_ns(bag_ns)))
            self.clock_published += 1

    def _wait_until(self, wall_ns: int, bag_time: Any) -> bool:
        """Sleeps until `wall_ns` (monotonic), publishing /clock on the way; False when stopped."""
        ticks = self.clock_schedule
        while True:
            now = time.monotonic_ns()
            if self._stop.is_set():
                return False
            if ticks is not None and now >= ticks.deadline:
                self._publish_clock(bag_time(now))
                before = ticks.skipped
                ticks.advance(time.monotonic_ns())
                self.clock_skipped += ticks.skipped - before  # over every play of a looping bag
            if now >= wall_ns:
                return True
            until = wall_ns if ticks is None else min(wall_ns, ticks.deadline)
            self._stop.wait(max(until - now, 0) / 1e9)

    def _run(self) -> None:
        p = self.params
        try:
            if p.wait_matching > 0:
                self._wait_for_subscribers(time.monotonic() + p.wait_matching)
            if p.delay > 0 and self._stop.wait(p.delay):
                return
            while not self._stop.is_set():
                if not self._play_once() or not p.loop:
                    break
                self.loops += 1
        except BagError as err:
            self.error = err
            self.get_logger().error("%s", err)
        finally:
            self.done.set()

    def _wait_for_subscribers(self, deadline: float) -> None:
        """Until every played topic has a subscriber and each of wait_subscribed has one in the graph, or the
        deadline (then it plays anyway, and says which were missing)."""
        missing: list[str] = []
        while not self._stop.is_set():
            missing = [pub.topic for pub in self._publishers.values() if not pub.subscription_count]
            if not missing and self._wait_subscribed:  # the graph query only once the cheap local count holds
                subscribed = self.subscriptions_by_topic()
                missing = [t for t in self._wait_subscribed if not subscribed[t]]
            if not missing or time.monotonic() >= deadline:
                break
            self._stop.wait(0.05)
        if missing and not self._stop.is_set():
            self.get_logger().warning(
                "playing after %.1f s (wait_matching) with no subscriber yet on %s",
                self.params.wait_matching,
                ", ".join(missing),
            )

    def _play_once(self) -> bool:
        """Plays the bag once; returns whether anything was played."""
        p = self.params
        offset = round(p.start_offset * 1e9)
        start_bag: int | None = None
        start_wall = 0

        def bag_time(wall_ns: int) -> int:
            return (start_bag or 0) + round((wall_ns - start_wall) * p.rate)

        for message in self.reader.messages(topics=self._publishers, start_offset_ns=offset):
            if start_bag is None:
                start_bag, start_wall = message.log_time_ns, time.monotonic_ns()
                self._publish_clock(start_bag)
                if self._clock_pub is not None:  # tick 0 is this one
                    self.clock_schedule = TickSchedule(start_wall, p.clock)
                    self.clock_schedule.advance(start_wall)
            target = start_wall + round((message.log_time_ns - start_bag) / p.rate)
            if not self._wait_until(target, bag_time):
                return False
            self._publishers[message.topic].publish_serialized(message.data)
            self.published[message.topic] += 1
        return start_bag is not None

    def wait(self, timeout_s: float | None = None) -> bool:
        """Waits for the end of the bag (never, when looping); returns whether it ended."""
        return self.done.wait(timeout_s)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)

    def destroy_node(self) -> None:
        self.stop()
        super().destroy_node()
        self.reader.close()
