"""The one exception of the calibration package."""

from __future__ import annotations

from physpose.errors import PhysposeError

__all__ = ["CalibrationError"]


class CalibrationError(PhysposeError):
    """A calibration that cannot be made or trusted (too few views, bad file, board not found), with why."""
