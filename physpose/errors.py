"""PhysposeError: the one base of the errors physpose raises for bad input, a missing file or device, or
a failed check. Each package derives its own error from it (BagError, LaunchError, CameraError, ...), and
the CLI catches it once: one `physpose <command>: error: ...` line and exit code 2. Anything else that
escapes is a bug, and keeps its traceback."""

from __future__ import annotations

__all__ = ["PhysposeError"]


class PhysposeError(Exception):
    """The base of every physpose error that names what was wrong and where."""
