"""The errors of the trajectories package: bad data, a bad card or argument (TrajectoryError, also a
ValueError), and a missing data set or file (TrajectoryDataNotFound, also a FileNotFoundError)."""

from __future__ import annotations

from physpose.errors import PhysposeError

__all__ = ["TrajectoryDataNotFound", "TrajectoryError"]


class TrajectoryError(PhysposeError, ValueError):
    """Data, a model card or an argument the trajectory code cannot use."""


class TrajectoryDataNotFound(PhysposeError, FileNotFoundError):
    """A fold, scene file or model card that is not there."""
