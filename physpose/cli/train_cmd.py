"""`physpose train WHAT`: the five trainers, each on the CPU on wall-clock budgets (needs torch, the [train] extra).

- `trajectories`: AgentFormer (CVAE and trajectory sampler) on one ETH/UCY fold;
- `ego`: EgoPose (flow encoder, state regressor, policy by DAgger then PPO, value, forecasting policy);
- `ego-forecaster`: the tracked mode's learned forecaster, alone, on an existing EgoPose model folder;
- `simpoe`: SimPoE (refinement unit, control generation unit by DAgger then PPO, value);
- `motion`: the body-motion forecasting CVAE with its DLow and DSF samplers;
- `crossroad`: cVAE, MCL and DSF on the synthetic crossroad (prints the test table);
- `tracker`: a tracking policy that keeps the simulated humanoid up with its own joints (PPO, no residual).
"""

from __future__ import annotations

import argparse
from typing import Any

from physpose.cli import CliError


def add_parser(subparsers: Any) -> None:
    from physpose.training.agentformer_config import add_arguments

    p = subparsers.add_parser("train", help="train models (needs torch: pip install torch==2.13.0 -e .[train])")
    sub = p.add_subparsers(dest="what", metavar="WHAT")
    t = sub.add_parser(
        "trajectories",
        help="AgentFormer CVAE + trajectory sampler on one fold",
        description="Train AgentFormer on one ETH/UCY fold on the CPU; writes models/agentformer/<fold>.onnx, "
        "its card (.json) and loss curves (_loss.png). Stages stop on their wall-clock budgets.",
    )
    add_arguments(t)
    t.set_defaults(func=_run)
    e = sub.add_parser(
        "ego",
        help="EgoPose: flow encoder, state regressor, policy (DAgger, PPO), value, forecasting policy",
        description="Train EgoPose on the CPU: renders the egocentric training sequences (reused from --work), "
        "trains each stage on its wall-clock budget, exports the ONNX networks and their card to --out.",
    )
    from physpose.training.ego_config import add_arguments as add_ego_arguments

    add_ego_arguments(e)
    e.set_defaults(func=_run_ego)
    ef = sub.add_parser(
        "ego-forecaster",
        help="EgoPose's tracked mode: the learned forecaster (an ensemble of GRUs) on an existing model folder",
        description="Stream the rendered training sequences (reused from --work) through the folder's tracked "
        "estimator, train GRU forecasters on those pasts and on noisy ground truth, score the ensemble on val "
        "against the constant pose and the kinematic baseline, and add its ONNX graphs to the folder's card.",
    )
    from physpose.training.ego_config import add_forecaster_arguments

    add_forecaster_arguments(ef)
    ef.set_defaults(func=_run_ego_forecaster)
    sp = sub.add_parser(
        "simpoe",
        help="SimPoE: refinement unit (supervised), control generation unit (DAgger, then PPO), value",
        description="Train SimPoE on the CPU: simulates the third-person training sequences (reused from "
        "--work), fits KinPose to their noisy keypoints, trains each stage on its wall-clock budget, exports "
        "the ONNX networks and their card to --out.",
    )
    from physpose.training.simpoe_config import add_arguments as add_simpoe_arguments

    add_simpoe_arguments(sp)
    sp.set_defaults(func=_run_simpoe)
    mo = sub.add_parser(
        "motion",
        help="diverse body-motion forecasts: CVAE, DLow and DSF samplers (thesis ch. 8 and 9)",
        description="Train the motion forecasting CVAE and its DLow and DSF samplers on the CPU from the motion "
        "library's training clips; trains each stage on its wall-clock budget, exports the ONNX networks, "
        "their card (motion.json) and loss curves to --out.",
    )
    from physpose.training.motion_config import add_arguments as add_motion_arguments

    add_motion_arguments(mo)
    mo.set_defaults(func=_run_motion)
    cr = sub.add_parser(
        "crossroad",
        help="the synthetic crossroad of thesis §8.5.1: cVAE, MCL and DSF, Table 8.1's shape",
        description="Train and test cVAE, MCL and DSF on the synthetic crossroad (balanced and imbalanced, a few "
        "minutes on the CPU); prints the test table (ADE, FDE, ASD, FSD at N samples, mean ± std over seeds).",
    )
    from physpose.training.crossroad_config import add_arguments as add_crossroad_arguments

    add_crossroad_arguments(cr)
    cr.set_defaults(func=_run_crossroad)
    tk = sub.add_parser(
        "tracker",
        help="a tracking policy for the simulated humanoid: PPO on batches of humanoids, no residual force",
        description="Train a DeepMimic/PHC-style tracking policy on the CPU: batches of humanoids "
        "(mujoco.rollout) follow the motion library's clips from random frames; PPO on the imitation reward; "
        "val picks the iteration with the fewest falls. Stops and resumes (--sitting-minutes, --resume); at the "
        "end of --minutes writes tracker.onnx, training.json and curves.png to --out.",
    )
    from physpose.training.tracker_config import add_arguments as add_tracker_arguments

    add_tracker_arguments(tk)
    tk.set_defaults(func=_run_tracker)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _run_script(script: str, config: str, args: argparse.Namespace, reader: str = "from_namespace") -> int:
    """Runs physpose.training.<script>.main with the args dataclass of physpose.training.<config> (read by
    its function `reader`); torch missing or a missing file is one CLI error."""
    import importlib

    from_namespace = getattr(importlib.import_module(f"physpose.training.{config}"), reader)
    try:
        module = importlib.import_module(f"physpose.training.{script}")
    except ModuleNotFoundError as err:
        raise CliError(f"training needs torch ({err}); install it with: pip install torch==2.13.0") from err
    try:
        module.main(args=from_namespace(args))
    except FileNotFoundError as err:
        raise CliError(str(err)) from err
    return 0


def _run_ego(args: argparse.Namespace) -> int:
    return _run_script("egopose", "ego_config", args)


def _run_ego_forecaster(args: argparse.Namespace) -> int:
    from physpose.errors import PhysposeError

    try:
        return _run_script("ego_forecaster", "ego_config", args, "forecaster_from_namespace")
    except (ValueError, PhysposeError) as err:  # bad arguments, a missing or damaged model folder
        raise CliError(str(err)) from err


def _run_simpoe(args: argparse.Namespace) -> int:
    return _run_script("simpoe", "simpoe_config", args)


def _run_motion(args: argparse.Namespace) -> int:
    return _run_script("motion", "motion_config", args)


def _run_crossroad(args: argparse.Namespace) -> int:
    return _run_script("crossroad", "crossroad_config", args)


def _run_tracker(args: argparse.Namespace) -> int:
    if args.export and not args.resume:
        raise CliError("--export writes a checkpoint's kept policy: give --resume (and its --checkpoint)")
    return _run_script("tracker", "tracker_config", args)


def _run(args: argparse.Namespace) -> int:
    from physpose.training.agentformer_config import from_namespace

    try:
        from physpose.training import agentformer
    except ModuleNotFoundError as err:
        raise CliError(f"training needs torch ({err}); install it with: pip install torch==2.13.0") from err
    agentformer.main(args=from_namespace(args))
    return 0
