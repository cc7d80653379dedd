"""The humanoid's bodies by name, in the order HumanPose.body_names, PoseForecast and the serial bridge's
POSE_FORECAST frames use: the 15 bodies of the clips' skeleton (the AMP files' node_names), which the
project's MJCF (models/humanoid) defines in this order. The one list; the humanoid, the keypoint-to-body
mapping and the serial protocol read it from here.
"""

from __future__ import annotations

__all__ = ["HUMANOID_BODIES"]

HUMANOID_BODIES: tuple[str, ...] = (
    "pelvis",
    "torso",
    "head",
    "right_upper_arm",
    "right_lower_arm",
    "right_hand",
    "left_upper_arm",
    "left_lower_arm",
    "left_hand",
    "right_thigh",
    "right_shin",
    "right_foot",
    "left_thigh",
    "left_shin",
    "left_foot",
)
