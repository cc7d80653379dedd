"""Arguments of the EgoPose training script, without torch (the CLI lists them before importing it)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from physpose.training.arguments import add_dataclass_arguments, arg, dataclass_from_namespace

__all__ = ["EgoArgs", "add_arguments", "from_namespace"]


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
    val_episodes: int = _arg(12, "val episodes of 300 frames for model selection")
    quick: bool = _arg(False, "a few-iteration run on a couple of sequences (tests): tiny budgets, not a model")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(p, EgoArgs)


def from_namespace(ns: argparse.Namespace) -> EgoArgs:
    return dataclass_from_namespace(EgoArgs, ns)
