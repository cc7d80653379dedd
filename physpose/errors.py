"""PhysposeError: the one base of the errors physpose raises for bad input, a missing file or device, or
a failed check. Each package derives its own error from it (BagError, LaunchError, CameraError, ...), and
the CLI catches it once: one `physpose <command>: error: ...` line and exit code 2. Anything else that
escapes is a bug, and keeps its traceback.

The errors shared by several packages live here: a model card or a file it names (ModelCardError, which
every model family's card error specialises), a policy's networks (PolicyError), a forecast's arrays
(ForecastError) and a share or data folder that is not there (ResourceNotFound)."""

from __future__ import annotations

__all__ = [
    "CheckpointError",
    "ExportError",
    "ForecastError",
    "ModelCardError",
    "PhysposeError",
    "PolicyCardError",
    "PolicyError",
    "ResourceNotFound",
]


class PhysposeError(Exception):
    """The base of every physpose error that names what was wrong and where."""


class ModelCardError(PhysposeError):
    """A model card, or a file it names, that cannot be used; the message names the file (physpose.cards)."""


class PolicyError(PhysposeError):
    """A missing or mismatched model file or card, or an input the networks cannot take."""


class PolicyCardError(ModelCardError, PolicyError):
    """A missing or mismatched card or network file of a policy (EgoPose, SimPoE): a PolicyError too."""


class ForecastError(PhysposeError, ValueError):
    """An array of the wrong shape or an argument the forecasting code cannot use."""


class ExportError(PhysposeError, RuntimeError):
    """An exported (ONNX) network that does not compute what the trained one does (physpose.training)."""


class CheckpointError(PhysposeError):
    """A training checkpoint that is missing, unreadable or from another run (physpose.training.checkpoint)."""


class ResourceNotFound(PhysposeError, FileNotFoundError):
    """The package's share directory or the shared data folder is not where it was looked for."""
