"""`offered_qos_profiles`: the YAML string rosbag2 stores per topic (MCAP channel metadata, metadata.yaml).

rosbag2 (bag format version 9, Humble and later) writes a YAML sequence with policy names as strings;
version 8 and older used the rmw enum integers. Both are read. Durations our QoS does not model
(deadline, lifespan, liveliness lease) are written as rmw's "infinite", as a live publisher reports them.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import yaml

from physpose.qos import DEFAULT, Durability, QoS, Reliability

_SAFE_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

__all__ = ["format_offered_qos", "parse_offered_qos"]

# RMW_DURATION_INFINITE as rosbag2 serializes it.
_INFINITE_SEC = 9223372036
_INFINITE_NSEC = 854775807

# rmw enum values of format version <= 8.
_RELIABILITY_INT = {1: "reliable", 2: "best_effort"}
_DURABILITY_INT = {1: "transient_local", 2: "volatile"}
_HISTORY_INT = {0: "system_default", 1: "keep_last", 2: "keep_all"}


def format_offered_qos(profiles: Sequence[QoS]) -> str:
    """The YAML text rosbag2 writes for these offered profiles ('' for none, as rosbag2 does)."""
    lines: list[str] = []
    infinite = [f"    sec: {_INFINITE_SEC}", f"    nsec: {_INFINITE_NSEC}"]
    for qos in profiles:
        lines += [
            "- history: keep_last",
            f"  depth: {qos.depth}",
            f"  reliability: {qos.reliability.value}",
            f"  durability: {qos.durability.value}",
            "  deadline:",
            *infinite,
            "  lifespan:",
            *infinite,
            "  liveliness: automatic",
            "  liveliness_lease_duration:",
            *infinite,
            "  avoid_ros_namespace_conventions: false",
        ]
    return "\n".join(lines)


def _policy(value: Any, ints: dict[int, str]) -> str:
    if isinstance(value, bool):
        raise ValueError(f"bad QoS policy value {value!r}")
    if isinstance(value, int):
        return ints.get(value, "system_default")
    return str(value).strip().lower()


def parse_offered_qos(text: str) -> tuple[QoS, ...]:
    """The profiles of an offered_qos_profiles string; raises ValueError when it is not one.

    Only safe YAML is loaded. KEEP_ALL and a depth of 0 have no keep-last equivalent, so they
    become the default depth.
    """
    if not text.strip():
        return ()
    loader = _SAFE_LOADER(text)  # libyaml's safe loader where installed: 10x PyYAML's own
    try:
        items = loader.get_single_data()
    except yaml.YAMLError as err:
        raise ValueError(f"offered_qos_profiles is not YAML: {err}") from err
    finally:
        loader.dispose()
    if items is None:
        return ()
    if not isinstance(items, list):
        raise ValueError("offered_qos_profiles is not a YAML sequence")
    profiles: list[QoS] = []
    for item in items:
        if not isinstance(item, dict):
            raise ValueError(f"offered QoS profile {item!r} is not a mapping")
        history = _policy(item.get("history", "keep_last"), _HISTORY_INT)
        depth = item.get("depth", DEFAULT.depth)
        if not isinstance(depth, int) or isinstance(depth, bool):
            raise ValueError(f"QoS depth {depth!r} is not an integer")
        if history == "keep_all" or depth < 1:
            depth = DEFAULT.depth
        reliability = _policy(item.get("reliability", "reliable"), _RELIABILITY_INT)
        durability = _policy(item.get("durability", "volatile"), _DURABILITY_INT)
        profiles.append(
            QoS(
                depth=depth,
                reliability=Reliability.BEST_EFFORT if reliability == "best_effort" else Reliability.RELIABLE,
                durability=(Durability.TRANSIENT_LOCAL if durability == "transient_local" else Durability.VOLATILE),
            )
        )
    return tuple(profiles)
