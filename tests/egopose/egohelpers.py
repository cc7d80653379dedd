"""Helpers of the EgoPose tests."""

from __future__ import annotations

import numpy as np

from physpose.egopose.sequences import EgoSequence


def flows(seq: EgoSequence) -> list[tuple[np.ndarray, int]]:
    """(flow grid, stamp) of every frame with a flow, as the node receives them."""
    return [(seq.flow[k], round(k * 1e9 / 30)) for k in range(seq.num_frames) if seq.flow_valid[k]]
