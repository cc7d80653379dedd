"""Subscriptions: a bounded queue of one topic's messages, filled from this process's publishers, from
shared memory and from Zenoh, and emptied by an executor that calls back.

Remote samples are queued as bytes and deserialized by the executor thread that takes them, so a
malformed sample is an error counted on its subscription, never an exception in a transport thread.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

from physpose.bus.keys import parse_attachment, topic_pattern, type_name_from_dds
from physpose.bus.messages import SerializedMessage
from physpose.bus.queue import MessageQueue
from physpose.bus.router import Endpoint, NodeHandle
from physpose.interfaces import InterfaceError, dds_type_name, deserialize, serialize, type_hash
from physpose.qos import Durability, QoS, Reliability

__all__ = ["Subscription"]

_log = logging.getLogger("physpose.bus")


class Subscription(Endpoint):
    """A bounded queue of incoming messages of one topic; an executor takes them and calls back."""

    KIND = "MS"

    def __init__(
        self,
        node: NodeHandle,
        topic: str,
        type_name: str,
        qos: QoS,
        callback: Callable[[Any], None],
        *,
        raw: bool = False,
        logger: logging.Logger | None = None,
    ) -> None:
        super().__init__(node, topic, type_name, qos)
        self.callback = callback
        self.raw = raw
        self.queue: MessageQueue[Any] = MessageQueue(qos.depth)
        self.decode_errors = 0  # payloads that could not be deserialized (their messages are lost)
        self.type_mismatches = 0  # messages of a publisher of another type (dropped, logged once per type)
        self.last_decode_error = ""
        self._logger = logger or _log
        self._rejected: set[str] = set()
        self._seen: dict[bytes, int] = {}  # a remote publisher's (GID) last sequence, when shared memory is on
        self._seen_lock = threading.Lock()
        bus = node.bus
        self._suffix = f"/{dds_type_name(type_name)}/{type_hash(type_name)}"
        self._shm: Any = None  # a ShmReceiver when shared memory is on
        self._register()
        if bus.session is not None:
            import zenoh

            pattern = topic_pattern(bus.domain_id, topic)
            if qos.durability is Durability.TRANSIENT_LOCAL:
                # as rmw_zenoh: history of `depth` samples from every publisher's cache, publishers that
                # appear later included; reliable ones also recover a lost last sample from heartbeats
                import zenoh.ext

                reliable = qos.reliability is Reliability.RELIABLE
                declared = zenoh.ext.declare_advanced_subscriber(
                    bus.session,
                    pattern,
                    self._on_history_sample,
                    allowed_origin=zenoh.Locality.REMOTE,
                    history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=qos.depth),
                    recovery=zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True) if reliable else None,
                    subscriber_detection=True,
                )
            else:
                declared = bus.session.declare_subscriber(
                    pattern, self._on_sample, allowed_origin=zenoh.Locality.REMOTE
                )
            self._extras.append(declared)
            self._announce()
        if bus.same_host is not None:
            self._shm = bus.same_host.subscription(self)
        for publisher in bus._publishers.get(topic, ()):
            if publisher._transient:
                for cached in publisher._cache:
                    if isinstance(cached, SerializedMessage) or raw:
                        item = (
                            cached
                            if isinstance(cached, SerializedMessage)
                            else SerializedMessage(serialize(cached, publisher.type_name), publisher.type_name)
                        )
                        self.queue.push(item)
                    else:
                        self.queue.push(cached)

    @property
    def errors(self) -> int:
        """Messages lost to this subscription's callback: undecodable ones and ones of another type."""
        return self.decode_errors + self.type_mismatches

    # Runs on a Zenoh thread: only copy the bytes out and queue them.
    def _on_sample(self, sample: Any) -> None:
        key = str(sample.key_expr)
        if not key.endswith(self._suffix):
            chunks = key.rsplit("/", 2)
            try:
                other = type_name_from_dds(chunks[1])
            except (ValueError, IndexError):
                other = chunks[-2] if len(chunks) > 1 else key
            self._reject(other if other != self.type_name else f"{other} ({chunks[-1]})", "a remote publisher")
            return
        stamp, sequence = 0, 0
        if sample.attachment is not None:
            parsed = parse_attachment(sample.attachment.to_bytes())
            if parsed is not None:
                sequence, stamp, gid = parsed
                if self._shm is not None and not self._fresh(gid, sequence):
                    return  # it came through shared memory first
        self.queue.push(SerializedMessage(sample.payload.to_bytes(), self.type_name, stamp, sequence))

    def _fresh(self, gid: bytes, sequence: int) -> bool:
        """With shared memory on, a message may come both ways: only the first of a (GID, sequence) counts."""
        with self._seen_lock:
            if sequence <= self._seen.get(gid, 0):
                return False
            self._seen[gid] = sequence
            return True

    def _on_history_sample(self, sample: Any) -> None:
        # A cache query also reaches this process's own transient-local publishers, whose messages
        # this subscription already got in-process: skip those (known by their publisher GID).
        if sample.attachment is not None:
            parsed = parse_attachment(sample.attachment.to_bytes())
            if parsed is not None and parsed[2] in self.node.bus._local_gids:
                return
        self._on_sample(sample)

    def take(self) -> Any | None:
        """The oldest queued message, deserialized unless raw; None when empty or malformed."""
        item = self.queue.pop()
        if item is None or self.raw or not isinstance(item, SerializedMessage):
            return item
        try:
            return deserialize(item.data, self.type_name)
        except InterfaceError as err:
            self._error(f"{err} on {self.topic}")
            return None

    def _error(self, text: str) -> None:
        """Counts an undecodable payload; its node logs and reports the count (Node.check_subscriptions)."""
        self.decode_errors += 1
        self.last_decode_error = text
        if self.queue.on_ready is not None:
            self.queue.on_ready()  # wake the executor so that it reports even when nothing else comes

    def _reject(self, other_type: str, source: str) -> None:
        self.type_mismatches += 1
        if other_type not in self._rejected:
            self._rejected.add(other_type)
            self._logger.error(
                "topic %s: %s sends %s but this subscription expects %s; message dropped",
                self.topic,
                source,
                other_type,
                self.type_name,
            )

    @property
    def dropped(self) -> int:
        return self.queue.dropped

    def _route(self) -> None:
        self.node.bus._register_subscription(self)

    def _unroute(self) -> None:
        self.node.bus._unregister_subscription(self)

    def destroy(self) -> None:
        if self._shm is not None:
            self._shm.close()
            self._shm = None
        super().destroy()
