"""Rerun logging of the bus's messages, live or from a bag (optional extra `physpose[view]`).

One `RerunLogger` turns each message it knows into Rerun entities on one timeline, `stamp` (the messages'
header stamps, so a bag and a live graph of the same run line up; a duration for sim time, else dates):

- `<cam>/image`: a camera's image: CompressedImage as its own JPEG/PNG bytes, or Image decoded (a raw Image
  of a camera whose compressed image is shown as well is left out);
- `<cam>/image/keypoints`: the 2D keypoints of a `/<cam>/...` Keypoints2D, coloured per person;
- `world/<topic>/<id>/{lines,joints}`: each person's simulated body (HumanPoses, e.g. world/body_poses/3);
  `world/<topic>/{lines,joints}` of a single HumanPose (`/ego_pose`, the ground truth `/human_pose`);
- `world/<topic>/<id>/lines`: body forecasts (PoseForecasts; a PoseForecast without the id), each sample's
  skeleton at a few future instants, fading with time and weight;
- `world/<topic>/lines`: predicted paths (AgentTrajectories), one strip per agent and sample, and the history.

The 3D drawing is physpose.viewer.scene's, the same as the Foxglove and RViz scenes. What a HumanPoses or a
PoseForecasts no longer carries (a person gone) is cleared. rerun-sdk is imported only here and only when
asked for: it is large and most uses of the viewer need none of it.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from physpose.interfaces import ns_from_time
from physpose.viewer.errors import ViewError
from physpose.viewer.scene import Layer, SceneStyle, body_layers, forecast_layers, path_layers

__all__ = ["LOGGED_TYPES", "RerunLogger", "camera_of", "log_bag", "open_recording", "recording_summary", "rerun_module"]

LOGGED_TYPES = (
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/Image",
    "physpose_msgs/msg/Keypoints2D",
    "physpose_msgs/msg/HumanPose",
    "physpose_msgs/msg/HumanPoses",
    "physpose_msgs/msg/PoseForecast",
    "physpose_msgs/msg/PoseForecasts",
    "physpose_msgs/msg/AgentTrajectories",
)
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
        self._handlers = {
            "sensor_msgs/msg/CompressedImage": self._compressed,
            "sensor_msgs/msg/Image": self._image,
            "physpose_msgs/msg/Keypoints2D": self._keypoints,
            "physpose_msgs/msg/HumanPose": self._pose,
            "physpose_msgs/msg/HumanPoses": self._poses,
            "physpose_msgs/msg/PoseForecast": self._forecast,
            "physpose_msgs/msg/PoseForecasts": self._forecasts,
            "physpose_msgs/msg/AgentTrajectories": self._paths,
        }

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
            ns = ns_from_time(msg.header.stamp)
            if self._sim_time is None:  # the first stamp decides: a bag's sim time from 0, or wall time
                self._sim_time = ns < _SIM_TIME_BELOW_NS
            if self._sim_time:
                self.rec.set_time("stamp", duration=np.timedelta64(ns, "ns"))
            else:
                self.rec.set_time("stamp", timestamp=np.datetime64(ns, "ns"))
            handler(topic, msg)
            self.logged[topic] = self.logged.get(topic, 0) + 1
        return True

    def flush(self) -> None:
        self.rec.flush()

    # -- images --------------------------------------------------------------------------------

    def _compressed(self, topic: str, msg: Any) -> None:
        fmt = str(msg.format).lower()
        media = "image/png" if "png" in fmt else "image/jpeg"
        self._compressed_cameras.add(camera_of(topic))
        self.rec.log(f"{camera_of(topic)}/image", self.rr.EncodedImage(contents=bytes(msg.data), media_type=media))

    def _image(self, topic: str, msg: Any) -> None:
        from physpose.interfaces import to_cv

        rgb = np.asarray(to_cv(msg, "rgb8"), dtype=np.uint8)
        self.rec.log(f"{camera_of(topic)}/image", self.rr.Image(rgb))

    def _keypoints(self, topic: str, msg: Any) -> None:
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
        self.rec.log(f"{camera_of(topic)}/image/keypoints", self.rr.Points2D(xy, radii=2.5, colors=colours or None))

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
            self.rec.log(f"{path}/lines", self.rr.LineStrips3D(strips, colors=np.array(strip_rgba, dtype=np.float32),
                                                              radii=self.style.line_m / 2))  # fmt: skip
        if points:
            self.rec.log(f"{path}/joints", self.rr.Points3D(np.concatenate(points), radii=self.style.sphere_m / 2,
                                                            colors=np.array(point_rgba, dtype=np.float32)))  # fmt: skip

    def _pose(self, topic: str, msg: Any) -> None:
        layers = body_layers(0, list(msg.body_names), msg.body_positions, self.style)
        self._draw(topic, {f"world/{_entity(topic)}": layers})

    def _poses(self, topic: str, msg: Any) -> None:
        entities = {
            f"world/{_entity(topic)}/{int(i)}": body_layers(int(i), list(p.body_names), p.body_positions, self.style)
            for i, p in zip(msg.ids, msg.poses, strict=True)
        }
        self._draw(topic, entities)

    def _forecast(self, topic: str, msg: Any) -> None:
        self._draw(topic, {f"world/{_entity(topic)}": forecast_layers(0, msg, self.style)})

    def _forecasts(self, topic: str, msg: Any) -> None:
        entities = {
            f"world/{_entity(topic)}/{int(i)}": forecast_layers(int(i), f, self.style)
            for i, f in zip(msg.ids, msg.forecasts, strict=True)
        }
        self._draw(topic, entities)

    def _paths(self, topic: str, msg: Any) -> None:
        if int(msg.num_samples) == 0:
            return
        from physpose.interfaces.prediction import trajectory_arrays

        layers = path_layers(msg, self.style)
        hist, _, _ = trajectory_arrays(msg)
        for a, agent in enumerate(msg.agent_ids):
            pts = np.column_stack([hist[a], np.full(len(hist[a]), 0.02)])
            layers.append(Layer(f"history/{int(agent)}", "strip", pts, (0.6, 0.6, 0.6, 1.0)))
        self._draw(topic, {f"world/{_entity(topic)}": layers})


def log_bag(path: str | Path, logger: RerunLogger, topics: Iterable[str] | None = None) -> dict[str, int]:
    """Logs every message of the bag's topics that the logger draws (all, or `topics`), in log-time order."""
    from physpose.bag import BagReader
    from physpose.interfaces import deserialize

    try:
        reader = BagReader(path)
    except Exception as err:
        raise ViewError(f"cannot open bag {path}: {err}") from err
    with reader:
        known = {t for t, i in reader.topics.items() if logger.knows(i.type_name)}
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
