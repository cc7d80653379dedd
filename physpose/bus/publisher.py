"""Publishers: a topic's messages to this process's subscriptions as objects, to other processes as CDR.

In-process delivery hands the message object itself to each local subscription (nothing is serialized);
CDR is written only when a raw subscription, shared memory or Zenoh wants bytes. A loaned message
(`borrow_loaned_message`) lets a large array be filled in place in shared memory.
"""

from __future__ import annotations

import hashlib
import time
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Generic

import numpy as np

from physpose.bus.keys import attachment, data_key
from physpose.bus.messages import BusError, SerializedMessage
from physpose.bus.router import Endpoint, NodeHandle
from physpose.bus.shm import ShmError
from physpose.interfaces import InterfaceError, deserialize, serialize, serialize_into, serialized_size
from physpose.interfaces.flatcdr import write_prefix
from physpose.interfaces.loaned import LoanLayout, loan_layout
from physpose.qos import Durability, QoS, Reliability

__all__ = ["MISS_HEARTBEAT_S", "LoanedMessage", "Publisher"]

MISS_HEARTBEAT_S = 0.5  # sporadic sample-miss heartbeat of reliable transient-local publishers (rmw_zenoh's period)


def _payload(data: bytes | bytearray | memoryview) -> bytes | bytearray:
    """Zenoh takes bytes (by reference) or bytearray (copied); a whole-object memoryview passes its object."""
    if isinstance(data, memoryview):
        if isinstance(data.obj, bytes | bytearray) and len(data.obj) == data.nbytes:
            return data.obj
        return data.tobytes()
    return data


if TYPE_CHECKING:
    from typing_extensions import TypeVar

    M = TypeVar("M", default=Any)  # the message class it sends (Any: one given by name)
else:
    from typing import TypeVar

    M = TypeVar("M")


class Publisher(Endpoint, Generic[M]):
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

    def publish(self, msg: M) -> None:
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
        local = sum(
            1
            for s in self.node.bus._local_subscriptions.get(self.topic, ())
            if s._shm is not None and s.type_name == self.type_name
        )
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
            raise BusError(
                f"publisher on {self.topic}: {self.type_name} is not loanable (its last field is not an "
                "array of a primitive of at most 4 bytes)"
            )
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

    def _deliver(self, msg: Any, data: bytes | bytearray | memoryview | None, stamp: int, *, zenoh: bool) -> None:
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

    def _route(self) -> None:
        self.node.bus._register_publisher(self)

    def _unroute(self) -> None:
        self.node.bus._unregister_publisher(self)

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
