"""Forecast people for robots' stacks: autoware_perception_msgs/PredictedObjects (Autoware's planners) and
people_msgs/People (Nav2's social costmap layers) from a physpose_msgs/AgentTrajectories.

Each agent is a PEDESTRIAN object whose `predicted_paths` are its K samples (the samples are joint
futures of all agents; an agent's path k has the confidence of joint sample k), `time_step` the
forecast's dt; the path starts at the first forecast step (forecast_stamp + dt), as Autoware's predicted
paths start after the object's current pose. The initial pose is the last history position, heading
along the last history step; the twist is that step's velocity, in the object's own frame as Autoware
expects (x forward). Object ids are UUIDs derived from the track id (the same id, the same UUID).
"""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np
import numpy.typing as npt

from physpose.interfaces.convert import header, time_from_ns
from physpose.interfaces.messages import (
    UUID,
    AgentTrajectories,
    Duration,
    Header,
    People,
    Person,
    Point,
    Pose,
    Quaternion,
)
from physpose.interfaces.typestore import InterfaceError, msg_class

__all__ = ["PEDESTRIAN_SIZE", "object_uuid", "people", "predicted_objects", "trajectory_arrays"]

PEDESTRIAN_SIZE = (0.6, 0.6, 1.7)  # cylinder: diameter, diameter, height (m)
_NAMESPACE = uuid.UUID("7d1c5c63-3c1d-4b43-9d1b-0b7e0f6d1e55")  # physpose's: uuid5(this, "agent/<id>")


def object_uuid(agent_id: int) -> npt.NDArray[np.uint8]:
    """The 16 bytes of unique_identifier_msgs/UUID of a track id: uuid5 of physpose's namespace."""
    return np.frombuffer(uuid.uuid5(_NAMESPACE, f"agent/{int(agent_id)}").bytes, dtype=np.uint8).copy()


def trajectory_arrays(
    msg: AgentTrajectories,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """history (N, H, 2), samples (K, N, T, 2) and weights (K,) of an AgentTrajectories, checked."""
    n, h, k, t = int(msg.num_agents), int(msg.history_steps), int(msg.num_samples), int(msg.num_steps)
    hist, samples, weights = (np.asarray(a, dtype=np.float64) for a in (msg.history, msg.samples, msg.weights))
    if len(msg.agent_ids) != n or hist.size != n * h * 2 or samples.size != k * n * t * 2 or weights.size != k:
        raise InterfaceError(
            f"AgentTrajectories: sizes do not match num_agents {n}, history_steps {h}, num_samples {k}, num_steps {t}"
        )
    return hist.reshape(n, h, 2), samples.reshape(k, n, t, 2), weights


def _yaw_quat(yaw: float) -> Any:
    return Quaternion(x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))


def _pose(xy: npt.NDArray[np.float64], yaw: float) -> Any:
    point = Point(x=float(xy[0]), y=float(xy[1]), z=0.0)
    return Pose(position=point, orientation=_yaw_quat(yaw))


def _headings(points: npt.NDArray[np.float64], start_yaw: float) -> list[float]:
    """The heading at each point of a path: along the step that reaches it (the previous one if still)."""
    out, yaw, prev = [], start_yaw, None
    for p in points:
        if prev is not None and np.hypot(*(p - prev)) > 1e-6:
            yaw = float(np.arctan2(p[1] - prev[1], p[0] - prev[0]))
        out.append(yaw)
        prev = p
    return out


def _velocity(hist: npt.NDArray[np.float64], dt: float) -> npt.NDArray[np.float64]:
    """The velocity (m/s) of an agent's last history step; zero with one position."""
    return (hist[-1] - hist[-2]) / dt if len(hist) >= 2 and dt > 0 else np.zeros(2)


def _state(hist: npt.NDArray[np.float64], dt: float) -> tuple[npt.NDArray[np.float64], float, float]:
    """Position, heading and speed at the end of an agent's history."""
    vel = _velocity(hist, dt)
    speed = float(np.hypot(*vel))
    return hist[-1], (float(np.arctan2(vel[1], vel[0])) if speed > 1e-6 else 0.0), speed


def predicted_objects(msg: AgentTrajectories) -> Any:
    """autoware_perception_msgs/PredictedObjects of an AgentTrajectories (header: the forecast's frame and
    forecast_stamp, the time the initial poses hold for)."""
    hist, samples, weights = trajectory_arrays(msg)
    dt = float(msg.dt)
    cls: dict[str, Any] = {
        n: msg_class(f"autoware_perception_msgs/msg/{n}")
        for n in (
            "PredictedObjects",
            "PredictedObject",
            "PredictedObjectKinematics",
            "PredictedPath",
            "ObjectClassification",
            "Shape",
        )
    }
    g = {
        n: msg_class(f"geometry_msgs/msg/{n}")
        for n in (
            "PoseWithCovariance",
            "TwistWithCovariance",
            "AccelWithCovariance",
            "Twist",
            "Accel",
            "Vector3",
            "Polygon",
        )
    }
    zero = g["Vector3"](x=0.0, y=0.0, z=0.0)
    cov = np.zeros(36, dtype=np.float64)
    duration = Duration
    step = time_from_ns(round(dt * 1e9))
    objects = []
    for a, agent in enumerate(msg.agent_ids):
        pos, yaw, speed = _state(hist[a], dt)
        paths = []
        for k in range(len(weights)):
            pts = samples[k, a]
            heads = _headings(np.vstack([pos[None], pts]), yaw)[1:]
            paths.append(
                cls["PredictedPath"](
                    path=[_pose(p, y) for p, y in zip(pts, heads, strict=True)],
                    time_step=duration(sec=step.sec, nanosec=step.nanosec),
                    confidence=float(np.clip(weights[k], 0.0, 1.0)),
                )
            )
        kin = cls["PredictedObjectKinematics"](
            initial_pose_with_covariance=g["PoseWithCovariance"](pose=_pose(pos, yaw), covariance=cov.copy()),
            initial_twist_with_covariance=g["TwistWithCovariance"](
                twist=g["Twist"](linear=g["Vector3"](x=speed, y=0.0, z=0.0), angular=zero), covariance=cov.copy()
            ),
            initial_acceleration_with_covariance=g["AccelWithCovariance"](
                accel=g["Accel"](linear=zero, angular=zero), covariance=cov.copy()
            ),
            predicted_paths=paths,
        )
        size = g["Vector3"](x=PEDESTRIAN_SIZE[0], y=PEDESTRIAN_SIZE[1], z=PEDESTRIAN_SIZE[2])
        shape = cls["Shape"](type=cls["Shape"].CYLINDER, footprint=g["Polygon"](points=[]), dimensions=size)
        label = cls["ObjectClassification"](label=cls["ObjectClassification"].PEDESTRIAN, probability=1.0)
        objects.append(
            cls["PredictedObject"](
                object_id=UUID(uuid=object_uuid(int(agent))),
                existence_probability=1.0,
                classification=[label],
                kinematics=kin,
                shape=shape,
            )
        )
    return cls["PredictedObjects"](header=_forecast_header(msg), objects=objects)


def _forecast_header(msg: AgentTrajectories) -> Header:
    stamp = msg.forecast_stamp
    return header(int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec), msg.header.frame_id)


def people(msg: AgentTrajectories) -> People:
    """people_msgs/People of an AgentTrajectories: each agent's last position and velocity (frame of the
    forecast; reliability 1; name the track id), what Nav2's social layers read."""
    hist, _, _ = trajectory_arrays(msg)
    dt = float(msg.dt)
    point = Point
    person = Person
    out = []
    for a, agent in enumerate(msg.agent_ids):
        pos, vel = hist[a, -1], _velocity(hist[a], dt)
        out.append(
            person(
                name=str(int(agent)),
                position=point(x=float(pos[0]), y=float(pos[1]), z=0.0),
                velocity=point(x=float(vel[0]), y=float(vel[1]), z=0.0),
                reliability=1.0,
                tagnames=[],
                tags=[],
            )
        )
    return People(header=_forecast_header(msg), people=out)
