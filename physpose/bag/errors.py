"""The one exception of the bag library."""

from __future__ import annotations

from physpose.errors import PhysposeError

__all__ = ["BagError"]


class BagError(PhysposeError):
    """A bag that cannot be opened, read or written; the message names the file and says why."""
