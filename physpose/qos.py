"""Quality of service: history depth, reliability, durability, and the presets nodes use.

Every subscription has a bounded queue; when it is full the oldest message is dropped and counted,
so a slow subscriber never blocks a publisher or a camera. History is keep-last only, so over Zenoh
publishers use congestion control DROP, as rmw_zenoh does for keep-last (it blocks only for keep-all).
"""

from __future__ import annotations

import enum
from collections.abc import Iterable
from dataclasses import dataclass, replace

__all__ = [
    "DEFAULT",
    "LATEST",
    "SENSOR_DATA",
    "TRANSIENT_LOCAL",
    "Durability",
    "QoS",
    "Reliability",
    "subscription_qos_for",
]


RMW_ZENOH_DEFAULT_DEPTH = 42  # what an empty depth field in rmw_zenoh's QoS text means


class Reliability(enum.Enum):
    RELIABLE = "reliable"
    BEST_EFFORT = "best_effort"


class Durability(enum.Enum):
    VOLATILE = "volatile"
    TRANSIENT_LOCAL = "transient_local"


@dataclass(frozen=True)
class QoS:
    """Keep-last history of `depth` messages (depth 1 is 'latest only')."""

    depth: int = 10
    reliability: Reliability = Reliability.RELIABLE
    durability: Durability = Durability.VOLATILE

    def __post_init__(self) -> None:
        if self.depth < 1:
            raise ValueError(f"QoS depth must be at least 1, not {self.depth}")

    def with_depth(self, depth: int) -> QoS:
        return replace(self, depth=depth)

    @classmethod
    def from_rmw_zenoh_string(cls, text: str) -> QoS | None:
        """The inverse of `rmw_zenoh_string` (None for text that is not such a chunk)."""
        parts = text.split(":")
        if len(parts) < 3:
            return None
        _, _, depth_text = parts[2].partition(",")
        try:
            depth = int(depth_text) if depth_text else RMW_ZENOH_DEFAULT_DEPTH
        except ValueError:
            return None
        return cls(
            depth=max(depth, 1),
            reliability=Reliability.BEST_EFFORT if parts[0] == "2" else Reliability.RELIABLE,
            durability=Durability.TRANSIENT_LOCAL if parts[1] == "1" else Durability.VOLATILE,
        )

    def rmw_zenoh_string(self) -> str:
        """The QoS chunk of rmw_zenoh liveliness tokens (fields at rmw_zenoh's defaults left empty)."""
        reliability = "2" if self.reliability is Reliability.BEST_EFFORT else ""
        durability = "1" if self.durability is Durability.TRANSIENT_LOCAL else ""
        depth = "" if self.depth == RMW_ZENOH_DEFAULT_DEPTH else str(self.depth)
        return f"{reliability}:{durability}:,{depth}:,:,:,,"


DEFAULT = QoS()
SENSOR_DATA = QoS(depth=5, reliability=Reliability.BEST_EFFORT)
LATEST = QoS(depth=1)
TRANSIENT_LOCAL = QoS(depth=1, durability=Durability.TRANSIENT_LOCAL)


def subscription_qos_for(publishers: Iterable[QoS], depth: int = DEFAULT.depth) -> QoS:
    """A subscription QoS that every one of `publishers` serves, getting the most they offer (what
    `ros2 topic echo` picks by default): reliable unless one is best effort, transient local if all
    are, with a depth that takes their whole caches."""
    offered = list(publishers)
    if not offered:
        return DEFAULT.with_depth(depth)
    latched = all(q.durability is Durability.TRANSIENT_LOCAL for q in offered)
    return QoS(
        depth=max([depth, *(q.depth for q in offered)]) if latched else depth,
        reliability=(
            Reliability.BEST_EFFORT
            if any(q.reliability is Reliability.BEST_EFFORT for q in offered)
            else Reliability.RELIABLE
        ),
        durability=Durability.TRANSIENT_LOCAL if latched else Durability.VOLATILE,
    )
