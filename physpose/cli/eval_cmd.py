"""`physpose eval trajectories`: the ETH/UCY table of this model, the baselines and the published rows."""

from __future__ import annotations

import argparse
from typing import Any

from physpose.cli import CliError
from physpose.cli.common import int_at_least
from physpose.resources import DETECTOR_CARD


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
        help="scenes of more agents are forecast in groups of nearby agents, as the node does (0: one group, "
        "AgentFormer's own protocol)",
    )
    t.add_argument(
        "--seed-offsets",
        type=int,
        nargs="+",
        default=[0],
        metavar="K",
        help="sampling seed offsets (sample i is drawn with seed K*samples+i); several give mean ± std over "
        "sampling seeds of the one model (default 0: the committed table)",
    )
    t.add_argument("--json", default=None, help="also write every number as JSON to this file")
    t.set_defaults(func=_run)
    c = sub.add_parser(
        "cvm",
        help="CVM-S (sampled constant velocity, Schöller et al. 2020) over angle noises, on either protocol",
        description="Best-of-20 ADE/FDE of CVM-S per fold for each --sigmas value: under AgentFormer's protocol "
        "(agents present in all 20 frames; choose sigma on val) or under Schöller et al.'s own (each "
        "pedestrian's sliding windows, partial futures of 2-11 steps scored too), which their published "
        "figure used.",
    )
    c.add_argument("--data", default=None, help="data directory (default $PHYSPOSE_DATA, else ../shared/data)")
    c.add_argument("--fold", default="all", help="eth, hotel, univ, zara1, zara2 or all")
    c.add_argument("--split", default="val", choices=["val", "test"], help="choose sigma on val; report test once")
    c.add_argument(
        "--sigmas",
        type=float,
        nargs="+",
        default=[10.0, 15.0, 20.0, 25.0, 30.0],
        help="angle noise standard deviations, degrees",
    )
    c.add_argument("--protocol", default="agentformer", choices=["agentformer", "schoeller"], help="which protocol")
    c.add_argument("--seed-offset", type=int, default=0, help="sampling seed offset (sample i: offset*n + i)")
    c.set_defaults(func=_run_cvm)
    v = sub.add_parser(
        "body-video",
        help="the body graph on a real video with a guessed camera: teleports and residual force per person",
        description="Runs the main launch's keypoints (its person detector + BlazePose) and the body_pose node's "
        "estimator (kinematic fit, SimPoE refinement and control, one simulated humanoid per person) on every frame of "
        "VIDEO, with a pinhole camera of the given horizontal field of view and a ground plane from --height "
        "and --pitch (or --ground YAML); prints per person followed for 2 s or more: seconds, teleports "
        "(resets onto the fit) in all and per 20 s, and the residual root force's median / mean / p95 in body "
        "weights.",
    )
    v.add_argument("video", help="a video file (anything OpenCV opens)")
    v.add_argument("--hfov", type=float, default=60.0, help="horizontal field of view, degrees (a guess)")
    v.add_argument("--height", type=float, default=1.8, help="camera height above the floor, m (a guess)")
    v.add_argument("--pitch", type=float, default=10.0, help="camera pitch below the horizon, degrees (a guess)")
    v.add_argument("--ground", default=None, help="a ground-plane YAML (physpose calibrate ground) instead")
    v.add_argument("--fps", type=float, default=None, help="the video's frame rate (default: its own)")
    v.add_argument(
        "--policy", default="default", help="SimPoE model folder (default: models/simpoe; none: the expert alone)"
    )
    v.add_argument("--max-frames", type=int, default=None, help="stop after this many frames")
    v.add_argument(
        "--tracker",
        default=None,
        metavar="DIR",
        help="a learned tracker (physpose train tracker) acts instead of the expert and SimPoE's control "
        "(the policy still refines the fit; default: none)",
    )
    v.add_argument("--json", default=None, help="also write every number as JSON to this file")
    v.set_defaults(func=_run_body_video)
    e = sub.add_parser(
        "ego",
        help="EgoPose on rendered egocentric sequences: thesis Table 7.1 rows and forecasting horizons",
        description="Renders each motion (seeded), runs image_decoder -> optical_flow -> ego_pose in lockstep for "
        "each variant (value fail-safe, none, naive, PoseReg, PoseReg tracked physically) and prints a markdown "
        "table (mean ± std over seeds).",
    )
    e.add_argument("--motions", nargs="+", default=[], help="motion files or clip names (default: the test sequences)")
    e.add_argument(
        "--split", default="test", choices=["val", "test"], help="sequences when no --motions: choose on val"
    )
    e.add_argument("--bag", default=None, help="evaluate this bag (ego images + /human_pose) instead of rendering")
    e.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="render seeds (rooms, lights)")
    e.add_argument("--seconds", type=float, default=20.0, help="seconds of each sequence made from a motion file")
    e.add_argument(
        "--models",
        nargs="+",
        default=[],
        help="EgoPose model folders, e.g. one per training seed (default models/egopose)",
    )
    e.add_argument("--work", default=None, help="keep the rendered bags here (reused when present)")
    e.add_argument("--data", default=None, help="data directory (default $PHYSPOSE_DATA, else ../shared/data)")
    e.add_argument("--json", default=None, help="also write every number as JSON to this file")
    e.add_argument(
        "--no-head-bound",
        dest="head_bound",
        action="store_false",
        help="leave out the true-head upper bound (the body regressed from the true head trajectory, fitted on "
        "the train split and chosen on val: about 2 minutes, cached in --work)",
    )
    e.set_defaults(func=_run_ego)
    b = sub.add_parser(
        "body",
        help="third-person body estimation (thesis Tables 5.1/5.2): KinPose, physics tracking, SimPoE, ablations",
        description="Generates each motion seen by one third-person camera (seeded placement), takes its 2D "
        "keypoints (ground truth, detector-like noise or BlazePose on the renders), runs the body estimator once "
        "per row and prints a markdown table (mean ± std over seeds).",
    )
    b.add_argument("--motions", nargs="+", default=[], help="motion files or clip names (default: the split's clips)")
    b.add_argument("--split", default="test", help="val or test: the sequences when no --motions (choose on val)")
    b.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds (room, camera placement, noise)")
    b.add_argument("--keypoints", default="truth", help="truth, noisy (detector-like noise) or blazepose")
    b.add_argument("--seconds", type=float, default=10.0, help="seconds of each sequence made from a motion file")
    b.add_argument("--work", default=None, help="keep the generated bags here (reused when present)")
    b.add_argument("--data", default=None, help="data directory (default $PHYSPOSE_DATA, else ../shared/data)")
    b.add_argument("--json", default=None, help="also write every number as JSON to this file")
    b.add_argument(
        "--models",
        nargs="+",
        default=[],
        help="SimPoE model folders for the SimPoE rows (default: "
        "models/simpoe); several: the spread is over models x seeds",
    )
    b.add_argument("--rows", nargs="+", default=None, help="rows to run (default: all that can run)")
    b.add_argument(
        "--root-gains",
        type=float,
        nargs=3,
        default=None,
        metavar=("TILT", "HEADING", "XY"),
        help="the physics rows' expert gains on the root's tilt, heading and horizontal position, rad/s, also "
        "the tracker rows' expert base (default: the estimator's 8 8 8; a tracker's, as trained: 8 2 1)",
    )
    b.add_argument(
        "--tracker",
        default=None,
        metavar="DIR",
        help="the learned tracker of the tracker rows (physpose train tracker: DIR/tracker.json; default "
        "models/tracker)",
    )
    b.set_defaults(func=_run_body)
    m = sub.add_parser(
        "motion",
        help="diverse body-motion forecasts (thesis Tables 9.1/9.2): cVAE, DSF, DLow and its ablations at each K",
        description="Cuts 0.5 s past / 2 s future windows from the test clips (or --motions files), forecasts K "
        "futures with each model folder's samplers and prints APD, ADE, FDE, MMADE, MMFDE (mean ± std over "
        "folders of the same kind: seeds).",
    )
    m.add_argument(
        "--models",
        nargs="+",
        required=True,
        help="folders written by `physpose train motion` (each "
        "gives cVAE, DSF and DLow rows at its K; one trained with --lambda-d 0 or --lambda-r 0 gives its "
        "DLow ablation row)",
    )
    m.add_argument("--motions", nargs="+", default=[], help="motion files (default: the split's clips)")
    m.add_argument("--split", default="test", choices=["val", "test"], help="clips when no --motions (choose on val)")
    m.add_argument("--stride", type=int, default=5, help="frames between windows")
    m.add_argument(
        "--mm-threshold",
        type=float,
        default=0.2,
        help="MMADE/MMFDE: windows whose last past poses "
        "lie within this L2 distance (m) share their futures (chosen on val)",
    )
    m.add_argument(
        "--rows",
        nargs="+",
        default=None,
        help="rows to run (cVAE, DSF, DLow, 'DLow w/o E_d', 'DLow w/o E_r', 'DLow w/o E_d, E_r', "
        "'DLow, legs alike'; default all)",
    )
    m.add_argument(
        "--tracked",
        type=int,
        default=0,
        help="also follow the DLow samples of this many windows (the "
        "first model's) with the simulated humanoid: foot sliding and ground penetration, kinematic "
        "against tracked, and the cost per sample",
    )
    m.add_argument("--data", default=None, help="data directory (default $PHYSPOSE_DATA, else ../shared/data)")
    m.add_argument("--json", default=None, help="also write every number as JSON to this file")
    m.set_defaults(func=_run_motion)
    tr = sub.add_parser(
        "tracking",
        help="people on real video against MOT ground truth: IDF1, MOTA, ID switches, recall by box height",
        description="Runs the keypoint node's estimator (as launch/physpose.launch.yaml configures it) over every "
        "frame of a video and scores its people's boxes and track ids against a MOT gt.txt (motmetrics, IoU >= 0.5).",
    )
    tr.add_argument("--mot", nargs="+", required=True, help="MOT ground truth files (gt/gt.txt), one per --video")
    tr.add_argument("--video", nargs="+", required=True, help="the videos (frame k of the file = MOT frame k)")
    tr.add_argument(
        "--detector",
        default=DETECTOR_CARD,
        help="person detector card ('blazepose': BlazePose's own detector, as before)",
    )
    tr.add_argument(
        "--score", type=_unit, default=None, help="the detector's score threshold (default: the main launch's)"
    )
    tr.add_argument(
        "--reid",
        type=_unit,
        default=None,
        help="the box tracker's reid_similarity (0: the IoU tracker alone; default: the main launch's)",
    )
    tr.add_argument(
        "--measure-overlap",
        type=_unit,
        default=None,
        help="landmarks move a person's box between detections only while no other box overlaps it by this IoU "
        "(1: always, as before 2026-12-25; default: the main launch's)",
    )
    tr.add_argument(
        "--hidden-frames",
        type=int_at_least(0),
        default=None,
        help="frames a person hidden behind a nearer one is still reported where their track coasts (0: as long as "
        "anyone between detections, as before 2026-12-25; default: the main launch's)",
    )
    tr.add_argument(
        "--mosaic",
        action="store_true",
        help="each frame as a 2x2 mosaic of itself shrunk back to its size (everyone half as tall, four times as "
        "many: people of 60-120 px from footage of 120-240 px), the ground truth moved with them",
    )
    tr.add_argument("--json", default=None, help="also write every number as JSON to this file")
    tr.set_defaults(func=_run_tracking)
    kp = sub.add_parser(
        "keypoints",
        help="people and keypoints on COCO-annotated photos: recall by height, PCK@0.5 head, OKS AP",
        description="Runs the keypoint node's estimator on each photo of a COCO keypoint annotation file.",
    )
    kp.add_argument("--coco", required=True, help="COCO keypoint annotations (JSON)")
    kp.add_argument("--images", required=True, help="folder of the annotated photos")
    kp.add_argument(
        "--detector",
        default=DETECTOR_CARD,
        help="person detector card ('blazepose': BlazePose's own detector)",
    )
    kp.add_argument(
        "--score", type=_unit, default=None, help="the detector's score threshold (default: the main launch's)"
    )
    kp.add_argument("--json", default=None, help="also write every number as JSON to this file")
    kp.set_defaults(func=_run_keypoints)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _run_ego(args: argparse.Namespace) -> int:
    from pathlib import Path

    from physpose.bag import BagError
    from physpose.evaluation.ego import EvalOptions, evaluate, markdown
    from physpose.evaluation.tables import write_json
    from physpose.policies import PolicyError
    from physpose.sim.generate import SimError

    _check_json_folder(args.json)
    if args.bag and not Path(args.bag).is_file():
        raise CliError(f"--bag {args.bag}: no such file")
    opts = EvalOptions(
        motions=args.motions,
        split=args.split,
        bag=args.bag,
        seeds=args.seeds,
        seconds=args.seconds,
        models=args.models,
        work=args.work,
        data=args.data,
        head_bound=args.head_bound,
    )
    try:
        results = evaluate(opts)
    except (PolicyError, SimError, BagError, ValueError, FileNotFoundError) as err:
        raise CliError(str(err)) from err
    print(markdown(results))
    if args.json:
        write_json(results, args.json)
    return 0


def _run_body(args: argparse.Namespace) -> int:
    from dataclasses import replace
    from pathlib import Path

    from physpose.errors import ModelCardError
    from physpose.evaluation.body import (
        BODY_SEQUENCES,
        KEYPOINT_SOURCES,
        BodyEvalOptions,
        evaluate,
        markdown,
    )
    from physpose.evaluation.tables import write_json
    from physpose.policies import PolicyError
    from physpose.sim.generate import SimError

    if args.keypoints not in KEYPOINT_SOURCES:
        raise CliError(f"--keypoints {args.keypoints}: must be one of {', '.join(KEYPOINT_SOURCES)}")
    if args.split not in BODY_SEQUENCES:
        raise CliError(f"--split {args.split}: must be one of {', '.join(BODY_SEQUENCES)}")
    if args.seconds <= 0:
        raise CliError(f"--seconds {args.seconds}: must be positive")
    if len(set(args.seeds)) != len(args.seeds):
        raise CliError(f"--seeds {' '.join(map(str, args.seeds))}: must be distinct")
    for m in args.motions:
        if Path(m).suffix in (".txt", ".json", ".npz") and not Path(m).is_file():
            raise CliError(f"--motions {m}: no such file")
    _check_json_folder(args.json)
    for m in args.models:
        if not (Path(m) / "simpoe.json").is_file():
            raise CliError(f"--models {m}: no SimPoE model card (simpoe.json) there")
    if args.root_gains is not None and not all(g > 0 for g in args.root_gains):
        raise CliError(f"--root-gains {' '.join(map(str, args.root_gains))}: must be positive")
    _check_tracker_folder(args.tracker)
    if args.rows is not None:
        from physpose.evaluation.body import ROWS

        unknown = [r for r in args.rows if r not in ROWS]
        if unknown:
            raise CliError(f"--rows {', '.join(unknown)}: unknown (rows: {', '.join(ROWS)})")
    opts = BodyEvalOptions(
        motions=args.motions,
        split=args.split,
        seeds=args.seeds,
        keypoints=args.keypoints,
        seconds=args.seconds,
        work=args.work,
        data=args.data,
        models=args.models,
        root_gains=None if args.root_gains is None else tuple(args.root_gains),
        tracker=args.tracker,
    )
    if args.rows:
        opts = replace(opts, rows=tuple(args.rows))
    try:
        results = evaluate(opts)
    except (PolicyError, ModelCardError, SimError, ValueError, FileNotFoundError) as err:
        raise CliError(str(err)) from err
    print(markdown(results))
    if args.json:
        write_json(results, args.json)
    return 0


def _detector(name: str) -> str | None:
    return None if name == "blazepose" else name


def _unit(text: str) -> float:
    """A score threshold: a number in [0, 1]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text} is outside [0, 1]")
    return value


def _overrides(args: argparse.Namespace) -> dict[str, float]:
    """EstimatorConfig overrides from --score, --reid, --measure-overlap and --hidden-frames (none: the main
    launch's settings)."""
    out: dict[str, float] = {} if args.score is None else {"score_threshold": args.score}
    if getattr(args, "hidden_frames", None) is not None:
        out["hidden_frames"] = args.hidden_frames
    if getattr(args, "reid", None) is not None:
        out["reid_similarity"] = args.reid
    if getattr(args, "measure_overlap", None) is not None:
        if args.measure_overlap <= 0:
            raise CliError("--measure-overlap must be above 0 (1: always)")
        out["measure_overlap"] = args.measure_overlap
    return out


def _run_tracking(args: argparse.Namespace) -> int:
    from pathlib import Path

    from physpose.camera.errors import CameraError
    from physpose.evaluation.tables import write_json
    from physpose.evaluation.tracking import TrackingOptions, evaluate_tracking, markdown
    from physpose.keypoints import KeypointsError

    if len(args.mot) != len(args.video):
        raise CliError(f"--mot has {len(args.mot)} files, --video {len(args.video)}: give one ground truth per video")
    for flag, paths in (("--mot", args.mot), ("--video", args.video)):
        for path in paths:
            if not Path(path).is_file():
                raise CliError(f"{flag} {path}: no such file")
    results = {}
    for gt, video in zip(args.mot, args.video, strict=True):
        name = Path(video).stem + (" (half-size mosaic)" if args.mosaic else "")
        try:
            results[name] = evaluate_tracking(
                TrackingOptions(
                    video,
                    gt,
                    detector=_detector(args.detector),
                    config=_overrides(args),
                    mosaic=args.mosaic,
                    progress=_progress(name),
                )
            )
        except (ValueError, KeypointsError, CameraError) as err:
            raise CliError(f"{video}: {err}") from err
    print(markdown(results))
    if args.json:
        write_json(results, args.json)
    return 0


def _run_keypoints(args: argparse.Namespace) -> int:
    from pathlib import Path

    from physpose.evaluation.keypoints import KeypointEvalOptions, evaluate_keypoints, markdown
    from physpose.evaluation.tables import write_json
    from physpose.keypoints import KeypointsError

    if not Path(args.coco).is_file():
        raise CliError(f"--coco {args.coco}: no such file")
    if not Path(args.images).is_dir():
        raise CliError(f"--images {args.images}: no such folder")
    try:
        results = {
            args.detector: evaluate_keypoints(
                KeypointEvalOptions(
                    args.coco,
                    args.images,
                    detector=_detector(args.detector),
                    config=_overrides(args),
                    progress=_progress("photos"),
                )
            )
        }
    except (ValueError, KeypointsError) as err:
        raise CliError(str(err)) from err
    print(markdown(results))
    if args.json:
        write_json(results, args.json)
    return 0


def _progress(label: str) -> Any:
    """A progress bar on stderr (tqdm) that the evaluations call with (done, total)."""
    from tqdm import tqdm

    bar: list[Any] = []

    def update(done: int, total: int) -> None:
        if not bar:
            bar.append(tqdm(total=total, desc=label, unit="frame", leave=False))
        bar[0].n = done
        bar[0].refresh()
        if done >= total:
            bar[0].close()

    return update


def _run_motion(args: argparse.Namespace) -> int:
    from pathlib import Path

    from physpose.evaluation.motion import ORDER, MotionEvalOptions, evaluate, markdown
    from physpose.evaluation.tables import write_json
    from physpose.forecasting.card import MotionCardError
    from physpose.forecasting.metrics import ForecastError

    _check_json_folder(args.json)
    for f in args.motions:
        if not Path(f).is_file():
            raise CliError(f"--motions {f}: no such file")
    if args.stride < 1:
        raise CliError(f"--stride {args.stride}: must be at least 1")
    unknown = [r for r in args.rows or [] if r not in ORDER]
    if unknown:
        raise CliError(f"--rows {', '.join(unknown)}: unknown (rows: {', '.join(ORDER)})")
    opts = MotionEvalOptions(
        models=args.models,
        motions=args.motions,
        split=args.split,
        data=args.data,
        stride=args.stride,
        mm_threshold=args.mm_threshold,
        rows=tuple(args.rows or ()),
        tracked=max(0, args.tracked),
    )
    try:
        results = evaluate(opts)
    except (ForecastError, MotionCardError, FileNotFoundError) as err:
        raise CliError(str(err)) from err
    print(markdown(results))
    if args.json:
        write_json(results, args.json)
    return 0


def _run(args: argparse.Namespace) -> int:

    from physpose.trajectories.evaluation import run, table, write_json

    folds = _folds(args.fold)
    if args.max_group < 0:
        raise CliError(f"--max-group {args.max_group}: must be 0 (one group) or positive")
    if any(k < 0 for k in args.seed_offsets) or len(set(args.seed_offsets)) != len(args.seed_offsets):
        raise CliError(f"--seed-offsets {' '.join(map(str, args.seed_offsets))}: must be distinct and not negative")
    _check_json_folder(args.json)
    try:
        results = run(folds, args.split, args.data, args.models, args.max_group, args.seed_offsets)
    except (FileNotFoundError, ValueError) as err:
        raise CliError(str(err)) from err
    print(table(results))
    if args.json:
        write_json(results, args.json)
    return 0


def _run_cvm(args: argparse.Namespace) -> int:
    from physpose.trajectories.errors import TrajectoryError
    from physpose.trajectories.protocols import sweep, sweep_table

    folds = _folds(args.fold)
    if any(not (0.0 <= s <= 180.0) for s in args.sigmas):
        raise CliError(f"--sigmas {' '.join(map(str, args.sigmas))}: each must lie in [0, 180] degrees")
    if args.seed_offset < 0:
        raise CliError(f"--seed-offset {args.seed_offset}: must not be negative")
    try:
        result = sweep(folds, args.split, args.sigmas, args.protocol, args.data, args.seed_offset)
    except (TrajectoryError, FileNotFoundError) as err:
        raise CliError(str(err)) from err
    print(sweep_table(result, args.split, args.protocol))
    return 0


def _run_body_video(args: argparse.Namespace) -> int:
    from pathlib import Path

    from physpose.errors import PhysposeError
    from physpose.evaluation.body_video import BodyVideoOptions, evaluate_body_video, markdown

    if not Path(args.video).is_file():
        raise CliError(f"{args.video}: no such video file")
    if args.ground is not None and not Path(args.ground).is_file():
        raise CliError(f"--ground {args.ground}: no such file")
    if not 10.0 <= args.hfov <= 170.0:
        raise CliError(f"--hfov {args.hfov}: must lie in [10, 170] degrees")
    if not 0.1 <= args.height <= 50.0:
        raise CliError(f"--height {args.height}: must lie in [0.1, 50] m")
    if not -90.0 <= args.pitch <= 90.0:
        raise CliError(f"--pitch {args.pitch}: must lie in [-90, 90] degrees")
    if args.fps is not None and args.fps <= 0:
        raise CliError(f"--fps {args.fps}: must be positive")
    if args.max_frames is not None and args.max_frames < 1:
        raise CliError(f"--max-frames {args.max_frames}: must be at least 1")
    _check_tracker_folder(args.tracker)
    _check_json_folder(args.json)
    opts = BodyVideoOptions(
        args.video,
        args.hfov,
        args.height,
        args.pitch,
        args.ground,
        args.fps,
        None if args.policy == "none" else args.policy,
        args.max_frames,
        tracker=args.tracker,
        progress=_progress(Path(args.video).name),
    )
    try:
        results = evaluate_body_video(opts)
    except (PhysposeError, ValueError, FileNotFoundError) as err:
        raise CliError(str(err)) from err
    print(markdown(results))
    if args.json:
        import json

        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    return 0


def _check_tracker_folder(folder: str | None) -> None:
    """--tracker's folder must hold a tracker card (checked before any work)."""
    from pathlib import Path

    from physpose.policies.tracker import TrackerCard

    if folder is not None and not (Path(folder) / TrackerCard.card_name).is_file():
        raise CliError(f"--tracker {folder}: no tracker model card ({TrackerCard.card_name}) there")


def _check_json_folder(path: str | None) -> None:
    """--json's folder must exist (checked before any work)."""
    from pathlib import Path

    if path and not Path(path).resolve().parent.is_dir():
        raise CliError(f"--json {path}: folder {Path(path).resolve().parent} does not exist")


def _folds(arg: str) -> list[str]:
    """--fold: one ETH/UCY fold or all of them."""
    from physpose.trajectories.eth_ucy import FOLDS

    folds = list(FOLDS) if arg == "all" else [arg]
    if any(f not in FOLDS for f in folds):
        raise CliError(f"unknown fold {arg!r} (folds: {', '.join(FOLDS)}, all)")
    return folds
