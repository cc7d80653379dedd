"""Third-person body estimation (thesis ch. 5, SimPoE's physics half): per tracked person, the kinematic
fit to 2D keypoints (KinPose) followed by a simulated humanoid driven by the inverse-dynamics expert."""

from physpose.simpoe.estimator import BodyEstimate, BodyEstimator, BodySettings
from physpose.simpoe.kinfit import KinematicFit, KinematicFitError, KinFitResult, KinFitSettings

__all__ = [
    "BodyEstimate",
    "BodyEstimator",
    "BodySettings",
    "KinFitResult",
    "KinFitSettings",
    "KinematicFit",
    "KinematicFitError",
]
