"""EgoPose's ONNX networks and motion database, loaded from a model folder through its card (no torch)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from physpose.egopose.card import NETWORKS, OPTIONAL_NETWORKS, EgoCard, default_model_dir, read_card
from physpose.egopose.matching import MotionDatabase
from physpose.policies.onnx import OnnxNet

__all__ = ["KINEMATIC_SHARE", "EgoModels", "with_kinematic"]

F32 = NDArray[np.float32]

# The kinematic baseline's weight in the learned forecast at the card's last forecast step (3 s), ramped
# linearly from 0 at the first: the learned ensemble is better early, the two together late. Chosen on val
# (2026-12-25, the tracked pasts of the 9 val runs, kinematic E_pose at 3 s): the ensemble alone 1.074, the
# baseline alone 1.091, 0.25 throughout 1.056, 0.5 throughout 1.053, the ramp to 0.5 1.051 (and below the
# baseline on every seed at every horizon, where the ensemble alone was above it at 3 s on one seed).
KINEMATIC_SHARE = 0.5


def with_kinematic(learned: NDArray[np.floating], kinematic: NDArray[np.floating], horizon_steps: int) -> F32:
    """The learned forecast (steps, state) joined by the kinematic baseline's (same shape): its weight ramps
    from 0 at the first step to KINEMATIC_SHARE at `horizon_steps` and stays there after."""
    if np.shape(learned) != np.shape(kinematic):
        raise ValueError(f"forecasts of the same shape to join: {np.shape(learned)} and {np.shape(kinematic)}")
    steps = len(learned)
    w = KINEMATIC_SHARE * np.minimum(1.0, np.arange(steps) / max(horizon_steps - 1, 1))[:, None]
    return np.asarray((1.0 - w) * learned + w * kinematic, np.float32)


class EgoModels:
    """The eight networks of a card, with typed calls. `threads`: onnxruntime intra-op threads each."""

    def __init__(self, folder: str | Path | None = None, threads: int = 1) -> None:
        self.folder = Path(folder) if folder else default_model_dir()
        self.card: EgoCard = read_card(self.folder)
        names = [*NETWORKS, *(OPTIONAL_NETWORKS if self.card.has_forecaster else ())]
        self.nets = {
            name: OnnxNet(self.folder / self.card.files[name], self.card.sha256.get(name), threads) for name in names
        }
        self.database = MotionDatabase.load(self.card.file_path("database"))  # its hash checked by read_card
        self.hidden = self.card.hidden

    def zero_state(self) -> tuple[F32, F32]:
        z = np.zeros((1, 1, self.hidden), np.float32)
        return z, z.copy()

    def encode(self, flow: F32, h: F32, c: F32) -> tuple[F32, F32, F32, F32]:
        """One flow grid (gh, gw, 2) in pixels -> psi (hidden,), phi (hidden,), and the new LSTM state."""
        o = self.nets["encoder"].run(flow=flow[None], h=h, c=c)
        return o["psi"][0], o["phi"][0], o["h_out"], o["c_out"]

    def regress(self, phi: F32) -> F32:
        out: F32 = self.nets["regressor"].run(phi=phi[None])["state"][0]
        return out

    def policy(self, state: NDArray[np.floating], phi: F32) -> F32:
        """The correction of the controller's action (physpose.policies.action layout) at this state."""
        out: F32 = self.nets["policy"].run(state=np.asarray(state)[None], phi=phi[None])["action"][0]
        return out

    def value(self, state: NDArray[np.floating], phi: F32) -> float:
        return float(self.nets["value"].run(state=np.asarray(state)[None], phi=phi[None])["value"][0, 0])

    @property
    def has_forecaster(self) -> bool:
        return self.card.has_forecaster

    def kinematic_forecast(self, past_states: NDArray[np.floating], steps: int) -> F32:
        """The kinematic baseline's future state features (steps, state) after past ones (P, state)."""
        return self._rollout("kinematic", past_states, steps)

    def learned_forecast(self, past_states: NDArray[np.floating], steps: int) -> F32:
        """The learned forecaster: future state features (steps, state) after the estimator's own past ones
        (P, state), its ensemble joined by the kinematic baseline as the horizon grows (`with_kinematic`);
        ValueError when the card has none."""
        if not self.has_forecaster:
            raise ValueError(f"the EgoPose model in {self.folder} has no forecaster (physpose train ego-forecaster)")
        learned = self._rollout("forecaster", past_states, steps)
        return with_kinematic(learned, self.kinematic_forecast(past_states, steps), self.card.forecast_steps)

    def _rollout(self, prefix: str, past_states: NDArray[np.floating], steps: int) -> F32:
        """The mean over the graph's members (M rows of h: 1 for the kinematic baseline, an ensemble's size for
        the forecaster) of their rollouts from the last past state."""
        h = self.nets[f"{prefix}_encoder"].run(states=np.asarray(past_states, np.float32)[None])["h"]
        z = np.repeat(np.asarray(past_states[-1:], np.float32), h.shape[1], axis=0)
        out = np.empty((steps, z.shape[1]), np.float32)
        step = self.nets[f"{prefix}_step"]
        for t in range(steps):
            o = step.run(state=z, h=h)
            z, h = o["next_state"], o["h_out"]
            out[t] = z.mean(axis=0)
        return out
