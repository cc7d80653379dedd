"""3D scenes of the estimates for Foxglove (foxglove_msgs/SceneUpdate) and RViz
(visualization_msgs/MarkerArray): each person's simulated skeleton (bones as lines, bodies as spheres),
their body forecasts (each sample's skeleton at a few future instants, fading with time, its weight in
its opacity), the people's predicted paths (a line per sample), and the ground plane.

Entity and marker ids are stable (`body/<id>`, `forecast/<id>`, `paths`, `ground`), so each update
replaces the previous one; a lifetime of `lifetime_s` lets the viewers drop what stops coming.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from physpose.interfaces import header, msg_class, time_from_ns
from physpose.interfaces.messages import (
    ColorRGBA,
    CompressedImage,
    Duration,
    Marker,
    MarkerArray,
    MeshFile,
    Point,
    Pose,
    Quaternion,
    Vector3,
)
from physpose.interfaces.prediction import trajectory_arrays
from physpose.viewer.skeleton import bones

__all__ = ["SceneStyle", "markers", "scene_update"]

Points = npt.NDArray[np.float64]


@dataclass(frozen=True)
class SceneStyle:
    body_rgb: tuple[float, float, float] = (0.95, 0.55, 0.2)
    forecast_rgb: tuple[float, float, float] = (0.3, 0.6, 1.0)
    path_rgb: tuple[float, float, float] = (0.2, 0.85, 0.4)
    sphere_m: float = 0.07
    line_m: float = 0.03
    forecast_at_s: tuple[float, ...] = (0.5, 1.0, 2.0)  # future instants drawn of each sample
    lifetime_s: float = 0.5
    ground_m: float = 20.0


@dataclass(frozen=True)
class Layer:
    """One drawable thing: lines (pairs of points), spheres, a strip; colour with alpha; an id."""

    id: str
    kind: str  # "lines", "spheres", "strip", "ground"
    points: Points
    rgba: tuple[float, float, float, float]


def body_layers(track: int, body_names: Sequence[str], positions: Points, style: SceneStyle) -> list[Layer]:
    pos = np.asarray(positions, dtype=np.float64).reshape(len(body_names), 3)
    pairs = bones(body_names)
    segs = np.array([pos[i] for pair in pairs for i in pair]) if pairs else np.zeros((0, 3))
    return [
        Layer(f"body/{track}/bones", "lines", segs, (*style.body_rgb, 1.0)),
        Layer(f"body/{track}/joints", "spheres", pos, (*style.body_rgb, 1.0)),
    ]


def forecast_layers(track: int, forecast: Any, style: SceneStyle) -> list[Layer]:
    names = list(forecast.body_names)
    k, t = int(forecast.num_samples), int(forecast.num_steps)
    if k == 0 or t == 0:
        return []
    pos = np.asarray(forecast.positions, dtype=np.float64).reshape(k, t, len(names), 3)
    weights = np.asarray(forecast.weights, dtype=np.float64)
    pairs = bones(names)
    out = []
    for j, at in enumerate(style.forecast_at_s):
        step = min(t - 1, max(0, round(at / float(forecast.dt)) - 1))
        fade = 1.0 - j / max(len(style.forecast_at_s), 1)
        for s in range(k):
            segs = np.array([pos[s, step, i] for pair in pairs for i in pair])
            alpha = float(np.clip(0.15 + 0.85 * fade * min(1.0, weights[s] * k), 0.05, 1.0))
            out.append(Layer(f"forecast/{track}/{s}/{j}", "lines", segs, (*style.forecast_rgb, alpha)))
    return out


def path_layers(trajectories: Any, style: SceneStyle) -> list[Layer]:
    hist, samples, weights = trajectory_arrays(trajectories)
    out = []
    for a, agent in enumerate(trajectories.agent_ids):
        for s in range(len(weights)):
            pts = np.vstack([hist[a, -1:], samples[s, a]])
            pts3 = np.column_stack([pts, np.full(len(pts), 0.02)])
            alpha = float(np.clip(0.2 + 0.8 * weights[s] * len(weights), 0.1, 1.0))
            out.append(Layer(f"paths/{int(agent)}/{s}", "strip", pts3, (*style.path_rgb, alpha)))
    return out


def ground_layer(style: SceneStyle) -> Layer:
    return Layer("ground", "ground", np.zeros((1, 3)), (0.5, 0.5, 0.5, 0.3))


# ----------------------------------------------------------------------------------------------
# Foxglove and RViz messages of the layers


def _point(p: Points) -> Any:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _identity() -> Any:
    return Pose(position=_point(np.zeros(3)), orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))


def _lifetime(layer: Layer, life: Any) -> Any:
    """The layer's lifetime: the ground stays (0: forever), the rest goes after `life`."""
    duration = Duration
    return duration(sec=0, nanosec=0) if layer.kind == "ground" else duration(sec=life.sec, nanosec=life.nanosec)


def scene_update(stamp_ns: int, frame_id: str, layers: Sequence[Layer], style: SceneStyle) -> Any:
    """foxglove_msgs/SceneUpdate: one entity per layer (its id), lines, spheres or a cube for the ground."""
    f: dict[str, Any] = {
        n: msg_class(f"foxglove_msgs/msg/{n}")
        for n in ("SceneUpdate", "SceneEntity", "LinePrimitive", "SpherePrimitive", "CubePrimitive", "Color")
    }
    vec = Vector3
    life = time_from_ns(round(style.lifetime_s * 1e9))
    entities = []
    for layer in layers:
        color = f["Color"](r=layer.rgba[0], g=layer.rgba[1], b=layer.rgba[2], a=layer.rgba[3])
        lines, spheres, cubes = [], [], []
        if layer.kind in ("lines", "strip"):
            kind = f["LinePrimitive"].LINE_LIST if layer.kind == "lines" else f["LinePrimitive"].LINE_STRIP
            lines.append(
                f["LinePrimitive"](
                    type=kind,
                    pose=_identity(),
                    thickness=style.line_m,
                    scale_invariant=False,
                    points=[_point(p) for p in layer.points],
                    color=color,
                    colors=[],
                    indices=np.zeros(0, dtype=np.uint32),
                )
            )
        elif layer.kind == "spheres":
            for p in layer.points:
                pose = _identity()
                pose.position = _point(p)
                spheres.append(
                    f["SpherePrimitive"](
                        pose=pose, size=vec(x=style.sphere_m, y=style.sphere_m, z=style.sphere_m), color=color
                    )
                )
        else:
            pose = _identity()
            pose.position = _point(np.array([0.0, 0.0, -0.005]))
            size = vec(x=style.ground_m, y=style.ground_m, z=0.01)
            cubes.append(f["CubePrimitive"](pose=pose, size=size, color=color))
        entities.append(
            f["SceneEntity"](
                timestamp=time_from_ns(stamp_ns),
                frame_id=frame_id,
                id=layer.id,
                lifetime=_lifetime(layer, life),
                frame_locked=False,
                metadata=[],
                arrows=[],
                cubes=cubes,
                spheres=spheres,
                cylinders=[],
                lines=lines,
                triangles=[],
                texts=[],
                models=[],
            )
        )
    return f["SceneUpdate"](deletions=[], entities=entities)


def markers(stamp_ns: int, frame_id: str, layers: Sequence[Layer], style: SceneStyle) -> Any:
    """visualization_msgs/MarkerArray of the same layers (namespace = the layer id's first part)."""
    marker: Any = Marker
    rgba = ColorRGBA
    vec = Vector3
    life = time_from_ns(round(style.lifetime_s * 1e9))
    head = header(stamp_ns, frame_id)
    out = []
    for i, layer in enumerate(layers):
        kind = {
            "lines": marker.LINE_LIST,
            "strip": marker.LINE_STRIP,
            "spheres": marker.SPHERE_LIST,
            "ground": marker.CUBE,
        }[layer.kind]
        scale = {
            "lines": vec(x=style.line_m, y=0.0, z=0.0),
            "strip": vec(x=style.line_m, y=0.0, z=0.0),
            "spheres": vec(x=style.sphere_m, y=style.sphere_m, z=style.sphere_m),
            "ground": vec(x=style.ground_m, y=style.ground_m, z=0.01),
        }[layer.kind]
        pose = _identity()
        if layer.kind == "ground":
            pose.position = _point(np.array([0.0, 0.0, -0.005]))
        out.append(
            marker(
                header=head,
                ns=layer.id.split("/")[0],
                id=i,
                type=kind,
                action=marker.ADD,
                pose=pose,
                scale=scale,
                color=rgba(r=layer.rgba[0], g=layer.rgba[1], b=layer.rgba[2], a=layer.rgba[3]),
                lifetime=_lifetime(layer, life),
                frame_locked=False,
                points=[] if layer.kind == "ground" else [_point(p) for p in layer.points],
                colors=[],
                texture_resource="",
                texture=CompressedImage(header=header(0), format="", data=np.zeros(0, dtype=np.uint8)),
                uv_coordinates=[],
                text="",
                mesh_resource="",
                mesh_file=MeshFile(filename="", data=np.zeros(0, dtype=np.uint8)),
                mesh_use_embedded_materials=False,
            )
        )
    return MarkerArray(markers=out)
