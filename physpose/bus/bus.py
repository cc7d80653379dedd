"""The process's message bus: in-process zero-copy delivery, and Zenoh between processes.

A publisher hands its message object to every subscription of the same process (nothing is
serialized); it serializes to CDR only when a raw subscription or a remote subscriber wants bytes.
Remote samples are queued as bytes and deserialized by the executor thread that takes them, so a
malformed sample is an error counted on its subscription, never an exception in a transport thread.

The parts, by concept: `messages` (BusError, SerializedMessage, EndpointInfo), `router` (the in-process
topic tables, NodeHandle, what endpoints share), `publisher` (Publisher, LoanedMessage), `subscription`,
`same_host` (shared memory beside Zenoh) and `graph_watch`; this module is the Bus and re-exports them.
"""

from __future__ import annotations

from physpose.bus.keys import LIVELINESS_PREFIX, EndpointToken, NodeToken, parse_token
from physpose.bus.messages import BusError, EndpointInfo, SerializedMessage
from physpose.bus.publisher import LoanedMessage, Publisher
from physpose.bus.router import NodeHandle, Router
from physpose.bus.same_host import SameHost
from physpose.bus.shm import ShmError
from physpose.bus.subscription import Subscription
from physpose.bus.zenoh_session import ZenohSettings, open_session

__all__ = [
    "Bus",
    "BusError",
    "EndpointInfo",
    "LoanedMessage",
    "NodeHandle",
    "Publisher",
    "SerializedMessage",
    "Subscription",
]


class Bus(Router):
    """One per process: the in-process router, and the Zenoh session when `zenoh` is given."""

    def __init__(self, zenoh: ZenohSettings | None = None) -> None:
        super().__init__(zenoh.domain_id if zenoh else 0)
        self.role = "in-process"
        if zenoh is not None:
            try:
                self.session, self.role = open_session(zenoh)
            except Exception as err:
                raise BusError(str(err)) from err
        self.zid = str(self.session.zid()) if self.session is not None else f"local{id(self):x}"
        if zenoh is not None and zenoh.shm:
            try:
                self.same_host = SameHost(self)
            except ShmError as err:
                self.close()
                raise BusError(str(err)) from err

    def declare_node(self, name: str, namespace: str) -> NodeHandle:
        if self.closed:
            raise BusError("the bus is closed")
        handle = NodeHandle(self, name, namespace, self._next_id())
        if self.session is not None:
            handle._token = self._declare_token(NodeToken(self.domain_id, self.zid, handle.node_id, namespace, name))
        self._nodes[handle.node_id] = handle
        return handle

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
