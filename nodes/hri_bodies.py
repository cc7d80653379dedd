"""REP-155 (ROS4HRI) bodies for ROS 2 consumers: what physpose estimates, under the names and types that
HRI tools, robot_state_publisher and RViz read.

In: `body_poses` (physpose_msgs/HumanPoses of body_pose: the simulated humanoids) and `keypoints`
(physpose_msgs/Keypoints2D with track ids, the same ids). Out, for each body id `b<track id>`:
- /humans/bodies/tracked: hri_msgs/IdsList of the bodies in each HumanPoses;
- /humans/bodies/<id>/skeleton2d: hri_msgs/Skeleton2D (OpenPose's 18 points, normalised, confidences);
- /humans/bodies/<id>/joint_states: sensor_msgs/JointState of the humanoid's 28 hinges (angles and rates);
- /humans/bodies/<id>/urdf: the humanoid's URDF (std_msgs/String, transient local, once per id), whose
  joints carry the JointState's names, so robot_state_publisher gives every link's frame;
- /tf: tf2_msgs/TFMessage with the root transform <ground frame> -> body_<id> of every body.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from physpose.humanoid.model import Humanoid
from physpose.humanoid.urdf import urdf
from physpose.interfaces import ns_from_time
from physpose.interfaces.hri import body_id, body_topic, ids_list, joint_state, root_transform, skeleton2d
from physpose.interfaces.messages import HumanPoses, IdsList, JointState, Keypoints2D, Skeleton2D, String, TFMessage
from physpose.node import Node, NodeOptions, param
from physpose.qos import DEFAULT, TRANSIENT_LOCAL, QoS

__all__ = ["HriBodies", "HriBodiesParams"]

TRACKED_TOPIC = "/humans/bodies/tracked"
TF_TOPIC = "/tf"
TF_QOS = QoS(depth=100)


@dataclass
class HriBodiesParams:
    skeletons: bool = param(True, "publish /humans/bodies/<id>/skeleton2d from `keypoints`")
    urdf: bool = param(True, "publish each body's URDF on /humans/bodies/<id>/urdf (transient local)")
    tf: bool = param(True, "publish the root transforms on /tf")


class HriBodies(Node):
    Params = HriBodiesParams
    params: HriBodiesParams

    def __init__(self, options: NodeOptions | None = None) -> None:
        super().__init__("hri_bodies", options)
        p = self.params
        self._model = Humanoid().model
        self._tracked = self.create_publisher(IdsList, TRACKED_TOPIC, DEFAULT)
        self._tf = self.create_publisher(TFMessage, TF_TOPIC, TF_QOS) if p.tf else None
        self._per_id: dict[tuple[int, str], Any] = {}
        self._string = String
        self._tf_cls = TFMessage
        self.create_subscription(HumanPoses, "body_poses", self._on_poses, DEFAULT)
        if p.skeletons:
            self.create_subscription(Keypoints2D, "keypoints", self._on_keypoints, DEFAULT)
        self.bodies_seen: set[int] = set()

    def _publisher(self, track: int, leaf: str, msg_type: type, qos: QoS = DEFAULT) -> Any:
        key = (track, leaf)
        pub = self._per_id.get(key)
        if pub is None:
            pub = self._per_id[key] = self.create_publisher(msg_type, body_topic(track, leaf), qos)
        return pub

    def _on_poses(self, msg: HumanPoses) -> None:
        ids = [int(i) for i in msg.ids]
        stamp = ns_from_time(msg.header.stamp)
        self._tracked.publish(ids_list(stamp, msg.header.frame_id, ids))
        transforms = []
        for track, pose in zip(ids, msg.poses, strict=True):
            if track not in self.bodies_seen:
                self.bodies_seen.add(track)
                if self.params.urdf:
                    text = urdf(self._model, body_id(track))
                    pub = self._publisher(track, "urdf", String, TRANSIENT_LOCAL)
                    pub.publish(self._string(data=text))
            self._publisher(track, "joint_states", JointState).publish(joint_state(pose, track))
            transforms.append(root_transform(pose, track))
        if self._tf is not None and transforms:
            self._tf.publish(self._tf_cls(transforms=transforms))

    def _on_keypoints(self, msg: Keypoints2D) -> None:
        names = list(msg.keypoint_names)
        people = int(msg.num_people)
        if people == 0 or not names:
            return
        kps = np.asarray(msg.keypoints, dtype=np.float32).reshape(people, len(names), 3)
        stamp = ns_from_time(msg.header.stamp)
        for i, track in enumerate(np.asarray(msg.track_ids, dtype=np.int64)[:people]):
            if track < 0:
                continue  # not (yet) a track: REP-155 ids are stable ones
            out = skeleton2d(stamp, msg.header.frame_id, names, kps[i], int(msg.image_width), int(msg.image_height))
            self._publisher(int(track), "skeleton2d", Skeleton2D).publish(out)
