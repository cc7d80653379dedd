"""CLEAR-MOT and identity metrics of ground-plane tracks against known identities (motmetrics).

The truth is what the virtual camera's walkers are (physpose.trajectories.virtual_camera): per id,
stamps and floor positions; a walker counts in a frame when its feet are inside the image. Tracks
are matched to walkers per frame by Hungarian assignment on floor distance, up to `max_dist_m`.
MOTA = 1 − (misses + false positives + id switches) / truth objects; MOTP is the mean floor distance
(m) of the matches; IDF1 the F1 of the best global id-to-id assignment; fragmentations count the
times a walker's matched track is interrupted. Needs the `dev` extra (motmetrics).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from physpose.calibration.ground import ground_to_pixel
from physpose.trajectories.virtual_camera import VirtualCamera, Walkers

__all__ = ["HypFrame", "MotMetrics", "TruthFrame", "clear_mot", "visible_truth"]

TruthFrame = tuple[int, list[int], npt.NDArray[np.float64]]  # stamp ns, ids, positions (N, 2)
HypFrame = TruthFrame


@dataclass(frozen=True)
class MotMetrics:
    mota: float
    motp_m: float
    idf1: float
    id_switches: int
    fragmentations: int
    misses: int
    false_positives: int
    objects: int  # truth objects summed over frames
    walkers: int
    switches_by_walker: dict[int, int]  # walker id → its id switches (walkers without any left out)


def visible_truth(truth: Walkers, camera: VirtualCamera) -> list[TruthFrame]:
    """Per camera frame (sorted), the walkers whose feet project inside the image, and where they are."""
    calib = camera.calibration
    frames: dict[int, tuple[list[int], list[npt.NDArray[np.float64]]]] = {}
    for pid, (stamps, xy) in truth.items():
        uv = ground_to_pixel(camera.ground, calib, xy)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < calib.width) & (uv[:, 1] >= 0) & (uv[:, 1] < calib.height)
        for stamp, pos, ok in zip(stamps.tolist(), xy, inside, strict=True):
            if ok:
                ids, pts = frames.setdefault(int(stamp), ([], []))
                ids.append(int(pid))
                pts.append(pos)
    return [(s, ids, np.array(pts).reshape(-1, 2)) for s, (ids, pts) in sorted(frames.items())]


def clear_mot(truth: Sequence[TruthFrame], hyps: Iterable[HypFrame], max_dist_m: float = 0.5) -> MotMetrics:
    """Metrics of the hypotheses (frames by stamp; a stamp without one has no tracks) against the truth."""
    import motmetrics as mm

    by_stamp = {s: (ids, pos) for s, ids, pos in hyps}
    acc = mm.MOTAccumulator(auto_id=True)
    walkers: set[int] = set()
    for stamp, ids, pos in truth:
        hid, hpos = by_stamp.get(stamp, ([], np.zeros((0, 2))))
        hpos = np.asarray(hpos, dtype=np.float64).reshape(-1, 2)
        d = np.linalg.norm(pos[:, None] - hpos[None], axis=-1) if len(ids) and len(hid) else np.zeros((len(ids), 0))
        acc.update(ids, list(hid), np.where(d <= max_dist_m, d, np.nan).reshape(len(ids), len(hid)))
        walkers.update(ids)
    names = [
        "mota",
        "motp",
        "idf1",
        "num_switches",
        "num_fragmentations",
        "num_misses",
        "num_false_positives",
        "num_objects",
    ]
    row = mm.metrics.create().compute(acc, metrics=names, name="s").iloc[0]
    events = acc.mot_events
    by_walker = events[events["Type"] == "SWITCH"]["OId"].value_counts()
    return MotMetrics(
        mota=float(row["mota"]),
        motp_m=float(row["motp"]),
        idf1=float(row["idf1"]),
        id_switches=int(row["num_switches"]),
        fragmentations=int(row["num_fragmentations"]),
        misses=int(row["num_misses"]),
        false_positives=int(row["num_false_positives"]),
        objects=int(row["num_objects"]),
        walkers=len(walkers),
        switches_by_walker={int(k): int(v) for k, v in by_walker.items()},
    )
