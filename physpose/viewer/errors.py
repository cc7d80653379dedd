"""The viewer's one exception base."""

from __future__ import annotations

from physpose.errors import PhysposeError

__all__ = ["ViewError"]


class ViewError(PhysposeError):
    """A bag the viewer cannot show (no pose topic, unknown camera), an output or a sink it cannot write."""
