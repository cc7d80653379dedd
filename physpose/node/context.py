"""A process's context: the bus that its nodes share."""

from __future__ import annotations

import threading
from types import TracebackType

from physpose.bus import Bus, ZenohSettings

__all__ = ["Context"]

_default: Context | None = None
_default_lock = threading.Lock()


class Context:
    """Owns the bus. Without `zenoh` it is in-process only (unit tests, lockstep replay)."""

    def __init__(self, zenoh: ZenohSettings | None = None) -> None:
        from physpose.node.threads import ThreadClock

        self.bus = Bus(zenoh)
        self.thread_clock = ThreadClock()  # the process's threads, reported by one node's diagnostics
        self.thread_reporter: object | None = None

    @classmethod
    def default(cls) -> Context:
        """The process-wide in-process context used by nodes built without one."""
        global _default
        with _default_lock:
            if _default is None or _default.bus.closed:
                _default = cls()
            return _default

    def close(self) -> None:
        self.bus.close()

    def __enter__(self) -> Context:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
