"""The shared-memory side of a Bus (physpose.bus.shm): which topics go through iceoryx2 and which still need Zenoh.

With shared memory on (`ZenohSettings.shm`, PHYSPOSE_SHM=1), each bus declares the liveliness token
`@physpose_shm/<domain>/<host key>/<zid>` and watches the others of its host. Then:
- a publisher sends through its topic's shared-memory service whenever a subscriber of another process has
  opened it, and through Zenoh only while some subscriber on the network is not such a same-host physpose
  subscription (a ROS 2 node on rmw_zenoh, another machine, a bus without shared memory), or the topic is
  transient local (Zenoh keeps its cache);
- a subscription receives from both, and drops a message it already has: a publisher's (GID, sequence) that
  came the other way, and what this process's own publishers sent (it got those in-process).
Zenoh stays the graph: every endpoint keeps its rmw_zenoh liveliness token and its Zenoh declaration.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable
from typing import Any, Protocol

from physpose.bus.graph_watch import GraphWatcher
from physpose.bus.keys import LIVELINESS_PREFIX, EndpointToken, parse_token
from physpose.bus.messages import SerializedMessage
from physpose.bus.queue import MessageQueue
from physpose.bus.shm import ShmContext, ShmPublisher, ShmSubscriber, host_key, service_name, session_bytes
from physpose.interfaces import type_hash
from physpose.qos import QoS

__all__ = ["SHM_PREFIX", "HostBus", "RoutedPublisher", "SameHost", "ShmReceiver", "ShmSubscription"]

SHM_PREFIX = "@physpose_shm"
_log = logging.getLogger("physpose.bus.shm")


class HostBus(Protocol):
    """What shared memory needs of its Bus: its Zenoh session and ids, its graph, its own publishers' GIDs."""

    @property
    def domain_id(self) -> int: ...
    @property
    def zid(self) -> str: ...
    @property
    def session(self) -> Any: ...
    @property
    def _local_gids(self) -> frozenset[bytes]: ...
    def add_graph_listener(self, callback: Callable[[], None]) -> Callable[[], None]: ...


class RoutedPublisher(Protocol):
    """A publisher as its routes see it: told whether Zenoh must still carry its messages."""

    @property
    def topic(self) -> str: ...
    @property
    def type_name(self) -> str: ...

    _zenoh_needed: bool


class ShmSubscription(Protocol):
    """A subscription as its shared-memory receiver fills it."""

    @property
    def topic(self) -> str: ...
    @property
    def type_name(self) -> str: ...
    @property
    def qos(self) -> QoS: ...
    @property
    def raw(self) -> bool: ...
    @property
    def queue(self) -> MessageQueue[Any]: ...
    def _fresh(self, gid: bytes, sequence: int) -> bool: ...
    def _error(self, text: str) -> None: ...


class SameHost:
    def __init__(self, bus: HostBus) -> None:
        self.bus = bus
        self.context = ShmContext(f"physpose-{os.getpid()}")
        self.host = host_key()
        self._prefix = f"{SHM_PREFIX}/{bus.domain_id}/{self.host}"
        self._lock = threading.Lock()
        self.sessions: set[str] = set()  # zids of this host's buses with shared memory in this graph (this one too)
        self.session_ids: frozenset[bytes] = frozenset()  # the same as sample-header bytes (read by receivers)
        self._publishers: list[RoutedPublisher] = []
        with self._lock:
            self.sessions.add(bus.zid)
            self.session_ids = frozenset(session_bytes(z) for z in self.sessions)
        # the routes are worked out on the watcher's thread: first, so that the session callbacks can poke it
        self._routes = GraphWatcher(
            bus,
            self.update_routes,
            1.0,
            "physpose-shm-routes",
            lambda err: _log.debug("shared-memory routes not updated: %s", err),
        )
        self._token = self._subscriber = None
        if bus.session is not None:
            self._token = bus.session.liveliness().declare_token(f"{self._prefix}/{bus.zid}")
            self._subscriber = bus.session.liveliness().declare_subscriber(
                f"{self._prefix}/*", self._on_session, history=True
            )

    # -- which remote subscriptions still need Zenoh -------------------------------------------------

    def _on_session(self, sample: Any) -> None:
        zid = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if str(sample.kind).endswith("DELETE"):
                self.sessions.discard(zid)
            else:
                self.sessions.add(zid)
            self.session_ids = frozenset(session_bytes(z) for z in self.sessions)
        self._routes.poke()

    def update_routes(self) -> None:
        """Per publisher: does any subscriber on the network need its messages through Zenoh?"""
        with self._lock:
            publishers = list(self._publishers)
            sessions = set(self.sessions)
        if not publishers or self.bus.session is None:
            return
        needs: dict[tuple[str, str], bool] = {}
        for reply in self.bus.session.liveliness().get(f"{LIVELINESS_PREFIX}/{self.bus.domain_id}/**", timeout=1.0):
            if reply.ok is None:
                continue
            token = parse_token(str(reply.ok.key_expr))
            if not isinstance(token, EndpointToken) or token.kind != "MS" or token.zid == self.bus.zid:
                continue
            for pub in publishers:
                if pub.topic == token.topic:
                    served = token.zid in sessions and token.type_name == pub.type_name
                    key = (pub.topic, pub.type_name)
                    needs[key] = needs.get(key, False) or not served
        for pub in publishers:
            pub._zenoh_needed = needs.get((pub.topic, pub.type_name), False)

    # -- endpoints ----------------------------------------------------------------------------------

    def publisher(self, pub: RoutedPublisher) -> ShmPublisher:
        name = service_name(self.bus.domain_id, pub.topic, type_hash(pub.type_name))
        route = ShmPublisher(self.context, name, session=session_bytes(self.bus.zid))
        with self._lock:
            self._publishers.append(pub)
        self._routes.poke()
        return route

    def forget(self, pub: RoutedPublisher) -> None:
        with self._lock:
            if pub in self._publishers:
                self._publishers.remove(pub)

    def subscription(self, sub: ShmSubscription) -> ShmReceiver:
        name = service_name(self.bus.domain_id, sub.topic, type_hash(sub.type_name))
        return ShmReceiver(ShmSubscriber(self.context, name, depth=sub.qos.depth), sub, self)

    def close(self) -> None:
        self._routes.close(timeout_s=3.0)
        for decl in (self._subscriber, self._token):
            if decl is not None:
                decl.undeclare()
        self._subscriber = self._token = None
        self.context.close()


class ShmReceiver:
    """Moves a subscription's shared-memory samples into its queue: on a thread of its own, or, once an executor
    has adopted it, in the executor's thread as it waits (a ShmWaitSet): then no thread hop between the
    publisher's wake-up and the callback."""

    def __init__(self, shm: ShmSubscriber, sub: ShmSubscription, same_host: SameHost) -> None:
        self.shm = shm
        self.shm_context = same_host.context
        self.same_host = same_host
        self.sub = sub
        self.received = 0
        self.owner: Any = None  # the executor that drains it, or None (its own thread does)
        self._lock = threading.Lock()  # a drain against close
        self._closed = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._start()

    def _start(self) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._loop, args=(self._stop,), name=f"physpose-shm:{self.sub.topic}", daemon=True
        )
        self._thread.start()

    def _stop_thread(self) -> None:
        thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            self.shm.wake()
            thread.join(timeout=3.0)

    def adopt(self, owner: Any) -> None:
        """From now on `owner` (an executor) drains it: the thread stops."""
        self._stop_thread()
        self.owner = owner

    def release(self) -> None:
        """Its own thread drains it again (the executor let go of its node, or shut down)."""
        self.owner = None
        if not self._closed and self._thread is None:
            self._start()

    def _loop(self, stop: threading.Event) -> None:
        while not stop.is_set():
            try:
                self.shm.wait(1.0)  # a publisher's notify (or close's wake) ends it sooner
                if not stop.is_set():
                    self.drain(events=False)
            except Exception as err:
                if not stop.is_set():
                    self.sub._error(f"shared memory on {self.sub.topic}: {err}")
                    stop.wait(0.1)

    def drain(self, events: bool = True) -> int:
        """Moves every sample there is into the subscription's queue; returns how many (`events`: also takes the
        publishers' pending wake-ups, which a wait set only reported)."""
        same_host = self.same_host
        local = same_host.bus
        moved = 0
        with self._lock:
            if self._closed:
                return 0
            if events:
                self.shm.consume_events()
            while (sample := self.shm.receive()) is not None:
                if sample.session not in same_host.session_ids or sample.gid in local._local_gids:
                    continue  # another graph on this host; this process's own publisher (got in-process)
                if not self.sub._fresh(sample.gid, sample.sequence):
                    continue  # already here by Zenoh
                self.received += 1
                moved += 1
                data = sample.data if not self.sub.raw else bytes(sample.data)  # raw: recorders keep them long
                self.sub.queue.push(SerializedMessage(data, self.sub.type_name, sample.stamp_ns, sample.sequence))
        return moved

    def close(self) -> None:
        owner = self.owner
        if owner is not None:
            owner._let_go(self)  # out of its wait set before the listener goes
        self._stop_thread()
        with self._lock:
            self._closed = True
            self.shm.close()
