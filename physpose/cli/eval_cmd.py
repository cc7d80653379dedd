"""`physpose eval trajectories`: the ETH/UCY table of this model, the baselines and the published rows."""

from __future__ import annotations

import argparse
from typing import Any

from physpose.cli import CliError


def add_parser(subparsers: Any) -> None:
    p = subparsers.add_parser("eval", help="evaluate models on their benchmarks")
    sub = p.add_subparsers(dest="what", metavar="WHAT")
    t = sub.add_parser("trajectories", help="ETH/UCY best-of-20 ADE/FDE (AgentFormer protocol)")
    t.add_argument("--data", default=None, help="data directory (default $PHYSPOSE_DATA, else ../shared/data)")
    t.add_argument("--fold", default="all", help="eth, hotel, univ, zara1, zara2 or all")
    t.add_argument("--split", default="test", choices=["val", "test"], help="choose on val; report test once")
    t.add_argument("--models", default=None, help="folder of <fold>.onnx (default models/agentformer)")
    t.add_argument(
        "--max-group",
        type=int,
        default=16,
        help="scenes of more agents are forecast in groups of nearby agents, as the node does (0: one group)",
    )
    t.set_defaults(func=_run)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _run(args: argparse.Namespace) -> int:
    from physpose.trajectories.data import FOLDS
    from physpose.trajectories.evaluation import table

    folds = list(FOLDS) if args.fold == "all" else [args.fold]
    if any(f not in FOLDS for f in folds):
        raise CliError(f"unknown fold {args.fold!r} (folds: {', '.join(FOLDS)}, all)")
    try:
        print(table(folds, args.split, args.data, args.models, args.max_group))
    except FileNotFoundError as err:
        raise CliError(str(err)) from err
    return 0
