"""Arguments of the crossroad script (cVAE, MCL, DSF on §8.5.1's synthetic data), without torch."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from physpose.training.arguments import add_dataclass_arguments, arg, dataclass_from_namespace

__all__ = ["CrossroadArgs", "add_arguments", "from_namespace", "parser"]


@dataclass
class CrossroadArgs:
    settings: str = arg("balanced,imbalanced", "data settings (route probabilities 1/3 each, or 0.8/0.1/0.1)")
    seeds: str = arg("1,2,3", "seeds of the data, the networks and the prior draws, comma separated")
    n: int = arg(10, "samples per example (the sampling budget N of Table 8.1)")
    nz: int = arg(2, "latent dimensions")
    hidden: int = arg(128, "MLP width")
    batch: int = arg(128, "examples per step")
    lr: float = arg(1e-3, "Adam learning rate")
    beta: float = arg(1.0, "cVAE: weight of the KL term")
    cvae_steps: int = arg(3000, "cVAE training steps")
    sampler_steps: int = arg(1500, "MCL and DSF training steps each")
    val_every: int = arg(100, "steps between val checks (the best val state is kept)")
    val_n: int = arg(500, "val examples (drawn apart from the training and test sets)")
    lambda_r: float = arg(0.0, "DSF: weight of the best-sample reconstruction term (0: the thesis's diversity loss)")
    dsf_scale: float = arg(0.0, "DSF: similarity scale k (0: 1 / the mean squared distance of prior samples)")
    mm_eps: float = arg(0.25, "multi-modal ground truth: futures of the examples whose past lies within this")
    eval_split: str = arg("test", "where the final table is measured: test (once, at the end) or val (the search)")
    threads: int = arg(1, "torch threads")
    json: str = arg("", "write every number here")
    png: str = arg("", "write a picture of one test example's samples per method here")

    @property
    def setting_list(self) -> list[str]:
        out = [s.strip() for s in self.settings.split(",") if s.strip()]
        bad = [s for s in out if s not in ("balanced", "imbalanced")]
        if bad or not out:
            raise ValueError(f"--settings: balanced and/or imbalanced, got {self.settings!r}")
        return out

    @property
    def seed_list(self) -> list[int]:
        return [int(s) for s in self.seeds.split(",") if s.strip()]


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(p, CrossroadArgs)


def from_namespace(ns: argparse.Namespace) -> CrossroadArgs:
    return dataclass_from_namespace(CrossroadArgs, ns)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description="cVAE, MCL and DSF on the synthetic crossroad (thesis §8.5.1)")
    add_arguments(p)
    return p
