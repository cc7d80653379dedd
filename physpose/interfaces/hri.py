"""REP-155 (ROS4HRI) bodies from physpose's messages: hri_msgs/IdsList, hri_msgs/Skeleton2D,
sensor_msgs/JointState and the root transform, as /humans/bodies/... carries them.

Body ids are REP-155 strings: `b<track id>` (a topic-name token cannot start with a digit), so track 3
is /humans/bodies/b3/skeleton2d with TF frame body_b3.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from physpose.interfaces.convert import header
from physpose.interfaces.messages import (
    IdsList,
    JointState,
    NormalizedPointOfInterest2D,
    Quaternion,
    Skeleton2D,
    Transform,
    TransformStamped,
    Vector3,
)
from physpose.interfaces.typestore import InterfaceError

__all__ = [
    "OPENPOSE_18",
    "body_id",
    "body_topic",
    "ids_list",
    "joint_state",
    "root_transform",
    "skeleton2d",
]

# hri_msgs/Skeleton2D's order (OpenPose's COCO model): NOSE = 0 ... RIGHT_EAR = 17; the neck is the
# shoulders' midpoint, as OpenPose defines it
OPENPOSE_18: tuple[str, ...] = (
    "nose",
    "neck",
    "right_shoulder",
    "right_elbow",
    "right_wrist",
    "left_shoulder",
    "left_elbow",
    "left_wrist",
    "right_hip",
    "right_knee",
    "right_ankle",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
)


def body_id(track_id: int) -> str:
    return f"b{int(track_id)}"


def body_topic(track_id: int, leaf: str) -> str:
    """/humans/bodies/<id>/<leaf> (REP-155)."""
    return f"/humans/bodies/{body_id(track_id)}/{leaf}"


def ids_list(stamp_ns: int, frame_id: str, track_ids: Sequence[int]) -> Any:
    """hri_msgs/IdsList of the bodies followed now (/humans/bodies/tracked)."""
    return IdsList(header=header(stamp_ns, frame_id), ids=[body_id(i) for i in track_ids])


def skeleton2d(
    stamp_ns: int, frame_id: str, names: Sequence[str], keypoints: npt.NDArray[Any], width: int, height: int
) -> Any:
    """hri_msgs/Skeleton2D of one person's keypoints (K x 3: u, v in pixels, confidence) named `names`:
    coordinates normalised by the image size into [0, 1], c the confidence; a point the keypoint set lacks
    (or one outside the image) has c = 0."""
    if width <= 0 or height <= 0:
        raise InterfaceError(f"skeleton2d: image size {width}x{height} is not positive")
    kp = np.asarray(keypoints, dtype=np.float64).reshape(len(names), 3)
    index = {n: i for i, n in enumerate(names)}
    point = NormalizedPointOfInterest2D

    def get(name: str) -> tuple[float, float, float]:
        if name == "neck" and "neck" not in index and {"left_shoulder", "right_shoulder"} <= set(index):
            a, b = kp[index["left_shoulder"]], kp[index["right_shoulder"]]
            return (a[0] + b[0]) / 2, (a[1] + b[1]) / 2, min(a[2], b[2])
        if name not in index:
            return 0.0, 0.0, 0.0
        u, v, c = kp[index[name]]
        return float(u), float(v), float(c)

    points = []
    for name in OPENPOSE_18:
        u, v, c = get(name)
        x, y = u / width, v / height
        inside = np.isfinite([x, y, c]).all() and 0.0 <= x <= 1.0 and 0.0 <= y <= 1.0
        points.append(
            point(
                x=float(np.clip(x, 0, 1)) if inside else 0.0,
                y=float(np.clip(y, 0, 1)) if inside else 0.0,
                c=float(np.clip(c, 0, 1)) if inside else 0.0,
            )
        )
    return Skeleton2D(header=header(stamp_ns, frame_id), skeleton=points)


def joint_state(pose: Any, track_id: int) -> Any:
    """sensor_msgs/JointState of a physpose_msgs/HumanPose: its hinges (qpos after the free root's 7
    values, qvel after its 6) under the URDF's names `<joint>_<id>` (physpose.humanoid.urdf)."""
    names = list(pose.joint_names)
    q, dq = np.asarray(pose.qpos, dtype=np.float64), np.asarray(pose.qvel, dtype=np.float64)
    if len(q) != 7 + len(names) or len(dq) != 6 + len(names):
        raise InterfaceError(
            f"joint_state: {len(names)} joint names for {len(q)} qpos and {len(dq)} qvel "
            "(expected a free root and one value per hinge)"
        )
    suffix = body_id(track_id)
    return JointState(
        header=pose.header,
        name=[f"{n}_{suffix}" for n in names],
        position=q[7:].copy(),
        velocity=dq[6:].copy(),
        effort=np.zeros(0, dtype=np.float64),
    )


def root_transform(pose: Any, track_id: int) -> Any:
    """geometry_msgs/TransformStamped header.frame_id -> body_<id> of a HumanPose's root pose."""
    p, o = pose.root_pose.position, pose.root_pose.orientation
    vec, quat = Vector3, Quaternion
    return TransformStamped(
        header=pose.header,
        child_frame_id=f"body_{body_id(track_id)}",
        transform=Transform(translation=vec(x=p.x, y=p.y, z=p.z), rotation=quat(x=o.x, y=o.y, z=o.z, w=o.w)),
    )
