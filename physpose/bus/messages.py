"""What the bus hands out besides messages: its error, serialized messages, and endpoint descriptions."""

from __future__ import annotations

from dataclasses import dataclass

from physpose.errors import PhysposeError

__all__ = ["BusError", "EndpointInfo", "SerializedMessage"]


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
