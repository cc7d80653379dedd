"""Arguments of the tracking-policy trainer, without torch (the CLI lists them before importing it)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from physpose.training.arguments import add_dataclass_arguments, arg, dataclass_from_namespace

__all__ = ["TrackerArgs", "add_arguments", "from_namespace"]


@dataclass
class TrackerArgs:
    data: str | None = arg(None, "data folder with motions/ (default $PHYSPOSE_DATA, else ../shared/data)")
    out: str = arg("models/tracker", "where the ONNX policy, its card and the curves go")
    clip_types: str = arg(
        "walk,turn_left,turn_right,stealthy_walk", "motion types of the clips trained and validated on"
    )
    seed: int = arg(1, "seed of torch, numpy and the episodes")
    threads: int = arg(2, "rollout threads (mujoco.rollout) and torch threads")
    envs: int = arg(64, "humanoids stepped together")
    rollout_steps: int = arg(64, "control steps per humanoid per PPO iteration (envs x this = the batch)")
    horizon: int = arg(300, "control steps of an episode before it is cut (10 s)")
    hidden: int = arg(256, "width of the two hidden layers of the policy and the value network")
    base: str = arg("reference", "what the action corrects: 'reference' (PD toward the next frame) or 'expert'")
    expert_cost: float = arg(30.0, "base expert: its residual cost (priced out: it tracks but cannot balance)")
    yaw_omega: float = arg(2.0, "base expert: its gain on the root's heading, rad/s (2: a turning body lags)")
    xy_omega: float = arg(1.0, "base expert: its gain on the root's horizontal place, rad/s")
    bound_bw: float = arg(0.05, "base expert: bound of its residual force, body weights")
    bound_nm: float = arg(10.0, "base expert: bound of its residual torque, N m")
    expert_workers: int = arg(
        0,
        "base expert: processes that plan it (0: the trainer's own process); run the trainer with OMP_NUM_THREADS=1, "
        "or numpy's BLAS threads in it take the cores from the workers",
    )
    ref_noise_m: float = arg(0.0, "noise on the reference's root position the policy sees, m (per episode 0..this)")
    ref_noise_rad: float = arg(0.0, "noise on its root orientation and joint angles, rad (per episode 0..this)")
    ref_noise_rho: float = arg(0.7, "step-to-step correlation of that noise (AR(1))")
    ref_noise_velocity: bool = arg(
        False, "the reference velocity seen as the body estimator makes it: plus the noise's smoothed difference"
    )
    simulated: bool = arg(
        False,
        "also train and validate on each clip as the data generator's ground truth moves (the expert at the "
        "default 0.4 BW bound, physpose.sim.generate's physics pass): references held up by a residual, as the "
        "body estimator's sequences and its fits are",
    )
    mirror: bool = arg(
        False,
        "also train and validate on each clip's left-right mirror image (physpose.humanoid.retarget.mirror) where "
        "the library has none: the right turns its left turns make (the library has no right turn to train on)",
    )
    root_weight: float = arg(
        0.0,
        "reward per step for the root staying on the reference's horizontally (times exp(-50 d^2), d in m): the "
        "imitation reward is blind to where the body is",
    )
    action_scale: float = arg(0.25, "rad of servo-target offset per unit of action")
    std: float = arg(0.3, "exploration std of the Gaussian policy (action units)")
    lr: float = arg(3e-4, "policy learning rate")
    value_lr: float = arg(1e-3, "value function learning rate")
    gamma: float = arg(0.97, "discount")
    gae_lambda: float = arg(0.95, "GAE lambda")
    epochs: int = arg(4, "PPO passes over each batch")
    minibatch: int = arg(512, "PPO minibatch")
    alive: float = arg(0.3, "reward per control step the humanoid is up (on top of EgoPose's imitation reward)")
    init_noise: float = arg(0.02, "rad of noise on the joint angles of each start state")
    norm_steps: int = arg(200_000, "control steps after which the observation normaliser is frozen")
    minutes: float = arg(60.0, "wall-clock budget of the whole run (over all sittings)")
    val_every: int = arg(20, "PPO iterations between val checks")
    val_seconds: float = arg(10.0, "seconds of each val clip, from its first frame")
    checkpoint: str = arg("", "checkpoint file (default: <out>/tracker.ckpt)")
    checkpoint_minutes: float = arg(5.0, "minutes between checkpoints")
    resume: bool = arg(False, "go on from the checkpoint")
    sitting_minutes: float = arg(0.0, "stop this sitting after this many minutes, state saved (0: no limit)")
    stop_after_steps: int = arg(0, "stop this sitting after this many PPO iterations, state saved (0: no limit)")
    init_from: str = arg(
        "",
        "a new run that starts from another run's checkpoint (its policy, value and observation statistics; "
        "fresh optimisers): a curriculum stage, e.g. the clean tracker then trained on noisy references",
    )
    export: bool = arg(
        False, "with --resume: write the checkpoint's kept policy (tracker.onnx, its card, the curves) and stop"
    )
    quick: bool = arg(False, "a few iterations on 8 humanoids (tests): tiny budgets, not a model")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(p, TrackerArgs)


def from_namespace(ns: argparse.Namespace) -> TrackerArgs:
    return dataclass_from_namespace(TrackerArgs, ns)
