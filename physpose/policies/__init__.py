"""What every physics-based policy shares at run time (onnxruntime, never torch): the action space that
turns a network's output into a bounded humanoid Action, the value-function fail-safe, ONNX sessions, and
the running normaliser. (The kinematic fit to 2D keypoints, SimPoE's KinPose, is physpose.simpoe.kinfit.)
"""

from physpose.policies.action import ActionSpace
from physpose.policies.failsafe import FAIL_SAFE_MODES, FailSafe
from physpose.policies.onnx import OnnxNet, PolicyError

__all__ = [
    "FAIL_SAFE_MODES",
    "ActionSpace",
    "FailSafe",
    "OnnxNet",
    "PolicyError",
]
