"""Watching the graph: a thread that calls a function when a liveliness token comes or goes (the bus's graph
listener), when poked, and every `period_s` anyway. The recorder, the Foxglove bridge and the Rerun view find
what is published through it; the bus's same-host shared memory works out its routes with it."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Protocol

__all__ = ["GraphSource", "GraphWatcher"]


class GraphSource(Protocol):
    """What tells of graph changes (a Bus): `add_graph_listener` returns the function that removes the listener."""

    def add_graph_listener(self, callback: Callable[[], None]) -> Callable[[], None]: ...


class GraphWatcher:
    """Runs `poll` on its own thread at start, on each graph change and every `period_s`, until `close()`.

    An exception from `poll` (a closing bus, a network hiccup) goes to `on_error` and the next period tries
    again; none is raised after `close()` has begun.
    """

    def __init__(
        self,
        bus: GraphSource,
        poll: Callable[[], object],
        period_s: float,
        name: str,
        on_error: Callable[[Exception], None] | None = None,
    ) -> None:
        self._poll = poll
        self._period_s = period_s
        self._on_error = on_error
        self._stop = threading.Event()
        self._changed = threading.Event()
        self._stop_listening = bus.add_graph_listener(self._changed.set)
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def poke(self) -> None:
        """Polls again soon (something changed that the graph listener does not see)."""
        self._changed.set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def _loop(self) -> None:
        while not self._stop.is_set():
            self._changed.clear()
            try:
                self._poll()
            except Exception as err:
                if not self._stop.is_set() and self._on_error is not None:
                    self._on_error(err)
            self._changed.wait(self._period_s)

    def close(self, timeout_s: float = 5.0) -> None:
        """Stops watching and waits for a poll under way to finish."""
        self._stop.set()
        self._stop_listening()
        self._changed.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout_s)
