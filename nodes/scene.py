"""The estimates as a 3D scene for Foxglove (foxglove_msgs/SceneUpdate on `scene`) and RViz
(visualization_msgs/MarkerArray on `markers`): the simulated skeletons of `body_poses`, the latest body
forecasts of `pose_forecasts` (fading with time), the latest predicted paths of `trajectories`, and the
ground plane; one update per HumanPoses, drawn only while something subscribes to `scene` or `markers` (a
viewer, a bridge, a bag recorder: with nobody, drawing three people and their forecasts cost a fifth of a
core at 10 Hz). Drawing: physpose.viewer.estimate_scene. Recorded in a bag, Foxglove opens
them with the camera image (launch/foxglove_layout.json)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from physpose.interfaces import ns_from_time
from physpose.interfaces.messages import AgentTrajectories, HumanPoses, MarkerArray, PoseForecasts, SceneUpdate
from physpose.node import Node, NodeOptions, param
from physpose.node.parameters import OFF
from physpose.qos import DEFAULT
from physpose.viewer.estimate_scene import (
    SceneStyle,
    body_layers,
    forecast_layers,
    ground_layer,
    markers,
    path_layers,
    scene_update,
)

__all__ = ["Scene", "SceneParams"]


@dataclass
class SceneParams:
    foxglove: bool = param(True, "publish foxglove_msgs/SceneUpdate on `scene`")
    rviz: bool = param(True, "publish visualization_msgs/MarkerArray on `markers`")
    lifetime_s: float = param(0.5, "seconds a drawn thing stays when no update replaces it", above=0.0)
    max_hz: float = param(
        0.0,
        "at most this many updates a second, by the poses' stamps",
        above=0.0,
        special={0.0: f"{OFF}: one update per HumanPoses"},
    )


class Scene(Node):
    Params = SceneParams
    params: SceneParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("scene", options)
        p = self.params
        self.style = SceneStyle(lifetime_s=p.lifetime_s)
        self._scene = self.create_publisher(SceneUpdate, "scene", DEFAULT) if p.foxglove else None
        self._markers = self.create_publisher(MarkerArray, "markers", DEFAULT) if p.rviz else None
        self._forecasts: Any = None
        self._paths: Any = None
        self.updates = 0
        self.unwatched = 0  # poses left undrawn: nobody subscribed
        self._last_ns: int | None = None  # with max_hz: when the next update is due
        self.create_subscription(HumanPoses, "body_poses", self._on_poses, DEFAULT)
        self.create_subscription(PoseForecasts, "pose_forecasts", self._on_forecasts, DEFAULT)
        self.create_subscription(AgentTrajectories, "trajectories", self._on_paths, DEFAULT)

    def _on_forecasts(self, msg: PoseForecasts) -> None:
        self._forecasts = msg

    def _on_paths(self, msg: AgentTrajectories) -> None:
        if int(msg.num_samples) > 0:
            self._paths = msg

    def _on_poses(self, msg: HumanPoses) -> None:
        if not any(pub.subscription_count for pub in (self._scene, self._markers) if pub is not None):
            self.unwatched += 1
            return
        stamp = ns_from_time(msg.header.stamp)
        hz = self.params.max_hz
        if hz > 0:  # on a schedule of 1/max_hz by the stamps, not 1/max_hz after the last update: poses at 12 Hz
            period = 1e9 / hz  # give 10 updates a second, not every second pose (6)
            due = self._last_ns
            if due is not None and due - period <= stamp < due - 0.1 * period:  # 10 %: jitter
                return
            late = due is None or not 0 <= stamp - due < period  # the first, a gap, or stamps going back
            self._last_ns = round(stamp + period) if late or due is None else round(due + period)
        layers = [ground_layer(self.style)]
        for track, pose in zip(msg.ids, msg.poses, strict=True):
            layers += body_layers(int(track), list(pose.body_names), pose.body_positions, self.style)
        if self._forecasts is not None:
            for track, forecast in zip(self._forecasts.ids, self._forecasts.forecasts, strict=True):
                layers += forecast_layers(int(track), forecast, self.style)
        if self._paths is not None:
            layers += path_layers(self._paths, self.style)
        if self._scene is not None:
            self._scene.publish(scene_update(stamp, msg.header.frame_id, layers, self.style))
        if self._markers is not None:
            self._markers.publish(markers(stamp, msg.header.frame_id, layers, self.style))
        self.updates += 1
