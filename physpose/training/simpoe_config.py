"""Arguments of the SimPoE training script, without torch (the CLI lists them before importing it)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from physpose.training.arguments import add_dataclass_arguments, arg, dataclass_from_namespace

__all__ = ["SimpoeArgs", "add_arguments", "from_namespace"]


@dataclass
class SimpoeArgs:
    data: str | None = arg(None, "data folder with motions/ (default $PHYSPOSE_DATA, else ../shared/data)")
    work: str = arg("/tmp/physpose-simpoe", "scratch folder: simulated sequences (reused when present)")
    out: str = arg("models/simpoe", "where the ONNX networks, the card and the curves go")
    seed: int = arg(1, "seed of torch, numpy, the keypoint noise and the episodes")
    threads: int = arg(2, "torch threads for the network updates")
    jobs: int = arg(2, "simulation and rollout processes")
    cameras: int = arg(2, "randomised third-person cameras per training sequence")
    hidden: int = arg(256, "width of the two hidden layers of each network")
    iterations: int = arg(5, "refinement iterations n (thesis: 5)")
    refine_alpha: float = arg(0.5, "each refinement iteration is trained to remove this fraction of the error")
    refine_minutes: float = arg(6.0, "budget of the refinement unit's supervised pretraining (all rounds)")
    refine_stride: int = arg(2, "every this many frames of a view go into the refinement's training set")
    dagger_rounds: int = arg(4, "DAgger rounds of the control generation unit (round 0 rolls out the expert)")
    dagger_steps: int = arg(6000, "control steps collected per DAgger round")
    dagger_epochs: int = arg(12, "passes over the aggregate per DAgger round")
    imitation_minutes: float = arg(25.0, "budget of the imitation stage (all rounds)")
    horizon: int = arg(150, "control steps per training episode (5 s)")
    ppo_minutes: float = arg(20.0, "budget of PPO fine-tuning with the multiplicative reward (0: none)")
    ppo_steps: int = arg(4096, "control steps per PPO iteration")
    ppo_std: float = arg(0.1, "exploration std of the Gaussian policy (normalised action units)")
    ppo_lr: float = arg(5e-5, "policy learning rate of PPO")
    value_lr: float = arg(3e-4, "value function learning rate")
    gamma: float = arg(0.95, "discount")
    gae_lambda: float = arg(0.95, "GAE lambda")
    val_every: int = arg(3, "PPO iterations between val checks")
    quick: bool = arg(False, "a few-step run on two short sequences (tests): tiny budgets, not a model")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(p, SimpoeArgs)


def from_namespace(ns: argparse.Namespace) -> SimpoeArgs:
    return dataclass_from_namespace(SimpoeArgs, ns)
