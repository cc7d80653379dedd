"""Model selection of EgoPose training on val (physpose.training.egopose, stages 2 and 3).

The controller with the mean correction from ground-truth states on val, the score that picks the
matching weights and the PPO iteration kept, and the choice of the matching weights.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.egopose.matching import MatchSettings
from physpose.training.ego_config import EgoArgs
from physpose.training.ego_data import Data, episode_specs
from physpose.training.ego_nets import PolicyNet, numpy_policy
from physpose.training.ego_rollouts import Pools

__all__ = ["choose_matching", "score", "validate"]

Array = NDArray[np.float64]


def stack(results: list[dict[str, Any]], key: str) -> Array:
    return np.concatenate([r[key] for r in results if key in r])


def validate(workers: Pools, policy: PolicyNet, data: Data, a: EgoArgs, **nets: Any) -> dict[str, float]:
    """The controller with the mean correction from ground-truth states on val (10 s episodes): pose error
    per frame, falls, reward per step. The same episodes every time (seeded)."""
    horizon = 300 if not a.quick else 90
    specs = episode_specs("eval", data.val, a.val_episodes * horizon, horizon, np.random.default_rng(123), a.look_ahead)
    res = workers.run(specs, {"policy": numpy_policy(policy), **nets})
    falls = float(sum(r["failure"] is not None for r in res))
    return {
        "pose_error": float(stack(res, "pose_error").mean()),
        "episodes": float(len(res)),
        "falls": falls,
        "reward": float(stack(res, "reward").mean()),
    }


def score(v: dict[str, float]) -> float:
    """Model selection on val: pose error, with a fall counted as 0.5 of it per episode that fell."""
    return v["pose_error"] + 0.5 * v["falls"] / max(v["episodes"], 1.0)


def choose_matching(a: EgoArgs, data: Data, workers: Pools, policy: PolicyNet) -> tuple[MatchSettings, dict[str, Any]]:
    """Matching weights chosen on val (the controller alone: the correction is still zero)."""
    grid = [
        MatchSettings(1.0, 1.0),
        MatchSettings(0.5, 1.0),
        MatchSettings(0.25, 1.0, search_every=3),
        MatchSettings(0.1, 1.0, search_every=2),
        MatchSettings(0.0, 1.0, search_every=3),
    ]
    if a.quick:
        grid = grid[:2]
    rows: list[dict[str, Any]] = []
    scores: list[float] = []
    for m in grid:
        v = validate(workers, policy, data, a, match=m)
        scores.append(score(v))
        rows.append({"match": dataclasses.asdict(m), "val": v, "score": scores[-1]})
        print(
            f"matching: state {m.state_weight}, video {m.video_weight}, every {m.search_every}: val pose error "
            f"{v['pose_error']:.4f}, falls {v['falls']:.0f}/{v['episodes']:.0f}",
            flush=True,
        )
    best = int(np.argmin(scores))
    return grid[best], {"candidates": rows, "chosen": dataclasses.asdict(grid[best])}
