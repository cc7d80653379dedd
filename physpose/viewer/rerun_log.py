"""Rerun logging of the bus's messages, live or from a bag (optional extra `physpose[view]`).

One `RerunLogger` turns each message it knows into Rerun entities on one timeline, `stamp` (the messages'
header stamps, so a bag and a live graph of the same run line up; a duration for sim time, else dates):

- `<cam>/image`: a camera's image: CompressedImage as its own JPEG/PNG bytes, or Image decoded (a raw Image
  of a camera whose compressed image is shown as well is left out);
- `<cam>/image/keypoints`: the 2D keypoints of a `/<cam>/...` Keypoints2D, coloured per person;
- `<space>/<topic>/<id>/{lines,joints}`: each person's simulated body (HumanPoses, e.g. world/body_poses/3);
  `<space>/<topic>/{lines,joints}` of a single HumanPose (`/ego_pose`, the ground truth `/human_pose`);
- `<space>/<topic>/<id>/lines`: body forecasts (PoseForecasts; a PoseForecast without the id), each sample's
  skeleton at a few future instants, fading with time and weight;
- `<space>/<topic>/lines`: predicted paths (AgentTrajectories), one strip per agent and sample, and the history.

The 3D space is the message's frame: `world` for world, ground (the ground calibration's floor, the
world's) and map; any other frame (ego_pose's `odom`: where the estimate started) is a space of its own,
`odom/...`, in a 3D view of its own, until /tf or /tf_static places it: a transform world -> odom is logged
at `world/odom` and the frame's things are drawn there, in the world view.

Each body and forecast once: a single-person topic (HumanPose `/body_pose`, PoseForecast `/pose_forecast`)
is left out when its per-id topic (the same name with an `s`: HumanPoses `/body_poses`, PoseForecasts
`/pose_forecasts`) is there, and what it drew is cleared when that topic appears later (`duplicate_of`).
Each source has its colour (`source_of`): the ground truth (`/human_pose`) green, ego_pose (the `ego`
topics, frame odom) violet, the other bodies (SimPoE's) orange; forecasts a lighter shade of theirs.

A blueprint goes with the recording (and again when a camera or a space appears): a 2D view per camera
(its image with its keypoints on it), a 3D view of `world` whose eye starts a few metres back from and
above the first body drawn, looking at it, and a 3D view per unplaced space.

The 3D drawing is physpose.viewer.estimate_scene's, the same as the Foxglove and RViz scenes. What a HumanPoses or a
PoseForecasts no longer carries (a person gone) is cleared. rerun-sdk is imported only here and only when
asked for: it is large and most uses of the viewer need none of it.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from physpose.interfaces import ns_from_time
from physpose.interfaces.messages import (
    AgentTrajectories,
    CompressedImage,
    HumanPose,
    HumanPoses,
    Image,
    Keypoints2D,
    PoseForecast,
    PoseForecasts,
    TFMessage,
)
from physpose.viewer.errors import ViewError
from physpose.viewer.estimate_scene import Layer, SceneStyle, body_layers, forecast_layers, path_layers

__all__ = [
    "LOGGED_TYPES",
    "SOURCE_RGB",
    "RerunLogger",
    "camera_of",
    "duplicate_of",
    "log_bag",
    "open_recording",
    "recording_blueprint",
    "recording_summary",
    "rerun_module",
    "source_of",
    "space_of",
]

LOGGED_TYPES = (
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/Image",
    "physpose_msgs/msg/Keypoints2D",
    "physpose_msgs/msg/HumanPose",
    "physpose_msgs/msg/HumanPoses",
    "physpose_msgs/msg/PoseForecast",
    "physpose_msgs/msg/PoseForecasts",
    "physpose_msgs/msg/AgentTrajectories",
    "tf2_msgs/msg/TFMessage",
)
SINGLE_OF = {  # a per-id type and its single-person one
    "physpose_msgs/msg/HumanPoses": "physpose_msgs/msg/HumanPose",
    "physpose_msgs/msg/PoseForecasts": "physpose_msgs/msg/PoseForecast",
}
WORLD_FRAMES = ("world", "ground", "map", "")
# per source: (body, forecast) colours
SOURCE_RGB = {
    "truth": ((0.2, 0.8, 0.3), (0.55, 0.9, 0.6)),
    "body": ((0.95, 0.55, 0.2), (0.3, 0.6, 1.0)),
    "ego": ((0.6, 0.35, 0.95), (0.85, 0.6, 1.0)),
}
EYE_OFFSET_M = (-4.0, -4.0, 2.5)  # the 3D view's first eye from the first body drawn: back and up
_SIM_TIME_BELOW_NS = 10**17  # stamps below about 3 years are sim time: a duration timeline, else dates
_PERSON_RGB = ((230, 90, 40), (40, 150, 230), (60, 200, 90), (220, 60, 200), (240, 200, 40), (120, 90, 230))


def rerun_module() -> Any:
    try:
        import rerun
    except ImportError as err:
        raise ViewError("--rerun needs rerun-sdk: pip install 'physpose[view]' (or pip install rerun-sdk)") from err
    return rerun


def open_recording(sink: str, application: str = "physpose") -> tuple[Any, str]:
    """A Rerun RecordingStream sending to `sink`: 'serve' (a gRPC server on loopback that viewers connect
    to; its URL is returned), 'serve:PORT', a viewer's URL (rerun+http://HOST:PORT/relay), or a FILE.rrd."""
    rr = rerun_module()
    rec = rr.RecordingStream(application)
    try:
        if sink == "serve" or sink.startswith("serve:"):
            port = int(sink.split(":", 1)[1]) if ":" in sink else None
            where = str(rec.serve_grpc(grpc_port=port))
        elif sink.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            rec.connect_grpc(sink)
            where = sink
        elif sink.endswith(".rrd"):
            Path(sink).parent.mkdir(parents=True, exist_ok=True)
            rec.save(sink)
            where = sink
        else:
            raise ViewError(f"Rerun sink {sink!r}: give 'serve', 'serve:PORT', a rerun+http:// URL or a FILE.rrd")
    except (ValueError, OSError, RuntimeError) as err:
        raise ViewError(f"Rerun sink {sink!r}: {err}") from err
    return rec, where


def camera_of(topic: str) -> str:
    """The camera of an image or keypoint topic: `/cam0/image_raw/compressed` → `cam0`; a topic at the root
    names itself."""
    parts = [p for p in topic.split("/") if p]
    return parts[0] if len(parts) > 1 else (parts[0] if parts else "camera")


def _entity(topic: str) -> str:
    return "/".join(p for p in topic.split("/") if p) or "root"


def duplicate_of(topic: str, type_name: str, topics: Mapping[str, str]) -> str | None:
    """The per-id topic that makes a single-person one a duplicate (`/body_pose` HumanPose when `/body_poses`
    HumanPoses is in `topics`, {topic: type}), else None: each body and forecast is drawn once."""
    plural = topic + "s"
    single = SINGLE_OF.get(topics.get(plural, ""))
    return plural if single is not None and single == type_name else None


def source_of(topic: str, frame_id: str = "") -> str:
    """Whose pose: 'truth' (the ground truth, `/human_pose`), 'ego' (ego_pose's topics, frame odom) or 'body'."""
    name = topic.rsplit("/", 1)[-1]
    if "ego" in topic or frame_id == "odom":
        return "ego"
    return "truth" if name in ("human_pose", "ground_truth") else "body"


def space_of(frame_id: str) -> str:
    """The Rerun space of a frame when nothing places it: `world` for the world's frames, else the frame."""
    frame = frame_id.strip("/")
    return "world" if frame in WORLD_FRAMES else _entity(frame)


class RerunLogger:
    """Logs messages (deserialized, by type name) to one Rerun recording; thread-safe."""

    def __init__(self, recording: Any, style: SceneStyle | None = None) -> None:
        self.rr = rerun_module()
        self.rec = recording
        self.style = style or SceneStyle()
        self.logged: dict[str, int] = {}  # messages logged per topic
        self._shown: dict[str, set[str]] = {}  # per group (topic): the entities the last message drew
        self._lock = threading.Lock()
        self._sim_time: bool | None = None
        self._compressed_cameras: set[str] = set()
        self._types: dict[str, str] = {}  # the topics seen, with their types
        self._placed: set[str] = set()  # frames /tf places in world (world/<frame>)
        self._cameras: list[str] = []
        self._spaces: list[str] = []  # 3D spaces of their own (unplaced frames)
        self._eye_target: tuple[float, float, float] | None = None
        self._sent: tuple[Any, ...] | None = None  # what the last blueprint showed
        self._styles = {
            source: dataclasses.replace(self.style, body_rgb=body, forecast_rgb=forecast)
            for source, (body, forecast) in SOURCE_RGB.items()
        }
        self._handlers: dict[str, Callable[[str, Any], None]] = {
            "sensor_msgs/msg/CompressedImage": self._compressed,
            "sensor_msgs/msg/Image": self._image,
            "physpose_msgs/msg/Keypoints2D": self._keypoints,
            "physpose_msgs/msg/HumanPose": self._pose,
            "physpose_msgs/msg/HumanPoses": self._poses,
            "physpose_msgs/msg/PoseForecast": self._forecast,
            "physpose_msgs/msg/PoseForecasts": self._forecasts,
            "physpose_msgs/msg/AgentTrajectories": self._paths,
            "tf2_msgs/msg/TFMessage": self._tf,
        }
        self.send_blueprint()

    def knows(self, type_name: str) -> bool:
        return type_name in self._handlers

    def log(self, topic: str, type_name: str, msg: Any) -> bool:
        """Logs one message at its header stamp; False for a type this logger does not draw."""
        handler = self._handlers.get(type_name)
        if handler is None:
            return False
        with self._lock:
            if type_name == "sensor_msgs/msg/Image" and camera_of(topic) in self._compressed_cameras:
                return False
            if self._types.get(topic) != type_name:
                self._types[topic] = type_name
                self._new_topic(topic, type_name)
            if duplicate_of(topic, type_name, self._types) is not None:
                return False
            if type_name == "tf2_msgs/msg/TFMessage":
                self._tf(topic, msg)
                self.logged[topic] = self.logged.get(topic, 0) + 1
                return True
            ns = ns_from_time(msg.header.stamp)
            if self._sim_time is None:  # the first stamp decides: a bag's sim time from 0, or wall time
                self._sim_time = ns < _SIM_TIME_BELOW_NS
            if self._sim_time:
                self.rec.set_time("stamp", duration=np.timedelta64(ns, "ns"))
            else:
                self.rec.set_time("stamp", timestamp=np.datetime64(ns, "ns"))
            handler(topic, msg)
            self.logged[topic] = self.logged.get(topic, 0) + 1
            self.send_blueprint()
        return True

    def flush(self) -> None:
        self.rec.flush()

    def _new_topic(self, topic: str, type_name: str) -> None:
        """A per-id topic came up: what its single-person topic drew goes."""
        single = SINGLE_OF.get(type_name)
        if single is not None and self._types.get(topic[:-1]) == single and topic.endswith("s"):
            for path in self._shown.pop(topic[:-1], set()):
                self.rec.log(path, self.rr.Clear(recursive=True))

    # -- layout -------------------------------------------------------------------------------------

    def blueprint(self) -> Any:
        """The layout: a 2D view per camera (image and keypoints), the world in 3D, each unplaced space in 3D."""
        rrb = self.rr.blueprint
        target = self._eye_target or (0.0, 0.0, 1.0)
        eye = tuple(t + o for t, o in zip(target, EYE_OFFSET_M, strict=True))
        world = rrb.Spatial3DView(
            origin="/world",
            name="world",
            eye_controls=rrb.EyeControls3D(position=eye, look_target=target, eye_up=(0.0, 0.0, 1.0)),
        )
        spaces = [rrb.Spatial3DView(origin=f"/{s}", name=f"{s} (not placed in world)") for s in self._spaces]
        cameras = [rrb.Spatial2DView(origin=f"/{c}", name=c) for c in self._cameras]
        column = [rrb.Vertical(*cameras)] if cameras else []
        return rrb.Blueprint(rrb.Horizontal(*column, rrb.Vertical(world, *spaces)), collapse_panels=True)

    def send_blueprint(self) -> None:
        """Sends the layout when what it shows changed."""
        key = (tuple(self._cameras), tuple(self._spaces), self._eye_target)
        if key != self._sent:
            self._sent = key
            self.rec.send_blueprint(self.blueprint(), make_active=True, make_default=True)

    def _camera(self, topic: str) -> str:
        cam = camera_of(topic)
        if cam not in self._cameras:
            self._cameras = sorted([*self._cameras, cam])
        return cam

    def _space(self, frame_id: str) -> str:
        """Where a frame's things go: world, world/<frame> (placed by /tf) or a space of its own."""
        space = space_of(frame_id)
        if space == "world":
            return space
        if space in self._placed:
            return f"world/{space}"
        if space not in self._spaces:
            self._spaces.append(space)
        return space

    def _style(self, topic: str, frame_id: str) -> SceneStyle:
        return self._styles[source_of(topic, frame_id)]

    def _look_at(self, positions: Any) -> None:
        if self._eye_target is None:
            pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
            if len(pts) and np.isfinite(pts).all():
                self._eye_target = tuple(float(v) for v in pts.mean(axis=0))  # type: ignore[assignment]

    def _tf(self, topic: str, msg: TFMessage) -> None:
        """Places the frames /tf puts under a world frame: a Transform3D at world/<frame>."""
        for t in msg.transforms:
            parent, child = space_of(str(t.header.frame_id)), space_of(str(t.child_frame_id))
            if parent != "world" or child == "world" or child.startswith("body_"):
                continue  # a body's root (hri_bodies) places nothing drawn here
            tr, q = t.transform.translation, t.transform.rotation
            self.rec.log(
                f"world/{child}",
                self.rr.Transform3D(translation=(tr.x, tr.y, tr.z), quaternion=(q.x, q.y, q.z, q.w)),
                static=True,
            )
            if child not in self._placed:
                self._placed.add(child)
                if child in self._spaces:  # drawn in a space of its own so far
                    self._spaces.remove(child)
                    self.rec.log(child, self.rr.Clear(recursive=True))

    # -- images --------------------------------------------------------------------------------

    def _compressed(self, topic: str, msg: CompressedImage) -> None:
        fmt = str(msg.format).lower()
        media = "image/png" if "png" in fmt else "image/jpeg"
        self._compressed_cameras.add(camera_of(topic))
        self.rec.log(f"{self._camera(topic)}/image", self.rr.EncodedImage(contents=bytes(msg.data), media_type=media))

    def _image(self, topic: str, msg: Image) -> None:
        from physpose.interfaces import to_cv

        rgb = np.asarray(to_cv(msg, "rgb8"), dtype=np.uint8)
        self.rec.log(f"{self._camera(topic)}/image", self.rr.Image(rgb))

    def _keypoints(self, topic: str, msg: Keypoints2D) -> None:
        n, k = int(msg.num_people), len(msg.keypoint_names)
        kps = np.asarray(msg.keypoints, dtype=np.float32).reshape(n, k, 3) if n and k else np.zeros((0, 0, 3))
        ids = list(msg.track_ids) if len(msg.track_ids) == n else list(range(n))
        pts: list[Any] = []
        colours: list[tuple[int, int, int]] = []
        for person, kp in zip(ids, kps, strict=True):
            seen = np.asarray(kp)[np.asarray(kp)[:, 2] > 0]
            pts.append(seen[:, :2])
            colours += [_PERSON_RGB[int(person) % len(_PERSON_RGB)]] * len(seen)
        xy = np.concatenate(pts) if pts else np.zeros((0, 2), dtype=np.float32)
        self.rec.log(f"{self._camera(topic)}/image/keypoints", self.rr.Points2D(xy, radii=2.5, colors=colours or None))

    # -- 3D -------------------------------------------------------------------------------------

    def _draw(self, group: str, entities: dict[str, list[Layer]]) -> None:
        """Logs each entity's layers; clears the group's entities the previous message drew and this one not."""
        for path, layers in entities.items():
            self._log_layers(path, layers)
        now = set(entities)
        for gone in self._shown.get(group, set()) - now:
            self.rec.log(gone, self.rr.Clear(recursive=True))
        self._shown[group] = now

    def _log_layers(self, path: str, layers: list[Layer]) -> None:
        strips: list[Any] = []
        strip_rgba: list[tuple[float, ...]] = []
        points: list[Any] = []
        point_rgba: list[tuple[float, ...]] = []
        for layer in layers:
            if layer.kind == "lines":
                strips += [layer.points[i : i + 2] for i in range(0, len(layer.points) - 1, 2)]
                strip_rgba += [layer.rgba] * (len(layer.points) // 2)
            elif layer.kind == "strip":
                strips.append(layer.points)
                strip_rgba.append(layer.rgba)
            elif layer.kind == "spheres":
                points.append(layer.points)
                point_rgba += [layer.rgba] * len(layer.points)
        if strips:
            self.rec.log(
                f"{path}/lines",
                self.rr.LineStrips3D(
                    strips, colors=np.array(strip_rgba, dtype=np.float32), radii=self.style.line_m / 2
                ),
            )
        if points:
            self.rec.log(
                f"{path}/joints",
                self.rr.Points3D(
                    np.concatenate(points), radii=self.style.sphere_m / 2, colors=np.array(point_rgba, dtype=np.float32)
                ),
            )

    def _pose(self, topic: str, msg: HumanPose) -> None:
        frame = str(msg.header.frame_id)
        space = self._space(frame)
        if space == "world":
            self._look_at(msg.body_positions)
        layers = body_layers(0, list(msg.body_names), msg.body_positions, self._style(topic, frame))
        self._draw(topic, {f"{space}/{_entity(topic)}": layers})

    def _poses(self, topic: str, msg: HumanPoses) -> None:
        frame = str(msg.header.frame_id)
        space, style = self._space(frame), self._style(topic, frame)
        if space == "world" and len(msg.poses):
            self._look_at(msg.poses[0].body_positions)
        entities = {
            f"{space}/{_entity(topic)}/{int(i)}": body_layers(int(i), list(p.body_names), p.body_positions, style)
            for i, p in zip(msg.ids, msg.poses, strict=True)
        }
        self._draw(topic, entities)

    def _forecast(self, topic: str, msg: PoseForecast) -> None:
        frame = str(msg.header.frame_id)
        style = self._style(topic, frame)
        self._draw(topic, {f"{self._space(frame)}/{_entity(topic)}": forecast_layers(0, msg, style)})

    def _forecasts(self, topic: str, msg: PoseForecasts) -> None:
        frame = str(msg.header.frame_id)
        space, style = self._space(frame), self._style(topic, frame)
        entities = {
            f"{space}/{_entity(topic)}/{int(i)}": forecast_layers(int(i), f, style)
            for i, f in zip(msg.ids, msg.forecasts, strict=True)
        }
        self._draw(topic, entities)

    def _paths(self, topic: str, msg: AgentTrajectories) -> None:
        if int(msg.num_samples) == 0:
            return
        from physpose.interfaces.prediction import trajectory_arrays

        layers = path_layers(msg, self.style)
        hist, _, _ = trajectory_arrays(msg)
        for a, agent in enumerate(msg.agent_ids):
            pts = np.column_stack([hist[a], np.full(len(hist[a]), 0.02)])
            layers.append(Layer(f"history/{int(agent)}", "strip", pts, (0.6, 0.6, 0.6, 1.0)))
        self._draw(topic, {f"{self._space(str(msg.header.frame_id))}/{_entity(topic)}": layers})


def log_bag(path: str | Path, logger: RerunLogger, topics: Iterable[str] | None = None) -> dict[str, int]:
    """Logs every message of the bag's topics that the logger draws (all, or `topics`), in log-time order."""
    from physpose.bag import BagReader
    from physpose.interfaces import deserialize

    try:
        reader = BagReader(path)
    except Exception as err:
        raise ViewError(f"cannot open bag {path}: {err}") from err
    with reader:
        types = {t: i.type_name for t, i in reader.topics.items() if logger.knows(i.type_name)}
        known = {t for t, ty in types.items() if duplicate_of(t, ty, types) is None}  # each body once
        wanted = known if topics is None else known & set(topics)
        if not wanted:
            have = ", ".join(f"{t} [{i.type_name}]" for t, i in sorted(reader.topics.items())) or "none"
            raise ViewError(f"{path}: no topic Rerun can show (topics: {have})")
        for m in reader.messages(sorted(wanted)):
            try:
                msg = deserialize(m.data, m.type_name)
            except Exception as err:
                raise ViewError(f"{path}: a {m.type_name} on {m.topic} at {m.log_time_ns} ns: {err}") from err
            logger.log(m.topic, m.type_name, msg)
    logger.flush()
    return dict(logger.logged)


def recording_summary(path: str | Path) -> dict[str, dict[str, Any]]:
    """What an .rrd holds: per entity path, its rows (logged instants), archetypes and timelines (static
    data left out)."""
    from rerun.chunk import RrdReader

    rerun_module()
    out: dict[str, dict[str, Any]] = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            continue
        entry = out.setdefault(chunk.entity_path, {"rows": 0, "archetypes": set(), "timelines": set()})
        entry["rows"] += chunk.num_rows
        entry["timelines"] |= set(chunk.timeline_names)
        names = chunk.to_record_batch().schema.names
        entry["archetypes"] |= {n.split(":", 1)[0] for n in names if ":" in n}
    return out


def recording_blueprint(path: str | Path) -> list[dict[str, Any]]:
    """The views of an .rrd's last blueprint, in layout order: per view its kind ('2D', '3D'), name, origin,
    contents and, for 3D, the eye's position, look target and up ({} when none was sent)."""
    from rerun.chunk import RrdReader

    rerun_module()
    reader = RrdReader(path)
    stores = reader.blueprints()
    if not stores:
        return []
    sent: list[tuple[Any, dict[str, dict[str, Any]]]] = []  # each blueprint sent: (its log time, its entities)
    for store in stores:
        entities: dict[str, dict[str, Any]] = {}  # per entity: each component's last value
        when: Any = None
        for chunk in reader.stream(store=store):
            batch = chunk.to_record_batch()
            for i, name in enumerate(batch.schema.names):
                values = [v for v in batch.column(i).to_pylist() if v is not None]
                if name == "log_time" and chunk.entity_path.strip("/") == "viewport" and values:
                    when = values[-1]
                elif ":" in name and values:
                    entities.setdefault(chunk.entity_path.strip("/"), {})[name.split(":", 1)[1]] = values[-1]
        if when is not None:
            sent.append((when, entities))
    if not sent:
        return []
    latest = max(sent, key=lambda s: s[0])[1]
    views: list[dict[str, Any]] = []

    def walk(entity: str) -> None:
        parts = latest.get(entity, {})
        if entity.startswith("view/"):
            eye = latest.get(f"{entity}/EyeControls3D", {})
            views.append(
                {
                    "kind": parts.get("class_identifier", [""])[0],
                    "name": parts.get("display_name", [""])[0],
                    "origin": parts.get("space_origin", [""])[0],
                    "contents": latest.get(f"{entity}/ViewContents", {}).get("query", []),
                    "eye": {k: tuple(v[0]) for k, v in eye.items() if v},
                }
            )
        for child in parts.get("contents", []):
            walk(str(child))

    root = latest.get("viewport", {}).get("root_container")
    if root:
        import uuid

        walk(f"container/{uuid.UUID(bytes=bytes(root[0]))}")
    return views
