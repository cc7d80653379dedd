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
from typing import TYPE_CHECKING, Any

from physpose.bus.keys import LIVELINESS_PREFIX, EndpointToken, parse_token
from physpose.bus.shm import ShmContext, ShmPublisher, ShmSubscriber, host_key, service_name, session_bytes
from physpose.interfaces import type_hash

if TYPE_CHECKING:
    from physpose.bus.bus import Bus, Publisher, Subscription

__all__ = ["SHM_PREFIX", "SameHost"]

SHM_PREFIX = "@physpose_shm"
_log = logging.getLogger("physpose.bus.shm")


class SameHost:
    def __init__(self, bus: Bus) -> None:
        self.bus = bus
        self.context = ShmContext(f"physpose-{os.getpid()}")
        self.host = host_key()
        self._prefix = f"{SHM_PREFIX}/{bus.domain_id}/{self.host}"
        self._lock = threading.Lock()
        self.sessions: set[str] = set()  # zids of this host's buses with shared memory in this graph (this one too)
        self.session_ids: frozenset[bytes] = frozenset()  # the same as sample-header bytes (read by receivers)
        self._publishers: list[Publisher] = []
        self._closed = threading.Event()
        self._changed = threading.Event()
        self._token = self._subscriber = None
        if bus.session is not None:
            self._token = bus.session.liveliness().declare_token(f"{self._prefix}/{bus.zid}")
            self._subscriber = bus.session.liveliness().declare_subscriber(
                f"{self._prefix}/*", self._on_session, history=True
            )
        with self._lock:
            self.sessions.add(bus.zid)
            self.session_ids = frozenset(session_bytes(z) for z in self.sessions)
        self._stop_listening = bus.add_graph_listener(self._changed.set)
        self._thread = threading.Thread(target=self._loop, name="physpose-shm-routes", daemon=True)
        self._thread.start()

    # -- which remote subscriptions still need Zenoh -------------------------------------------------

    def _on_session(self, sample: Any) -> None:
        zid = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if str(sample.kind).endswith("DELETE"):
                self.sessions.discard(zid)
            else:
                self.sessions.add(zid)
            self.session_ids = frozenset(session_bytes(z) for z in self.sessions)
        self._changed.set()

    def _loop(self) -> None:
        while not self._closed.is_set():
            self._changed.wait(1.0)
            self._changed.clear()
            if self._closed.is_set():
                return
            try:
                self.update_routes()
            except Exception as err:  # a closing session: the next change tries again
                _log.debug("shared-memory routes not updated: %s", err)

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

    def publisher(self, pub: Publisher) -> ShmPublisher:
        name = service_name(self.bus.domain_id, pub.topic, type_hash(pub.type_name))
        route = ShmPublisher(self.context, name, session=session_bytes(self.bus.zid))
        with self._lock:
            self._publishers.append(pub)
        self._changed.set()
        return route

    def forget(self, pub: Publisher) -> None:
        with self._lock:
            if pub in self._publishers:
                self._publishers.remove(pub)

    def subscription(self, sub: Subscription) -> ShmReceiver:
        name = service_name(self.bus.domain_id, sub.topic, type_hash(sub.type_name))
        return ShmReceiver(ShmSubscriber(self.context, name, depth=sub.qos.depth), sub)

    def close(self) -> None:
        self._closed.set()
        self._changed.set()
        self._stop_listening()
        self._thread.join(timeout=3.0)
        for decl in (self._subscriber, self._token):
            if decl is not None:
                decl.undeclare()
        self._subscriber = self._token = None
        self.context.close()


class ShmReceiver:
    """A subscription's thread that moves its shared-memory samples into its queue."""

    def __init__(self, shm: ShmSubscriber, sub: Subscription) -> None:
        self.shm = shm
        self.sub = sub
        self._stop = threading.Event()
        self.received = 0
        self._thread = threading.Thread(target=self._loop, name=f"physpose-shm:{sub.topic}", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        from physpose.bus.bus import SerializedMessage

        local = self.sub.node.bus
        same_host = local.same_host
        assert same_host is not None
        while not self._stop.is_set():
            try:
                self.shm.wait(1.0)  # a publisher's notify (or close's wake) ends it sooner
                while not self._stop.is_set() and (sample := self.shm.receive()) is not None:
                    if sample.session not in same_host.session_ids or sample.gid in local._local_gids:
                        continue  # another graph on this host; this process's own publisher (got in-process)
                    if not self.sub._fresh(sample.gid, sample.sequence):
                        continue  # already here by Zenoh
                    self.received += 1
                    data = sample.data if not self.sub.raw else bytes(sample.data)  # raw: recorders keep them long
                    self.sub.queue.push(SerializedMessage(data, self.sub.type_name, sample.stamp_ns, sample.sequence))
            except Exception as err:
                if not self._stop.is_set():
                    self.sub._error(f"shared memory on {self.sub.topic}: {err}")
                    self._stop.wait(0.1)

    def close(self) -> None:
        self._stop.set()
        self.shm.wake()
        self._thread.join(timeout=3.0)
        self.shm.close()
