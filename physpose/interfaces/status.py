"""The levels of physpose_msgs/NodeStatus, read from the message definition (msgs/NodeStatus.msg), so a
node writes `WARN`, never the number."""

from __future__ import annotations

from typing import Any

from physpose.interfaces.messages import NodeStatus

__all__ = ["ERROR", "OK", "STALE", "WARN"]

_STATUS: Any = NodeStatus

OK: int = int(_STATUS.OK)
WARN: int = int(_STATUS.WARN)
ERROR: int = int(_STATUS.ERROR)
STALE: int = int(_STATUS.STALE)
