"""Rerun logging of a bag's poses for interactive 3D viewing (optional extra `physpose[view]`).

rerun-sdk is imported only here and only when asked for: it is large and most uses of the viewer
(an MP4, a contact sheet) need none of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from physpose.viewer.skeleton import bones
from physpose.viewer.video import PoseFrame, ViewError

__all__ = ["log_to_rerun"]


def _rerun() -> Any:
    try:
        import rerun
    except ImportError as err:
        raise ViewError("--rerun needs rerun-sdk: pip install 'physpose[view]' (or pip install rerun-sdk)") from err
    return rerun


def _bones(body_names: list[str]) -> list[tuple[int, int]]:
    return bones(body_names)


def log_to_rerun(frames: list[PoseFrame], output: str | Path, camera: str | None) -> None:
    """Writes a Rerun recording (.rrd): the skeleton in 3D on sim time, the camera image and keypoints."""
    rr = _rerun()
    rr.init("physpose_view", spawn=False)
    rr.save(str(output))
    bones = _bones(frames[0].body_names) if frames else []
    for f in frames:
        seconds = f.stamp_ns / 1e9
        if hasattr(rr, "set_time"):
            rr.set_time("sim_time", duration=seconds)
        else:  # rerun-sdk < 0.23
            rr.set_time_seconds("sim_time", seconds)
        pts = f.body_positions
        rr.log("world/humanoid/bodies", rr.Points3D(pts, radii=0.03, labels=f.body_names))
        rr.log("world/humanoid/bones", rr.LineStrips3D([np.stack([pts[a], pts[b]]) for a, b in bones]))
        if f.image is not None and camera:
            rr.log(f"{camera}/image", rr.Image(cv2.cvtColor(f.image, cv2.COLOR_BGR2RGB)))
            if f.keypoints is not None and len(f.keypoints):
                k = f.keypoints[0]
                rr.log(f"{camera}/image/keypoints", rr.Points2D(k[k[:, 2] > 0, :2], radii=2.0))
