"""The one exception of the camera package."""

from __future__ import annotations

from physpose.errors import PhysposeError

__all__ = ["CameraError"]


class CameraError(PhysposeError):
    """A frame source that cannot be opened or read (missing device or file, a stream that dropped)."""
