"""The one exception of physpose.flow."""

from __future__ import annotations

from physpose.errors import PhysposeError

__all__ = ["FlowError"]


class FlowError(PhysposeError):
    """An unknown flow method, frames that cannot be compared, or a flow field that cannot be pooled."""
