"""Multi-agent trajectory forecasting: ETH/UCY data and protocol, metrics, baselines, ONNX forecaster."""

from physpose.trajectories.errors import TrajectoryDataNotFound, TrajectoryError

__all__ = ["TrajectoryDataNotFound", "TrajectoryError"]
