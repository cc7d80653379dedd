"""The in-process side of a bus: node handles, the topic tables its endpoints are routed by, the graph.

`Router` is the state a Bus shares with its endpoints (a publisher delivers through its topic's table of
local subscriptions; a late subscription takes the transient-local caches of its topic's publishers);
`Bus` adds the Zenoh session and the graph queries. An endpoint reaches it through its `NodeHandle`.
"""

from __future__ import annotations

import itertools
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

from physpose.bus.keys import LIVELINESS_PREFIX, EndpointToken, NodeToken
from physpose.bus.messages import SerializedMessage
from physpose.bus.queue import MessageQueue
from physpose.bus.same_host import SameHost
from physpose.qos import QoS

__all__ = ["Endpoint", "LocalPublisher", "LocalSubscription", "NodeHandle", "Router"]


class LocalSubscription(Protocol):
    """A subscription of this process, as its topic's publishers deliver to it."""

    @property
    def topic(self) -> str: ...
    @property
    def type_name(self) -> str: ...
    @property
    def raw(self) -> bool: ...
    @property
    def queue(self) -> MessageQueue[Any]: ...
    @property
    def _shm(self) -> Any: ...
    def _reject(self, other_type: str, source: str) -> None: ...
    def _error(self, text: str) -> None: ...


class LocalPublisher(Protocol):
    """A publisher of this process, as a subscription joining its topic later reads its cache."""

    @property
    def topic(self) -> str: ...
    @property
    def type_name(self) -> str: ...
    @property
    def gid(self) -> bytes: ...
    @property
    def _transient(self) -> bool: ...
    @property
    def _cache(self) -> deque[SerializedMessage | Any]: ...


class Router:
    """One per process (the Bus): ids, the topic tables (replaced on change, so that publishing never takes a
    lock), this process's publisher GIDs, its nodes, and the graph listeners."""

    def __init__(self, domain_id: int) -> None:
        self.domain_id = domain_id
        self.session: Any = None
        self.zid = ""
        self.closed = False
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        # topic -> tuple, replaced on change so that publishing never takes a lock
        self._local_subscriptions: dict[str, tuple[LocalSubscription, ...]] = {}
        self._publishers: dict[str, tuple[LocalPublisher, ...]] = {}
        self._local_gids: frozenset[bytes] = frozenset()  # of this process's publishers (read by Zenoh threads)
        self._nodes: dict[int, NodeHandle] = {}
        self._graph_listeners: list[Callable[[], None]] = []
        self._graph_subscriber: Any = None
        self.same_host: SameHost | None = None

    def _next_id(self) -> int:
        return next(self._ids)

    def _declare_token(self, token: NodeToken | EndpointToken) -> Any:
        return self.session.liveliness().declare_token(token.key())

    def _register_publisher(self, pub: LocalPublisher) -> None:
        with self._lock:
            self._publishers[pub.topic] = (*self._publishers.get(pub.topic, ()), pub)
            self._local_gids = self._local_gids | {pub.gid}
        self._graph_changed()

    def _unregister_publisher(self, pub: LocalPublisher) -> None:
        with self._lock:
            self._publishers[pub.topic] = tuple(e for e in self._publishers.get(pub.topic, ()) if e is not pub)
            self._local_gids = self._local_gids - {pub.gid}
        self._graph_changed()

    def _register_subscription(self, sub: LocalSubscription) -> None:
        with self._lock:
            table = self._local_subscriptions
            table[sub.topic] = (*table.get(sub.topic, ()), sub)
        self._graph_changed()

    def _unregister_subscription(self, sub: LocalSubscription) -> None:
        with self._lock:
            table = self._local_subscriptions
            table[sub.topic] = tuple(e for e in table.get(sub.topic, ()) if e is not sub)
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


@dataclass
class NodeHandle:
    """A node's registration on the bus: its id and its liveliness token."""

    bus: Router
    name: str
    namespace: str
    node_id: int
    _token: Any = None
    entities: list[Endpoint] = field(default_factory=list)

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


class Endpoint:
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

    def _route(self) -> None:
        """Enters this endpoint in its router's topic table."""
        raise NotImplementedError

    def _unroute(self) -> None:
        """Takes this endpoint out of its router's topic table."""
        raise NotImplementedError

    def _register(self) -> None:
        self._route()
        self.node.entities.append(self)

    def destroy(self) -> None:
        self._unroute()
        for extra in reversed(self._extras):
            extra.undeclare()
        self._extras.clear()
        if self in self.node.entities:
            self.node.entities.remove(self)
