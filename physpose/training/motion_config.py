"""Arguments of the motion forecasting training script (CVAE, DLow, DSF), without torch (the CLI lists them
before importing it)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from physpose.training.arguments import add_dataclass_arguments, arg, dataclass_from_namespace

__all__ = ["MotionArgs", "add_arguments", "from_namespace"]


@dataclass
class MotionArgs:
    data: str | None = arg(None, "data folder with motions/ (default $PHYSPOSE_DATA, else ../shared/data)")
    motions: str = arg("", "extra training clip files (DeepMimic .txt/.json, AMP .npz), comma separated")
    out: str = arg("models/motion", "where the ONNX networks, the card (motion.json) and the curves go")
    work: str = arg("/tmp/physpose-motion", "scratch folder: the PyTorch checkpoint")
    seed: int = arg(1, "seed of torch and numpy")
    threads: int = arg(2, "torch threads")
    speeds: str = arg("0.8,1.0,1.2", "playback speeds of the training clips (augmentation), comma separated")
    val_stride: int = arg(10, "frames between val windows")
    nz: int = arg(32, "latent dimensions (the thesis: 128 on Human3.6M)")
    hidden: int = arg(128, "GRU sizes of the encoders and the decoder")
    batch: int = arg(64, "windows per batch (the thesis's)")
    k: int = arg(10, "DLow: samples per eps (K)")
    cvae_minutes: float = arg(24.0, "budget of the CVAE")
    cvae_init: str = arg(
        "",
        "a trained CVAE to start from (the motion-SEED.pt a run leaves in --work): its "
        "stage is skipped when --cvae-minutes is 0 (DLow and DSF variants on one CVAE)",
    )
    cvae_lr: float = arg(1e-3, "CVAE learning rate (the thesis's)")
    beta: float = arg(0.1, "CVAE: weight of the KL term against the summed squared error (beta = 1 / alpha)")
    patience: int = arg(12, "stop a stage after this many val checks without improvement")
    check_every: int = arg(100, "training steps between val checks")
    dlow_minutes: float = arg(14.0, "budget of DLow")
    dlow_lr: float = arg(1e-4, "DLow learning rate (the thesis's)")
    dlow_batch: int = arg(32, "DLow and DSF: windows per batch (each decodes K or N samples)")
    dlow_beta: float = arg(1.0, "DLow: weight of the KL of each mapping to the prior (Human3.6M: 1)")
    lambda_d: float = arg(25.0, "DLow: weight of the diversity energy E_d (Human3.6M: 25)")
    lambda_r: float = arg(2.0, "DLow and DSF: weight of the reconstruction energy E_r (Human3.6M: 2)")
    lambda_s: float = arg(
        0.0,
        "controllable DLow (§9.4.2, Eq. 9.18): weight of E_s, the legs' squared distance "
        "between samples (E_d then counts the upper body only); 0: plain DLow",
    )
    sigma_d: float = arg(50.0, "DLow: RBF scale of E_d in m^2 (Human3.6M: 100 over 100 frames of 16 joints)")
    dsf_minutes: float = arg(12.0, "budget of DSF")
    dsf_lr: float = arg(1e-4, "DSF learning rate")
    dsf_batch: int = arg(0, "DSF: windows per batch (each decodes N samples; 0: --dlow-batch's)")
    dsf_init: str = arg(
        "prior",
        "DSF's first codes: 'prior' (N draws of the prior, so training starts from random CVAE sampling) or "
        "'small' (PyTorch's default init, codes near 0: the first and second model sets)",
    )
    dsf_lambda_r: float = arg(-1.0, "DSF: weight of its E_r (negative: --lambda-r's)")
    dsf_n: int = arg(20, "DSF: latent codes per past (the ground set N); greedy MAP picks K of them")
    dsf_scale: float = arg(
        0.0,
        "DSF: similarity scale k of Eq. 8.8 in 1/m^2 (0: 1 / the mean squared distance "
        "between random CVAE samples on the training windows)",
    )
    dsf_omega: float = arg(1.0, "DSF: base quality omega during training (Eq. 8.9)")
    dsf_rho: float = arg(0.9, "DSF: fraction of prior draws inside the quality radius R (Eq. 8.9)")
    mm_threshold: float = arg(0.5, "val MMADE/MMFDE: pasts within this L2 distance (last past pose, m) group")
    quick: bool = arg(False, "a few-second run of every stage on a few clips (tests): tiny budgets, not a model")


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_dataclass_arguments(p, MotionArgs)


def from_namespace(ns: argparse.Namespace) -> MotionArgs:
    return dataclass_from_namespace(MotionArgs, ns)
