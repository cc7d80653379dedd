"""Transports: in-process zero-copy delivery and Zenoh (rmw_zenoh key and token conventions)."""

from physpose.bus.bus import (
    Bus,
    BusError,
    EndpointInfo,
    NodeHandle,
    Publisher,
    SerializedMessage,
    Subscription,
)
from physpose.bus.graph_watch import GraphWatcher
from physpose.bus.queue import MessageQueue
from physpose.bus.zenoh_session import DEFAULT_ENDPOINT, ZenohSettings

__all__ = [
    "DEFAULT_ENDPOINT",
    "Bus",
    "BusError",
    "EndpointInfo",
    "GraphWatcher",
    "MessageQueue",
    "NodeHandle",
    "Publisher",
    "SerializedMessage",
    "Subscription",
    "ZenohSettings",
]
