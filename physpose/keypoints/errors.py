"""The one exception of physpose.keypoints."""

from __future__ import annotations

from physpose.errors import PhysposeError

__all__ = ["KeypointsError"]


class KeypointsError(PhysposeError):
    """A model card or model file that cannot be used, or model outputs that cannot be decoded."""
