"""ETH/UCY scenes as bags of agent positions (what a tracker would publish), for replay and tests.

Each annotation frame becomes one AgentTrajectories message on `/agents` with one history step per
agent and no samples, stamped at the frame's time (0.4 s per 10 annotation frames). With
`--detections`, the scene is instead seen by a virtual camera (physpose.trajectories.virtual_camera):
Keypoints2D detections on `/keypoints` for the tracker, with the camera_info and ground YAML beside.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from physpose.bag import BagError, BagWriter
from physpose.interfaces import serialize, time_from_ns
from physpose.interfaces.messages import AgentTrajectories, Header
from physpose.trajectories.eth_ucy import DT, FRAME_STEP, PAST_STEPS, Sample, read_table

__all__ = ["agents_msg", "frames_to_bag", "sample_frames", "scene_frames"]

Frame = tuple[int, list[int], np.ndarray]  # stamp ns, ids, positions (N, 2)


def agents_msg(stamp_ns: int, ids: Sequence[int], positions: np.ndarray, frame_id: str = "world") -> Any:
    """Agent positions as an AgentTrajectories message: history_steps 1, no samples."""
    cls = AgentTrajectories
    header = Header(stamp=time_from_ns(stamp_ns), frame_id=frame_id)
    return cls(
        header=header,
        forecast_stamp=time_from_ns(stamp_ns),
        agent_ids=np.asarray(ids, dtype=np.uint32),
        num_agents=len(ids),
        history_steps=1,
        num_samples=0,
        num_steps=0,
        dt=DT,
        history=np.asarray(positions, dtype=np.float32).reshape(-1),
        samples=np.zeros(0, np.float32),
        weights=np.zeros(0, np.float32),
    )


def frame_ns(frame: int, start_ns: int = 1_000_000_000) -> int:
    return start_ns + round(frame / FRAME_STEP * DT * 1e9)


def scene_frames(table: np.ndarray) -> list[Frame]:
    """Every annotation frame of a scene with all agents in it."""
    out = []
    for f in np.unique(table[:, 0]):
        rows = table[table[:, 0] == f]
        out.append((frame_ns(int(f)), rows[:, 1].astype(int).tolist(), rows[:, 2:4]))
    return out


def sample_frames(samples: Iterable[Sample]) -> list[Frame]:
    """The 8 observed frames of each sample, only its agents (what the offline protocol sees)."""
    out = []
    for s in samples:
        world = s.past + s.centre
        for k in range(PAST_STEPS):
            frame = s.frame - (PAST_STEPS - 1 - k) * FRAME_STEP
            out.append((frame_ns(frame), s.ids.tolist(), world[:, k]))
    return out


def frames_to_bag(frames: Iterable[Frame], path: str | Path, topic: str = "/agents") -> Path:
    path = Path(path)
    with BagWriter(path) as writer:
        writer.add_channel(topic, "physpose_msgs/msg/AgentTrajectories")
        for stamp, ids, pos in frames:
            writer.write(topic, stamp, serialize(agents_msg(stamp, ids, pos)))
    return path


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Convert an ETH/UCY scene file into an MCAP bag of agent positions")
    p.add_argument("scene", help="tab-separated frame, id, x, y file")
    p.add_argument("output", help="MCAP file to write")
    p.add_argument("--topic", default=None, help="(default /agents, or /keypoints with --detections)")
    p.add_argument(
        "--detections",
        action="store_true",
        help="write what a virtual camera's person detector sees (Keypoints2D at 10 Hz) for the tracker, "
        "and OUTPUT.camera.yaml, OUTPUT.ground.yaml beside it",
    )
    p.add_argument("--seconds", type=float, default=60.0, help="with --detections: the scene's first seconds")
    a = p.parse_args(argv)
    try:
        return _convert(a)
    except (BagError, OSError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


def _convert(a: argparse.Namespace) -> int:
    if a.detections:
        from physpose.trajectories.virtual_camera import write_scene

        _, info, ground = write_scene(a.scene, a.output, a.seconds, topic=a.topic or "/keypoints")
        print(f"wrote {a.output}, {info} and {ground}")
        return 0
    frames_to_bag(scene_frames(read_table(a.scene)), a.output, a.topic or "/agents")
    print(f"wrote {a.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
