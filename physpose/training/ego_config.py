"""Arguments of the EgoPose training script, without torch (the CLI lists them before importing it)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from physpose.training.arguments import add_dataclass_arguments, arg, dataclass_from_namespace

__all__ = [
    "EgoArgs",
    "ForecasterArgs",
    "add_arguments",
    "add_forecaster_arguments",
    "forecaster_from_namespace",
    "from_namespace",
]


_arg = arg


@dataclass
class EgoArgs:
    data: str | None = _arg(None, "data folder with motions/ (default $PHYSPOSE_DATA, else ../shared/data)")
    work: str = _arg("/tmp/physpose-ego", "scratch folder: rendered sequences (reused when present), psi/phi")
    out: str = _arg("models/egopose", "where the ONNX networks, the card and the curves go")
    seed: int = _arg(1, "seed of torch, numpy and the episodes")
    threads: int = _arg(2, "torch threads for the network updates")
    jobs: int = _arg(2, "rollout and rendering processes")
    look_ahead: int = _arg(0, "frames of flow after a step that its action sees (0: causal, no latency)")
    encoder_minutes: float = _arg(8.0, "budget of the encoder + regressor stage")
    window: int = _arg(90, "frames per training window of the encoder (the first 10 are burn-in)")
    patience: int = _arg(10, "encoder: stop after this many val checks (50 steps apart) without improvement")
    dagger_iterations: int = _arg(6, "DAgger iterations (beta 1, 0.5, 0.25, 0.1, then 0)")
    dagger_steps: int = _arg(16000, "environment steps collected per DAgger iteration")
    dagger_epochs: int = _arg(8, "passes over the aggregate per DAgger iteration")
    horizon: int = _arg(150, "steps per training episode (5 s)")
    ppo_minutes: float = _arg(8.0, "budget of PPO fine-tuning (0: none)")
    ppo_steps: int = _arg(12000, "environment steps per PPO iteration")
    ppo_lr: float = _arg(5e-5, "policy learning rate of PPO (the thesis's)")
    value_lr: float = _arg(3e-4, "value function learning rate (the thesis's)")
    gamma: float = _arg(0.95, "discount (thesis §7.4.4)")
    gae_lambda: float = _arg(0.95, "GAE lambda")
    value_minutes: float = _arg(4.0, "budget of the final value fit (pushed rollouts of the kept policy)")
    forecast_minutes: float = _arg(12.0, "budget of the forecasting policy's DAgger")
    kinematic_minutes: float = _arg(3.0, "budget of the kinematic baseline")
    forecaster_minutes: float = _arg(20.0, "budget of the tracked mode's learned forecaster (all its members)")
    val_episodes: int = _arg(12, "val episodes of 300 frames for model selection")
    quick: bool = _arg(False, "a few-iteration run on a couple of sequences (tests): tiny budgets, not a model")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(p, EgoArgs)


def from_namespace(ns: argparse.Namespace) -> EgoArgs:
    return dataclass_from_namespace(EgoArgs, ns)


@dataclass
class ForecasterArgs:
    """The tracked mode's learned forecaster (physpose.training.ego_forecaster), on an existing model folder."""

    models: str = _arg(
        "models/egopose", "the EgoPose model folder: its estimator makes the pasts; the forecaster goes in"
    )
    data: str | None = _arg(None, "data folder with motions/ (default $PHYSPOSE_DATA, else ../shared/data)")
    work: str = _arg("/tmp/physpose-ego", "scratch folder: rendered sequences (reused when present)")
    seed: int = _arg(1, "seed of the first member (the others: seed + 1, ...)")
    threads: int = _arg(1, "torch threads")
    jobs: int = _arg(2, "rendering processes")
    minutes: float = _arg(20.0, "budget of all the members together")
    members: int = _arg(4, "GRUs in the ensemble")
    kinds: str = _arg(
        "tracked,truth", "pasts of the members, in turn (comma-separated): tracked estimates or noisy truth"
    )
    truth_noise: float = _arg(0.3, "Gaussian noise on a truth member's past, in state standard deviations")
    hidden: int = _arg(128, "GRU size")
    lr: float = _arg(1e-3, "Adam learning rate (a tenth for the last fifth of each member's budget)")
    batch: int = _arg(32, "windows per step")
    val_every: int = _arg(10, "val: a forecast every this many frames")
    context_frames: int = _arg(30, "past frames read (set from the card)")
    steps: int = _arg(90, "frames forecast (set from the card)")


def add_forecaster_arguments(p: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(p, ForecasterArgs)


def forecaster_from_namespace(ns: argparse.Namespace) -> ForecasterArgs:
    a = dataclass_from_namespace(ForecasterArgs, ns)
    check_forecaster_args(a)
    return a


FORECASTER_KINDS = ("tracked", "truth")


def check_forecaster_args(a: ForecasterArgs) -> None:
    """ValueError for arguments a run cannot use (before any work)."""
    bad = [k for k in a.kinds.split(",") if k not in FORECASTER_KINDS]
    if bad or not a.kinds:
        raise ValueError(f"--kinds: {a.kinds!r} is not a comma-separated list of {', '.join(FORECASTER_KINDS)}")
    if a.members < 1 or a.minutes <= 0 or a.hidden < 1 or a.batch < 1 or a.val_every < 1:
        raise ValueError("--members, --minutes, --hidden, --batch and --val-every must be positive")
    if a.truth_noise < 0 or a.lr <= 0:
        raise ValueError("--truth-noise must be >= 0 and --lr > 0")
