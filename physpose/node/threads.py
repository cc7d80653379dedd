"""CPU time of each thread of this process (Linux /proc): Python threads by their names, the others (Zenoh,
onnxruntime, iceoryx2) by their kernel names. The diagnostics of a process's first node report it, so that
"where the time goes" covers what runs outside the nodes' callbacks too."""

from __future__ import annotations

import os
import threading

__all__ = ["ThreadClock"]

_TICKS = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _thread_times() -> dict[int, tuple[str, float]]:
    """native thread id -> (kernel name, user + system seconds)."""
    out: dict[int, tuple[str, float]] = {}
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return out
    for tid in tids:
        try:
            with open(f"/proc/self/task/{tid}/stat") as f:
                stat = f.read()
        except OSError:  # the thread ended meanwhile
            continue
        name = stat[stat.find("(") + 1 : stat.rfind(")")]
        fields = stat[stat.rfind(")") + 2 :].split()
        out[int(tid)] = (name, (int(fields[11]) + int(fields[12])) / _TICKS)
    return out


class ThreadClock:
    """CPU % per thread label since the previous call (labels: Python thread names, else kernel names with
    their numbers stripped, summed)."""

    def __init__(self) -> None:
        self._before: dict[int, float] = {}
        self._wall: float | None = None

    def sample(self, wall_s: float) -> dict[str, float]:
        names = {t.native_id: t.name for t in threading.enumerate() if t.native_id is not None}
        now = _thread_times()
        out: dict[str, float] = {}
        if self._wall is not None and wall_s > self._wall:
            span = wall_s - self._wall
            for tid, (kernel, seconds) in now.items():
                label = names.get(tid) or kernel.rstrip("0123456789-_ ") or kernel
                used = seconds - self._before.get(tid, 0.0)
                if used > 0:
                    out[label] = out.get(label, 0.0) + 100.0 * used / span
        self._before = {tid: seconds for tid, (_, seconds) in now.items()}
        self._wall = wall_s
        return out
