"""What SimPoE training measures on val, and its last steps (physpose.training.simpoe, stages 3-5).

The val summary of a set of rollouts and the score that picks every choice; the value fail-safe's
calibration on val; the ONNX export of the networks and its check against their numpy copies.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from physpose.simpoe.card import NETWORKS
from physpose.simpoe.policy import SimpoePolicy
from physpose.training.simpoe_config import SimpoeArgs
from physpose.training.simpoe_data import Data, train_specs
from physpose.training.simpoe_rollouts import Rollouts
from physpose.training.toolkit import NumpyMlp, export_onnx, linear_layers, onnx_error

__all__ = ["calibrate_fail_safe", "check_exports", "export", "score", "summarize"]


def summarize(results: list[dict[str, Any]]) -> dict[str, float]:
    mp_all = np.concatenate([r["mpjpe"] for r in results if "mpjpe" in r])
    rew = np.concatenate([r["reward"] for r in results if "reward" in r])
    return {
        "mpjpe_mm": float(1000 * mp_all.mean()),
        "reward": float(rew.mean()),
        "failures": float(sum(r["failures"] for r in results)),
        "steps": float(len(mp_all)),
    }


def score(v: dict[str, float]) -> float:
    """Val score: MPJPE, each failure counted as 30 frames of 300 mm more."""
    return v["mpjpe_mm"] + 300.0 * 30 * v["failures"] / max(v["steps"], 1.0)


def calibrate_fail_safe(
    a: SimpoeArgs,
    data: Data,
    ro: Rollouts,
    nets: dict[str, Any],
) -> tuple[float, int, dict[str, Any]]:
    """kappa and the low frames in a row of the value fail-safe, on val (physpose.policies.failsafe.calibrate,
    EgoPose's too): val episodes, half of them with a shove, run until their first failure; a firing within
    1.5 s before the failure detects it, any other is a false alarm; the best of detections - false alarms
    wins; unless it is accepted (more detections than false alarms) the fail-safe stays off (kappa 0)."""
    from physpose.policies.failsafe import calibrate

    episodes = 12 if a.quick else 40
    specs = train_specs(
        a, data, episodes * a.horizon, np.random.default_rng(7), label=False, split="val", push_prob=0.5, values=True
    )
    res = [r for r in ro.run(specs, nets) if "value" in r]
    falls = sum(bool(r["failure"]) for r in res)
    best, rows = calibrate([(list(r["value"]), bool(r["failure"])) for r in res])
    kappa = float(best["kappa"]) if best["accepted"] else 0.0
    print(
        f"fail-safe: {falls} of {len(res)} val episodes failed; best kappa {best['kappa']}, "
        f"{best['consecutive']} frame(s): {best['detected']} detected, {best['false_alarms']} false alarms"
        + ("" if kappa > 0 else " (not better than none: off)"),
        flush=True,
    )
    info = {"episodes": len(res), "failures": falls, "candidates": rows}
    return kappa, int(best["consecutive"]), info


def _inputs(net: nn.Sequential) -> int:
    first = net[0]
    assert isinstance(first, nn.Linear)
    return int(first.in_features)


def export(folder: Path, nets: dict[str, nn.Sequential]) -> dict[str, str]:
    return {
        name: export_onnx(net, (torch.zeros(1, _inputs(net)),), folder / f"{name}.onnx", *NETWORKS[name])
        for name, net in nets.items()
    }


def check_exports(folder: Path, nets: dict[str, nn.Sequential], rng: np.random.Generator) -> dict[str, float]:
    """Largest |ONNX - numpy copy| of each network over 8 random inputs, one at a time (as the estimator runs
    them), through the card's SimpoePolicy (which checks the files' hashes)."""
    policy = SimpoePolicy(folder)
    out = dict.fromkeys(nets, 0.0)
    for name, net in nets.items():
        (inp,), (outp,) = NETWORKS[name]
        for x in rng.normal(size=(8, 1, _inputs(net))):
            out[name] = max(out[name], onnx_error(policy.nets[name], {inp: x}, {outp: NumpyMlp(linear_layers(net))(x)}))
    return out
