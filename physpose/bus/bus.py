"""The process's message bus: in-process zero-copy delivery, and Zenoh between processes.

A publisher hands its message object to every subscription of the same process (nothing is
serialized); it serializes to CDR only when a raw subscription or a remote subscriber wants bytes.
Remote samples are queued as bytes and deserialized by the executor thread that takes them, so a
malformed sample is an error counted on its subscription, never an exception in a transport thread.
"""

from __future__ import annotations

import hashlib
import itertools
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from physpose.bus.keys import (
    LIVELINESS_PREFIX,
    EndpointToken,
    NodeToken,
    attachment,
    data_key,
    parse_attachment,
    parse_token,
    topic_pattern,
    type_name_from_dds,
)
from physpose.bus.queue import MessageQueue
from physpose.bus.shm import ShmError
from physpose.bus.zenoh_session import ZenohSettings, open_session
from physpose.errors import PhysposeError
from physpose.interfaces import (
    InterfaceError,
    dds_type_name,
    deserialize,
    serialize,
    serialize_into,
    serialized_size,
    type_hash,
)
from physpose.interfaces.flatcdr import write_prefix
from physpose.interfaces.loaned import LoanLayout, loan_layout
from physpose.qos import Durability, QoS, Reliability

if TYPE_CHECKING:
    from physpose.bus.same_host import SameHost

__all__ = ["Bus", "BusError", "EndpointInfo", "LoanedMessage", "NodeHandle", "Publisher", "SerializedMessage",
           "Subscription"]

_log = logging.getLogger("physpose.bus")

MISS_HEARTBEAT_S = 0.5  # sporadic sample-miss heartbeat of reliable transient-local publishers (rmw_zenoh's period)


class BusError(PhysposeError):
    """Misuse of the bus: a message of the wrong type, a closed bus, an unreachable Zenoh network."""


@dataclass(frozen=True, slots=True)
class SerializedMessage:
    """CDR bytes of one message, as raw subscriptions (recorders) receive them.

    source_timestamp_ns: the publisher's clock at publishing (from the rmw_zenoh attachment, or the
    local publish call); sequence: the publisher's sequence number, rising from 1.
    """

    data: bytes | bytearray | memoryview
    type_name: str
    source_timestamp_ns: int = 0
    sequence: int = 0


@dataclass(frozen=True)
class EndpointInfo:
    """A publisher or subscription somewhere on the network (from liveliness tokens)."""

    kind: str  # "publisher" | "subscription"
    topic: str
    type_name: str
    node: str  # fully qualified
    qos: str
    local: bool


@dataclass
class NodeHandle:
    """A node's registration on the bus: its id and its liveliness token."""

    bus: Bus
    name: str
    namespace: str
    node_id: int
    _token: Any = None
    entities: list[_Endpoint] = field(default_factory=list)

    @property
    def fully_qualified_name(self) -> str:
        return f"{self.namespace.rstrip('/')}/{self.name}"

    def close(self) -> None:
        for entity in list(self.entities):
            entity.destroy()
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        self.bus._nodes.pop(self.node_id, None)


def _payload(data: bytes | bytearray | memoryview) -> bytes | bytearray:
    """Zenoh takes bytes (by reference) or bytearray (copied); a whole-object memoryview passes its object."""
    if isinstance(data, memoryview):
        if isinstance(data.obj, bytes | bytearray) and len(data.obj) == data.nbytes:
            return data.obj
        return data.tobytes()
    return data


class _Endpoint:
    """What publishers and subscriptions share: identity, registration, and their Zenoh declarations."""

    KIND: ClassVar[str]  # rmw_zenoh's entity kind: "MP" publisher, "MS" subscription

    def __init__(self, node: NodeHandle, topic: str, type_name: str, qos: QoS) -> None:
        self.node = node
        self.topic = topic
        self.type_name = type_name
        self.qos = qos
        self._entity_id = node.bus._next_id()
        self._extras: list[Any] = []  # Zenoh declarations, undeclared (last first) by destroy()

    def _announce(self) -> None:
        """The liveliness token through which graph tools, and ROS 2 on rmw_zenoh, see this endpoint."""
        bus, node = self.node.bus, self.node
        token = EndpointToken(
            bus.domain_id,
            bus.zid,
            node.node_id,
            self._entity_id,
            self.KIND,
            node.namespace,
            node.name,
            self.topic,
            self.type_name,
            self.qos.rmw_zenoh_string(),
        )
        self._extras.append(bus._declare_token(token))

    def _register(self) -> None:
        self.node.bus._register(self)
        self.node.entities.append(self)

    def destroy(self) -> None:
        self.node.bus._unregister(self)
        for extra in reversed(self._extras):
            extra.undeclare()
        self._extras.clear()
        if self in self.node.entities:
            self.node.entities.remove(self)


class Publisher(_Endpoint):
    """Sends a topic's messages: objects to this process's subscriptions, CDR bytes over Zenoh.

    Over Zenoh it is declared as rmw_zenoh declares its publishers: congestion control DROP (physpose
    has keep-last history only; rmw_zenoh blocks only for reliable + keep-all), so a slow or stalled
    subscriber never blocks it. Transient local: a zenoh-ext AdvancedPublisher with a cache of `depth`
    samples and publisher detection, plus sample-miss heartbeats when reliable, which late-joining
    AdvancedSubscribers (rmw_zenoh's and physpose's) query at `<key>/@adv/pub/<zid>/**`.
    """

    KIND = "MP"

    def __init__(self, node: NodeHandle, topic: str, type_name: str, qos: QoS) -> None:
        super().__init__(node, topic, type_name, qos)
        self.published = 0
        self.zenoh_sent = 0  # of them, also put on Zenoh
        self.shm_sent = 0  # of them, also sent through shared memory
        self.gid = hashlib.blake2b(f"{node.bus.zid}/{self._entity_id}".encode(), digest_size=16).digest()
        self._cache: deque[SerializedMessage | Any] = deque(maxlen=qos.depth)
        self._transient = qos.durability is Durability.TRANSIENT_LOCAL
        self._zpub: Any = None
        self._remote_matching = False  # kept by a matching listener: asking Zenoh costs ~50 µs a publish
        self._zenoh_needed = True  # False while every remote subscriber gets shared memory (same_host)
        bus = node.bus
        self._shm = bus.same_host.publisher(self) if bus.same_host is not None else None
        if bus.session is not None:
            import zenoh

            key = data_key(bus.domain_id, topic, type_name)
            reliable = qos.reliability is Reliability.RELIABLE
            options: dict[str, Any] = {
                "encoding": zenoh.Encoding.APPLICATION_CDR,
                "reliability": zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT,
                "congestion_control": zenoh.CongestionControl.DROP,
                "express": True,
                "allowed_destination": zenoh.Locality.REMOTE,
            }
            if self._transient:
                import zenoh.ext

                heartbeat = zenoh.ext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=MISS_HEARTBEAT_S)
                try:
                    self._zpub = zenoh.ext.declare_advanced_publisher(
                        bus.session,
                        key,
                        **options,
                        cache=zenoh.ext.CacheConfig(qos.depth),
                        publisher_detection=True,
                        sample_miss_detection=heartbeat if reliable else None,
                    )
                except zenoh.ZError as err:  # e.g. a user's Zenoh config without timestamping
                    reason = str(err).split(" at /")[0].rstrip(". ")
                    raise BusError(f"publisher on {topic}: cannot declare its transient-local cache: {reason}") from err
                # an AdvancedPublisher has no matching status in zenoh-python: a plain publisher on the
                # same key, which never sends, tells whether any remote subscriber matches
                matcher = bus.session.declare_publisher(key, allowed_destination=zenoh.Locality.REMOTE)
                self._extras.append(matcher)
            else:
                self._zpub = matcher = bus.session.declare_publisher(key, **options)
            self._extras.append(matcher.declare_matching_listener(self._on_matching))
            self._remote_matching = bool(matcher.matching_status.matching)
            self._announce()
        self._register()

    def publish(self, msg: Any) -> None:
        """Delivers `msg` itself to local subscriptions and its CDR bytes to remote ones."""
        if getattr(msg, "__msgtype__", None) != self.type_name:
            raise BusError(
                f"publisher on {self.topic} sends {self.type_name}, got {type(msg).__module__}.{type(msg).__name__}"
            )
        self._send(msg, None)

    def publish_serialized(self, data: bytes | bytearray | memoryview) -> None:
        """Publishes CDR bytes as they are (bag players); local subscribers get them deserialized."""
        self._send(None, data)

    def _shm_wanted(self) -> bool:
        """Whether a subscription of another process has opened this publisher's shared-memory service."""
        if self._shm is None:
            return False
        local = sum(1 for s in self.node.bus._local_subscriptions.get(self.topic, ())
                    if s._shm is not None and s.type_name == self.type_name)  # fmt: skip
        return self._shm.subscriber_count > local

    def _zenoh_wanted(self) -> bool:
        return self._zpub is not None and (self._transient or (self._remote_matching and self._zenoh_needed))

    @property
    def can_loan(self) -> bool:
        """Whether a loaned message would lie in shared memory now: a subscription of another process reads
        this topic that way (rclcpp's can_loan_messages); else a loan is private memory, no better than a message."""
        return self._shm_wanted()

    def borrow_loaned_message(self, count: int) -> LoanedMessage:
        """A message of this publisher's type whose last field, an array of `count` elements, lies in shared memory
        when another process's subscription reads it that way (else in private memory): fill it in place, set
        the other fields, then `publish_loaned` it (or `return_loan`). Types: those whose last field is an array
        of a primitive of at most 4 bytes (Image, CompressedImage, OpticalFlow)."""
        layout = loan_layout(self.type_name)
        if layout is None:
            raise BusError(f"publisher on {self.topic}: {self.type_name} is not loanable (its last field is not an "
                           "array of a primitive of at most 4 bytes)")  # fmt: skip
        if count < 0:
            raise BusError(f"publisher on {self.topic}: cannot loan {count} elements")
        shm_loan = None
        if self._shm_wanted():
            assert self._shm is not None
            shm_loan = self._shm.loan(layout.buffer_bytes(count))
            start = layout.array_offset()
            array = shm_loan.array[start : start + count * layout.dtype.itemsize].view(layout.dtype)
        else:
            array = np.empty(count, dtype=layout.dtype)
        return LoanedMessage(self, layout.new_message(array), layout, count, shm_loan)

    def publish_loaned(self, loan: LoanedMessage) -> None:
        """Publishes a loaned message: in shared memory its CDR is written around the array, which is not copied
        (a copy goes to this process's subscriptions and to Zenoh only when some subscriber there needs it)."""
        if loan.publisher is not self or loan.done:
            raise BusError(f"publisher on {self.topic}: this loan is not one of its open ones")
        msg, layout = loan.msg, loan.layout
        if loan.shm is None:
            loan.done = True
            self.publish(msg)
            return
        bus = self.node.bus
        if bus.closed:
            raise BusError(f"publisher on {self.topic}: the bus is closed")
        at = layout.array_offset()
        end = at + loan.count * layout.dtype.itemsize
        setattr(msg, layout.field, np.empty(0, dtype=layout.dtype))  # the message lets go of shared memory
        try:
            loan.shm.check()
            start = write_prefix(loan.shm.array, msg, layout, loan.count)
        except (ShmError, InterfaceError) as err:  # the loan stays open, with its array back in the message
            setattr(msg, layout.field, loan.shm.array[at:end].view(layout.dtype))
            raise BusError(f"publisher on {self.topic}: {err}") from err
        loan.done = True
        local = bool(bus._local_subscriptions.get(self.topic)) or self._transient
        zenoh = self._zenoh_wanted()
        data = bytes(loan.shm.array[start:end]) if local or zenoh else None  # their copy
        self.published += 1
        self.shm_sent += 1
        stamp = time.time_ns()
        loan.shm.send(start, end - start, self.published, stamp, self.gid)
        if data is not None:
            self._deliver(None, data, stamp, zenoh=zenoh)

    def _send(self, msg: Any, data: bytes | bytearray | memoryview | None) -> None:
        bus = self.node.bus
        if bus.closed:
            raise BusError(f"publisher on {self.topic}: the bus is closed")
        self.published += 1
        stamp = time.time_ns()
        zenoh = self._zenoh_wanted()
        if self._shm_wanted():
            assert self._shm is not None
            self.shm_sent += 1
            if data is None and not zenoh:  # CDR written straight into the shared-memory sample
                loan = self._shm.loan(serialized_size(msg, self.type_name))
                n = serialize_into(loan.array, msg, self.type_name)
                loan.send(0, n, self.published, stamp, self.gid)
            else:
                if data is None:
                    data = serialize(msg, self.type_name)
                self._shm.send_bytes(data, self.published, stamp, self.gid)
        self._deliver(msg, data, stamp, zenoh=zenoh)

    def _deliver(
        self, msg: Any, data: bytes | bytearray | memoryview | None, stamp: int, *, zenoh: bool
    ) -> None:
        """This process's subscriptions, the transient-local cache, and Zenoh."""
        bus = self.node.bus
        for sub in bus._local_subscriptions.get(self.topic, ()):
            if sub.type_name != self.type_name:
                sub._reject(self.type_name, "a local publisher")
            elif sub.raw:
                if data is None:
                    data = serialize(msg, self.type_name)
                sub.queue.push(SerializedMessage(data, self.type_name, stamp, self.published))
            else:
                if msg is None:
                    try:
                        msg = deserialize(data, self.type_name)  # type: ignore[arg-type]
                    except InterfaceError as err:
                        sub._error(f"{err} from a local publisher")
                        continue
                sub.queue.push(msg)
        if self._transient:
            self._cache.append(msg if msg is not None else SerializedMessage(data, self.type_name))  # type: ignore[arg-type]
        if zenoh:
            self.zenoh_sent += 1
            if data is None:
                data = serialize(msg, self.type_name)
            payload = _payload(data)
            self._zpub.put(payload, attachment=attachment(self.published, stamp, self.gid))

    def _on_matching(self, status: Any) -> None:
        self._remote_matching = bool(status.matching)

    @property
    def subscription_count(self) -> int:
        """Local subscriptions plus 1 if any remote subscriber matches."""
        local = len(self.node.bus._local_subscriptions.get(self.topic, ()))
        remote = 1 if self._remote_matching else 0
        return local + remote

    def destroy(self) -> None:
        super().destroy()
        if self._zpub is not None:
            self._zpub.undeclare()
            self._zpub = None
        if self._shm is not None:
            self.node.bus.same_host.forget(self)  # type: ignore[union-attr]
            self._shm.close()
            self._shm = None


@dataclass
class LoanedMessage:
    """A message whose last array lies in a publisher's loan (Publisher.borrow_loaned_message)."""

    publisher: Publisher
    msg: Any
    layout: LoanLayout
    count: int
    shm: Any = None  # the shared-memory loan, or None for private memory
    done: bool = False

    def shm_release(self, msg: Any) -> None:
        setattr(msg, self.layout.field, np.empty(0, dtype=self.layout.dtype))
        if self.shm is not None:
            self.shm.release()

    def __enter__(self) -> LoanedMessage:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self.done:  # left without publishing: back to the pool
            self.done = True
            self.shm_release(self.msg)


class Subscription(_Endpoint):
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
        self._shm: Any = None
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

    def destroy(self) -> None:
        if self._shm is not None:
            self._shm.close()
            self._shm = None
        super().destroy()


class Bus:
    """One per process: the in-process router, and the Zenoh session when `zenoh` is given."""

    def __init__(self, zenoh: ZenohSettings | None = None) -> None:
        self.domain_id = zenoh.domain_id if zenoh else 0
        self.session: Any = None
        self.role = "in-process"
        self.closed = False
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        # topic -> tuple, replaced on change so that publishing never takes a lock
        self._local_subscriptions: dict[str, tuple[Subscription, ...]] = {}
        self._publishers: dict[str, tuple[Publisher, ...]] = {}
        self._local_gids: frozenset[bytes] = frozenset()  # of this process's publishers (read by Zenoh threads)
        self._nodes: dict[int, NodeHandle] = {}
        self._graph_listeners: list[Callable[[], None]] = []
        self._graph_subscriber: Any = None
        self.same_host: SameHost | None = None
        if zenoh is not None:
            try:
                self.session, self.role = open_session(zenoh)
            except Exception as err:
                raise BusError(str(err)) from err
        self.zid = str(self.session.zid()) if self.session is not None else f"local{id(self):x}"
        if zenoh is not None and zenoh.shm:
            from physpose.bus.same_host import SameHost

            try:
                self.same_host = SameHost(self)
            except ShmError as err:
                self.close()
                raise BusError(str(err)) from err

    def _next_id(self) -> int:
        return next(self._ids)

    def _declare_token(self, token: NodeToken | EndpointToken) -> Any:
        return self.session.liveliness().declare_token(token.key())

    def declare_node(self, name: str, namespace: str) -> NodeHandle:
        if self.closed:
            raise BusError("the bus is closed")
        handle = NodeHandle(self, name, namespace, self._next_id())
        if self.session is not None:
            handle._token = self._declare_token(NodeToken(self.domain_id, self.zid, handle.node_id, namespace, name))
        self._nodes[handle.node_id] = handle
        return handle

    def _table(self, endpoint: _Endpoint) -> dict[str, tuple[Any, ...]]:
        return self._publishers if isinstance(endpoint, Publisher) else self._local_subscriptions

    def _register(self, endpoint: _Endpoint) -> None:
        with self._lock:
            table = self._table(endpoint)
            table[endpoint.topic] = (*table.get(endpoint.topic, ()), endpoint)
            if isinstance(endpoint, Publisher):
                self._local_gids = self._local_gids | {endpoint.gid}
        self._graph_changed()

    def _unregister(self, endpoint: _Endpoint) -> None:
        with self._lock:
            table = self._table(endpoint)
            table[endpoint.topic] = tuple(e for e in table.get(endpoint.topic, ()) if e is not endpoint)
            if isinstance(endpoint, Publisher):
                self._local_gids = self._local_gids - {endpoint.gid}
        self._graph_changed()

    def add_graph_listener(self, callback: Callable[[], None]) -> Callable[[], None]:
        """Calls `callback` whenever a node, publisher or subscription appears or goes, here or on the
        network (from a Zenoh thread: keep it short, e.g. set an Event). Returns the function that removes it.
        """
        with self._lock:
            self._graph_listeners.append(callback)
            if self.session is not None and self._graph_subscriber is None:
                self._graph_subscriber = self.session.liveliness().declare_subscriber(
                    f"{LIVELINESS_PREFIX}/{self.domain_id}/**", lambda sample: self._graph_changed()
                )

        def remove() -> None:
            with self._lock:
                if callback in self._graph_listeners:
                    self._graph_listeners.remove(callback)

        return remove

    def _graph_changed(self) -> None:
        for callback in list(self._graph_listeners):
            callback()

    def endpoints(self, timeout_s: float = 1.0) -> list[EndpointInfo]:
        """Every publisher and subscription: this process's, and the network's when Zenoh is on."""
        found = []
        for handle in list(self._nodes.values()):
            for entity in list(handle.entities):
                kind = "publisher" if isinstance(entity, Publisher) else "subscription"
                found.append(
                    EndpointInfo(
                        kind,
                        entity.topic,
                        entity.type_name,
                        handle.fully_qualified_name,
                        entity.qos.rmw_zenoh_string(),
                        True,
                    )
                )
        for token in self._remote_tokens(timeout_s):
            if isinstance(token, EndpointToken):
                kind = "publisher" if token.kind == "MP" else "subscription"
                node = f"{token.namespace.rstrip('/')}/{token.node_name}"
                found.append(EndpointInfo(kind, token.topic, token.type_name, node, token.qos, False))
        return found

    def publishers(self, exclude_node: str = "", timeout_s: float = 1.0) -> dict[str, list[EndpointInfo]]:
        """The graph's publishers by topic (those of the node `exclude_node` left out)."""
        found: dict[str, list[EndpointInfo]] = {}
        for e in self.endpoints(timeout_s):
            if e.kind == "publisher" and e.node != exclude_node:
                found.setdefault(e.topic, []).append(e)
        return found

    def node_names(self, timeout_s: float = 1.0) -> list[str]:
        """Fully qualified names of every node: this process's and the network's."""
        names = [h.fully_qualified_name for h in self._nodes.values()]
        names += [
            f"{t.namespace.rstrip('/')}/{t.name}" for t in self._remote_tokens(timeout_s) if isinstance(t, NodeToken)
        ]
        return sorted(names)

    def _remote_tokens(self, timeout_s: float) -> list[NodeToken | EndpointToken]:
        if self.session is None:
            return []
        tokens = []
        for reply in self.session.liveliness().get(f"{LIVELINESS_PREFIX}/{self.domain_id}/**", timeout=timeout_s):
            if reply.ok is None:
                continue
            token = parse_token(str(reply.ok.key_expr))
            if token is not None and token.zid != self.zid:
                tokens.append(token)
        return tokens

    def close(self) -> None:
        """Undeclares everything and closes the Zenoh session (call it in `finally`)."""
        if self.closed:
            return
        for handle in list(self._nodes.values()):
            handle.close()
        self.closed = True
        if self.same_host is not None:
            self.same_host.close()
        self._graph_listeners.clear()
        if self._graph_subscriber is not None:
            self._graph_subscriber.undeclare()
            self._graph_subscriber = None
        if self.session is not None:
            self.session.close()
            self.session = None
