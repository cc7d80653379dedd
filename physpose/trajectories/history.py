"""Per-agent histories of timestamped positions, resampled to the forecaster's 0.4 s steps."""

from __future__ import annotations

from collections import deque

import numpy as np
import numpy.typing as npt

from physpose.trajectories.eth_ucy import DT, PAST_STEPS

__all__ = ["AgentHistory"]

Array = npt.NDArray[np.float64]


class AgentHistory:
    """Keeps what is needed to resample the last 8 steps of every agent seen recently.

    reset_gap_s: an agent unseen for longer starts a new history (no interpolation across the gap).
    min_steps: agents with fewer observed steps are left out; missing older steps are extrapolated
    backwards at the agent's first observed velocity (a person who just appeared is still forecast).
    """

    def __init__(self, reset_gap_s: float = 1.0, min_steps: int = 2, keep_s: float = DT * PAST_STEPS + 1.0) -> None:
        self.reset_gap_ns = int(reset_gap_s * 1e9)
        self.keep_ns = int(keep_s * 1e9)
        self.min_steps = min_steps
        self.tracks: dict[int, deque[tuple[int, float, float]]] = {}
        self.latest_ns = 0

    def add(self, stamp_ns: int, agent_id: int, x: float, y: float) -> None:
        h = self.tracks.get(agent_id)
        if h is None or stamp_ns - h[-1][0] > self.reset_gap_ns:
            h = self.tracks[agent_id] = deque()
        if h and stamp_ns <= h[-1][0]:
            if stamp_ns == h[-1][0]:
                h[-1] = (stamp_ns, x, y)
            return
        h.append((stamp_ns, x, y))
        while len(h) > 2 and h[1][0] < stamp_ns - self.keep_ns:
            h.popleft()
        self.latest_ns = max(self.latest_ns, stamp_ns)

    def observe(self, stamp_ns: int) -> None:
        """A frame of `stamp_ns` seen, with or without agents in it: the history's time moves on (an empty
        frame's forecast is of that frame, not of the last one that held somebody, nor of 0)."""
        self.latest_ns = max(self.latest_ns, stamp_ns)

    def resampled(self, end_ns: int | None = None, stale_s: float = 0.5) -> tuple[list[int], Array]:
        """Ids and (N, 8, 2) positions at end - 7·0.4 s … end (default: the newest observation)."""
        end = self.latest_ns if end_ns is None else end_ns
        step = round(DT * 1e9)
        times = np.array([end - (PAST_STEPS - 1 - k) * step for k in range(PAST_STEPS)], dtype=np.int64)
        ids, out = [], []
        for agent, h in sorted(self.tracks.items()):
            if end - h[-1][0] > stale_s * 1e9:
                continue
            t = np.array([o[0] for o in h], dtype=np.int64)
            xy = np.array([[o[1], o[2]] for o in h])
            covered = int(np.sum(times >= t[0] - step // 100))
            if covered < self.min_steps:
                continue
            pos = np.column_stack([np.interp(times, t, xy[:, 0]), np.interp(times, t, xy[:, 1])])
            first = PAST_STEPS - covered
            if first > 0:
                v = pos[first + 1] - pos[first]
                pos[:first] = pos[first] - v * np.arange(first, 0, -1)[:, None]
            ids.append(agent)
            out.append(pos)
        return ids, np.array(out).reshape(-1, PAST_STEPS, 2)

    def prune(self, now_ns: int) -> None:
        for agent in [a for a, h in self.tracks.items() if now_ns - h[-1][0] > self.reset_gap_ns]:
            del self.tracks[agent]
