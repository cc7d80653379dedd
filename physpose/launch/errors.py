"""The one exception of launch files: every problem carries the file, line and key it is about.

Validation collects every problem of a launch file before anything starts, so one `LaunchError`
holds a list of `Diagnostic`s; its `file`, `line`, `key` and `message` are those of the first.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from physpose.errors import PhysposeError

__all__ = ["Diagnostic", "LaunchError"]


@dataclass(frozen=True)
class Diagnostic:
    """One problem, printed as `file:line: key: message` (the parts that are known)."""

    message: str
    file: str | None = None
    line: int | None = None
    key: str | None = None

    def __str__(self) -> str:
        where = ""
        if self.file is not None:
            where = f"{self.file}:{self.line}: " if self.line is not None else f"{self.file}: "
        key = f"{self.key}: " if self.key else ""
        return f"{where}{key}{self.message}"


class LaunchError(PhysposeError):
    """A launch file that cannot be run, or a launch that failed to start: one or more diagnostics."""

    def __init__(
        self,
        message: str | Iterable[Diagnostic],
        *,
        file: str | None = None,
        line: int | None = None,
        key: str | None = None,
    ) -> None:
        if isinstance(message, str):
            diagnostics: tuple[Diagnostic, ...] = (Diagnostic(message, file, line, key),)
        else:
            diagnostics = tuple(message)
            if not diagnostics:
                raise ValueError("LaunchError needs at least one diagnostic")
        self.diagnostics = diagnostics
        super().__init__("\n".join(str(d) for d in diagnostics))

    @property
    def message(self) -> str:
        return self.diagnostics[0].message

    @property
    def file(self) -> str | None:
        return self.diagnostics[0].file

    @property
    def line(self) -> int | None:
        return self.diagnostics[0].line

    @property
    def key(self) -> str | None:
        return self.diagnostics[0].key
