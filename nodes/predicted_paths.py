"""Forecast people for robot stacks: AgentTrajectories (trajectories node) as Autoware's
autoware_perception_msgs/PredictedObjects and as Nav2's people_msgs/People.

One PredictedObjects and one People per new forecast (a new forecast_stamp; the trajectories node
republishes its latest forecast at 30 Hz, and those copies are skipped). Conversions:
physpose.interfaces.prediction.
"""

from __future__ import annotations

from dataclasses import dataclass

from physpose.interfaces import ns_from_time
from physpose.interfaces.messages import AgentTrajectories, People, PredictedObjects
from physpose.interfaces.prediction import people, predicted_objects
from physpose.node import Node, NodeOptions, param
from physpose.qos import DEFAULT

__all__ = ["PredictedPaths", "PredictedPathsParams"]


@dataclass
class PredictedPathsParams:
    autoware: bool = param(True, "publish autoware_perception_msgs/PredictedObjects on `objects`")
    people: bool = param(True, "publish people_msgs/People on `people`")


class PredictedPaths(Node):
    Params = PredictedPathsParams
    params: PredictedPathsParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("predicted_paths", options)
        p = self.params
        self._objects = self.create_publisher(PredictedObjects, "objects", DEFAULT) if p.autoware else None
        self._people = self.create_publisher(People, "people", DEFAULT) if p.people else None
        self._last: int | None = None
        self.forecasts = 0
        self.create_subscription(AgentTrajectories, "trajectories", self._on_forecast, DEFAULT)

    def _on_forecast(self, msg: AgentTrajectories) -> None:
        stamp = ns_from_time(msg.forecast_stamp)
        if stamp == self._last or int(msg.num_samples) == 0:
            return  # a republished copy, or tracks without a forecast
        self._last = stamp
        self.forecasts += 1
        if self._objects is not None:
            self._objects.publish(predicted_objects(msg))
        if self._people is not None:
            self._people.publish(people(msg))
