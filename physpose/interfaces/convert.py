"""Conversions between messages and Python values: stamps as int nanoseconds, headers, HumanPose.

Images are in physpose.interfaces.images."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from physpose.interfaces.messages import Header, HumanPose, HumanPoses, Point, Pose, Quaternion, Time, Vector3, Wrench

__all__ = ["header", "human_pose", "human_poses", "ns_from_time", "time_from_ns"]


def time_from_ns(ns: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def ns_from_time(stamp: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def header(stamp_ns: int, frame_id: str = "") -> Header:
    """std_msgs/Header."""
    return Header(stamp=time_from_ns(stamp_ns), frame_id=frame_id)


def human_pose(
    stamp_ns: int,
    frame_id: str,
    joint_names: list[str],
    qpos: npt.NDArray[np.float64],
    qvel: npt.NDArray[np.float64],
    body_names: list[str],
    body_positions: npt.NDArray[np.float64],
    *,
    value: float = 0.0,
    fail_safe: bool = False,
    resets: int = 0,
    residual: npt.NDArray[np.float64] | None = None,
    failing: bool = False,
) -> Any:
    """physpose_msgs/HumanPose of a humanoid state (qpos in MuJoCo's layout: root xyz, root w-x-y-z, hinges).

    root_pose is read from qpos; residual is the heading-frame force (N) and torque (N m) of the step.
    """
    q = np.asarray(qpos, dtype=np.float64)
    w = np.zeros(6) if residual is None else np.asarray(residual, dtype=np.float64)
    vec = Vector3
    return HumanPose(
        header=header(stamp_ns, frame_id),
        joint_names=list(joint_names),
        qpos=np.array(q, dtype=np.float64),
        qvel=np.array(qvel, dtype=np.float64),
        body_names=list(body_names),
        body_positions=np.array(body_positions, dtype=np.float64).reshape(-1),
        root_pose=Pose(
            position=Point(x=float(q[0]), y=float(q[1]), z=float(q[2])),
            orientation=Quaternion(x=float(q[4]), y=float(q[5]), z=float(q[6]), w=float(q[3])),
        ),
        value=float(value),
        fail_safe=bool(fail_safe),
        resets=int(resets),
        residual=Wrench(
            force=vec(x=float(w[0]), y=float(w[1]), z=float(w[2])),
            torque=vec(x=float(w[3]), y=float(w[4]), z=float(w[5])),
        ),
        failing=bool(failing),
    )


def human_poses(stamp_ns: int, frame_id: str, ids: list[int], poses: list[Any]) -> Any:
    """physpose_msgs/HumanPoses: several people's HumanPose (built with `human_pose`) by track id."""
    if len(ids) != len(poses):
        raise ValueError(f"human_poses: {len(ids)} ids for {len(poses)} poses")
    return HumanPoses(header=header(stamp_ns, frame_id), ids=np.array(ids, dtype=np.uint32), poses=list(poses))
