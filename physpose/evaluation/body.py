"""`physpose eval body`: third-person body estimation (thesis ch. 5, Tables 5.1/5.2) on generated sequences.

For each motion (a sequence of `BODY_SEQUENCES`, or any motion file) and each seed: the humanoid follows
the motion physically (`physpose sim generate`, one fixed third-person camera `cam0`; the seed picks the
room and where the camera stands), and its 2D keypoints go, frame by frame, through
physpose.simpoe.estimator.BodyEstimator once per row:

  KinPose                       BodySettings(physics=False): the per-frame kinematic fit alone
  physics tracking              BodySettings(): the fit tracked by the simulated humanoid
  physics, no residual force    BodySettings(residual=False): the residual-force ablation

Without physpose.simpoe the KinPose row runs physpose.simpoe.kinfit.KinematicFit
directly and the physics rows are left out. Keypoints are one of

  truth      the generator's ground-truth projection of the `kp_*` sites (visible where inside the image)
  noisy      the same with the detector-like noise of `KeypointNoise` (stated there)
  blazepose  the real model (models/blazepose/pose_landmark_full.yaml) on the rendered JPEG images

Metrics against the simulated ground truth at the same stamp, leaving out its failing frames: MPJPE and
PA-MPJPE (mm) of the 15 bodies, root-centred (pelvis); root error (mm, the pelvis in the ground frame: a
calibrated camera sees where the person is); acceleration error (mm/frame², root-centred, as the thesis);
foot sliding and ground penetration of the foot boxes' corners (mm); the residual root force (N) and
torque (N m) the simulation applied (mean / p95); resets. Per seed, frame-weighted means over the
sequences; then mean ± std over seeds.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.egopose.sequences import SequenceSpec
from physpose.evaluation.body_metrics import TELEPORT_CAUSES, EstimatorRun, ground_truth_metrics, run_metrics
from physpose.evaluation.tables import MeanStd, spread_over_seeds
from physpose.simpoe.noise import BLAZEPOSE_ERRORS_PX, SITE_GROUPS, KeypointNoise, noisy_keypoints

__all__ = [
    "BODY_SEQUENCES",
    "KEYPOINT_SOURCES",
    "ROWS",
    "BodyEvalOptions",
    "KeypointNoise",
    "available_rows",
    "evaluate",
    "markdown",
    "noisy_keypoints",
]

Array = NDArray[np.float64]

KEYPOINT_SOURCES = ("truth", "noisy", "blazepose")

# row -> BodySettings keyword arguments (physpose.simpoe.estimator)
ROWS: dict[str, dict[str, Any]] = {
    "KinPose": {"physics": False},
    "physics tracking": {},
    "physics, no residual force": {"residual": False},
    # the learned SimPoE policy ("default": models/simpoe, or each of --models) and Table 5.2's ablations,
    # each a part of the one trained policy left out at inference
    "KinPose + refinement": {"physics": False, "policy": "default"},  # the refinement unit's pose, no physics
    "SimPoE": {"policy": "default"},
    "SimPoE w/o Refine": {"policy": "default", "refine": False},
    "SimPoE w/o Meta-PD": {"policy": "default", "meta_pd": False},
    "SimPoE w/o ResAngle": {"policy": "default", "residual_angles": False},
    "SimPoE w/o ResForce": {"policy": "default", "residual": False},
    "SimPoE w/o fail-safe": {"policy": "default", "fail_safe": False},  # the value fail-safe off
    # the refinement unit's pose followed by the expert alone: no learned control, no value fail-safe
    "refinement + expert": {"policy": "default", "policy_control": False},
    # issue 22's learned tracker (physpose train tracker; "default": models/tracker, or --tracker) following
    # the fit, and following the SimPoE refinement unit's pose instead of SimPoE's own control
    "tracker": {"tracker": "default"},
    "refinement + tracker": {"policy": "default", "tracker": "default"},
    # the controller alone: the expert or the tracker following the true simulated body (BodyEstimator.follow),
    # no fit at all; what it loses there it loses before any estimation error
    "expert on the true body": {"truth": True},
    "tracker on the true body": {"tracker": "default", "truth": True},
    # the fit's feet held where they touch the floor before the body follows it (physpose.humanoid.contacts)
    "SimPoE, feet held": {"policy": "default", "contact_lock": True},
    "refinement + tracker, feet held": {"policy": "default", "tracker": "default", "contact_lock": True},
}
GROUND_TRUTH = "ground truth (simulated)"


def _spec(key: str, seconds: float, seed: int, mirror: bool = False) -> SequenceSpec:
    stem = key.rsplit("/", 1)[-1].removeprefix("humanoid3d_")
    return SequenceSpec(f"{stem}{'_mirror' if mirror else ''}", ((key, mirror),), seconds, seed)


# Clips of the motion library's val and test splits (physpose.humanoid.dataset), none of them in the ego
# training split (physpose.egopose.sequences): walking and turning, what the expert follows within the bound.
BODY_SEQUENCES: dict[str, tuple[SequenceSpec, ...]] = {
    "val": (
        _spec("deepmimic/long/humanoid3d_stealthy_walk1", 8.0, 61),
        _spec("walker/turn_left1", 6.0, 62),
        _spec("walker/turn_left1", 6.0, 63, mirror=True),
    ),
    "test": (
        _spec("deepmimic/long/humanoid3d_long_walk2", 10.0, 71),
        _spec("deepmimic/long/humanoid3d_long_walk2_mirror", 10.0, 72),
        _spec("walker/turn_right0", 6.0, 73),
        _spec("walker/turn_right0", 6.0, 74, mirror=True),
    ),
}


# ---- the detector-like noise model ---------------------------------------------------------------------


# BlazePose landmark (COCO-17 name) -> the site it is compared with on the render
COCO_SITES: dict[str, str] = {
    "left_shoulder": "left_upper_arm",
    "right_shoulder": "right_upper_arm",
    "left_hip": "left_thigh",
    "right_hip": "right_thigh",
    "left_ankle": "left_foot",
    "right_ankle": "right_foot",
}


# ---- sequences ------------------------------------------------------------------------------------------


@dataclass
class BodyEvalOptions:
    motions: Sequence[str] = ()  # motion files or clip names; empty: the sequences of `split`
    split: str = "test"
    seeds: Sequence[int] = (0, 1, 2)
    keypoints: str = "truth"  # one of KEYPOINT_SOURCES
    seconds: float = 10.0  # length of a sequence made from a motion file
    work: str | None = None  # where the generated bags go (default: a temporary folder); reused when there
    data: str | None = None
    noise: KeypointNoise = field(default_factory=KeypointNoise)
    rows: Sequence[str] = tuple(ROWS)
    models: Sequence[str] = ()  # SimPoE model folders for the policy rows (empty: models/simpoe); with
    # several, the spread is over models x seeds
    root_gains: tuple[float, float, float] | None = None  # the physics rows' expert gains on the root's tilt,
    # heading and horizontal position (rad/s; None: the estimator's)
    tracker: str | None = None  # the tracker rows' learned tracker folder (None: models/tracker)
    progress: Callable[[str], None] | None = field(default=None, repr=False)


def _say(o: BodyEvalOptions, text: str) -> None:
    (o.progress or (lambda t: print(t, file=sys.stderr, flush=True)))(text)


@dataclass
class _Sequence:
    label: str
    seed: int
    bag: Path
    arrays: dict[str, Any]


def _specs(o: BodyEvalOptions) -> list[SequenceSpec]:
    from physpose.egopose.sequences import motion_from_file

    if o.motions:
        return [motion_from_file(m, o.seconds) for m in o.motions]
    if o.split not in BODY_SEQUENCES:
        raise ValueError(f"unknown split {o.split!r} (one of {', '.join(BODY_SEQUENCES)})")
    return list(BODY_SEQUENCES[o.split])


def _sequences(o: BodyEvalOptions, work: Path) -> list[_Sequence]:
    """Every sequence x seed, generated where its bag and arrays are not in `work` yet."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from physpose.egopose.sequences import build_motion
    from physpose.sim.generate import GenerateOptions, arrays_path, generate

    specs = _specs(o)
    motions = {s.name: build_motion(s, o.data) for s in specs}  # bad motions fail here, before any render
    out = []
    for spec in specs:
        for seed in o.seeds:
            bag = work / f"{spec.name}-third-seed{seed}.mcap"
            if not (bag.is_file() and arrays_path(bag).is_file()):
                _say(o, f"generating {spec.name} (seed {seed})")
                opts = GenerateOptions(
                    motion=spec.name,
                    cameras=("third",),
                    seconds=spec.seconds,
                    seed=2000 + 10 * spec.seed + seed,
                    data=o.data,
                    overwrite=True,
                )
                generate(opts, bag, progress=None, motion=motions[spec.name])
            with np.load(arrays_path(bag), allow_pickle=False) as f:
                arrays = {k: np.asarray(f[k]) for k in f.files}
            out.append(_Sequence(f"{spec.name}|{seed}", seed, bag, arrays))
    return out


def _calibration(bag: Path) -> Any:
    from physpose.bag import BagReader
    from physpose.calibration import calibration_from_camera_info
    from physpose.interfaces import deserialize

    with BagReader(bag) as r:
        for m in r.messages(["/cam0/camera_info"]):
            return calibration_from_camera_info(deserialize(m.data, "sensor_msgs/msg/CameraInfo"))
    raise ValueError(f"{bag}: no /cam0/camera_info (not a third-person sequence)")


_MODELS: list[Any] = []


def _blazepose() -> Any:
    from physpose.keypoints import EstimatorConfig, KeypointEstimator, OnnxModel
    from physpose.resources import share_dir

    if not _MODELS:
        landmarks = OnnxModel(share_dir() / "models" / "blazepose" / "pose_landmark_full.yaml")
        assert landmarks.card.decoder.detector is not None
        _MODELS.append((landmarks, OnnxModel(landmarks.card.decoder.detector)))
    landmarks, detector = _MODELS[0]
    return KeypointEstimator(landmarks, detector, EstimatorConfig(max_people=1, detect_every=10))


def _blazepose_keypoints(bag: Path, stamps: NDArray[np.int64]) -> tuple[Array, list[str], float]:
    """BlazePose's COCO-17 keypoints (T, 17, 3) on the bag's cam0 images (NaN where nobody was found),
    and the mean ms per frame."""
    from physpose.bag import BagReader
    from physpose.interfaces import decompress, deserialize, ns_from_time

    est = _blazepose()
    names = list(est.keypoint_names)
    index = {int(s): i for i, s in enumerate(stamps)}
    out = np.full((len(stamps), len(names), 3), np.nan)
    spent = 0.0
    with BagReader(bag) as r:
        for m in r.messages(["/cam0/image_raw/compressed"]):
            msg = deserialize(m.data, "sensor_msgs/msg/CompressedImage")
            image, _ = decompress(msg, "rgb8")
            t0 = time.perf_counter()
            found = est(np.asarray(image))
            spent += time.perf_counter() - t0
            i = index.get(ns_from_time(msg.header.stamp))
            if i is not None and len(found.keypoints):
                out[i] = found.keypoints[0]
    return out, names, 1e3 * spent / max(len(stamps), 1)


def _keypoint_errors(kp: Array, names: Sequence[str], truth: Array, truth_names: Sequence[str]) -> dict[str, Any]:
    """Median / p90 px error of the measured groups (where both are there), and the person's median height."""
    site = {n: i for i, n in enumerate(truth_names)}
    out: dict[str, Any] = {}
    for group in BLAZEPOSE_ERRORS_PX:
        errs = []
        for coco, s in COCO_SITES.items():
            if SITE_GROUPS[s] != group:
                continue
            i = names.index(coco) if coco in names else names.index(s) if s in names else -1
            if i < 0:
                continue
            a, b = kp[:, i], truth[:, site[s]]
            ok = np.isfinite(a).all(axis=1) & (a[:, 2] > 0) & (b[:, 2] > 0)
            errs += list(np.linalg.norm(a[ok, :2] - b[ok, :2], axis=1))
        if errs:
            out[group] = [float(np.median(errs)), float(np.percentile(errs, 90))]
    v = np.where(truth[..., 2] > 0, truth[..., 1], np.nan)
    with np.errstate(all="ignore"):
        out["height_px"] = float(np.nanmedian(np.nanmax(v, axis=1) - np.nanmin(v, axis=1)))
    return out


def _keypoints(o: BodyEvalOptions, seq: _Sequence) -> tuple[Array, list[str], dict[str, Any]]:
    a = seq.arrays
    truth = np.asarray(a["cam0_keypoints"], dtype=np.float64)
    names = [str(n) for n in a["keypoint_names"]]
    if o.keypoints == "truth":
        return truth, names, {}
    if o.keypoints == "noisy":
        rng = np.random.default_rng([7, seq.seed, int.from_bytes(seq.label.encode()[:8], "little")])
        kp = noisy_keypoints(truth, names, o.noise, rng)
        return kp, names, _keypoint_errors(kp, names, truth, names)
    if o.keypoints == "blazepose":
        kp, coco, ms = _blazepose_keypoints(seq.bag, a["stamps_ns"])
        info = _keypoint_errors(kp, coco, truth, names)
        info["found"] = float(np.isfinite(kp[:, 0, 0]).mean())
        info["ms_per_frame"] = ms
        return kp, coco, info
    raise ValueError(f"unknown keypoints {o.keypoints!r} (one of {', '.join(KEYPOINT_SOURCES)})")


# ---- the estimator ---------------------------------------------------------------------------------------


def _estimator_module() -> Any | None:
    try:
        import physpose.simpoe.estimator as est
    except ModuleNotFoundError as err:
        if err.name not in ("physpose.simpoe", "physpose.simpoe.estimator"):
            raise
        return None
    return est


def _estimator_version() -> dict[str, str] | None:
    """The estimator's source file and its sha256 (which code made the rows), None without it."""
    import hashlib

    mod = _estimator_module()
    if mod is None or not getattr(mod, "__file__", None):
        return None
    return {"file": str(mod.__file__), "sha256": hashlib.sha256(Path(mod.__file__).read_bytes()).hexdigest()}


def _model_version(folder: str) -> dict[str, Any]:
    from physpose.resources import sha256_file
    from physpose.simpoe.card import CARD_NAME

    card = Path(folder) / CARD_NAME
    return {"folder": str(folder), "card_sha256": sha256_file(card) if card.is_file() else None}


def available_rows(rows: Sequence[str], models: Sequence[str] = (), tracker: str | None = None) -> list[str]:
    """The rows that can run now: KinPose always; the physics rows with physpose.simpoe; the SimPoE rows
    when a model is given or models/simpoe holds a card; the tracker rows when a tracker is given or
    models/tracker holds one."""
    if _estimator_module() is None:
        return [r for r in rows if not ROWS[r].get("physics", True)]
    from physpose.cards import default_model_dir as family_dir
    from physpose.policies.tracker import TrackerCard
    from physpose.simpoe.card import CARD_NAME, default_model_dir

    have_model = bool(models) or (default_model_dir() / CARD_NAME).is_file()
    have_tracker = tracker is not None or (family_dir("tracker") / TrackerCard.card_name).is_file()
    return [r for r in rows if (have_model or "policy" not in ROWS[r]) and (have_tracker or "tracker" not in ROWS[r])]


def _params(name: str, o: BodyEvalOptions, gains: dict[str, Any], model: str | None = None) -> dict[str, Any]:
    """The BodySettings keywords of row `name`: its own, the root gains, the SimPoE model and the tracker."""
    params = ROWS[name] | gains
    if model is not None and "policy" in params:
        params["policy"] = model
    if o.tracker is not None and "tracker" in params:
        params["tracker"] = o.tracker
    return params


def _run_estimator(
    params: dict[str, Any],
    cal: Any,
    ground: Any,
    stamps: NDArray[np.int64],
    kp: Array,
    names: list[str],
    truth: Array | None = None,
) -> EstimatorRun:
    """One row over one sequence; a row with "truth" follows `truth` (the true qpos per frame) instead of
    fitting the keypoints."""
    params = dict(params)
    follow_truth = bool(params.pop("truth", False))
    if follow_truth and truth is None:
        raise ValueError("a row that follows the true body needs the sequence's qpos")
    mod = _estimator_module()
    index, qpos, bodies, residual, failing, reproj, ms = [], [], [], [], [], [], []
    teleports: list[bool] = []
    jumps: list[float] = []
    causes: list[str] = []
    resets = 0
    if mod is None:  # KinPose through the kinematic fit itself
        from physpose.humanoid.kinematics import body_positions
        from physpose.humanoid.model import Humanoid
        from physpose.simpoe.kinfit import KinematicFit

        h = Humanoid()
        fit = KinematicFit(h, names, cal, ground)
        for i in range(len(stamps)):
            t0 = time.perf_counter()
            r = fit.fit(kp[i])
            ms.append(1e3 * (time.perf_counter() - t0))
            index.append(i)
            qpos.append(r.qpos)
            reproj.append(r.reprojection_error_px)
        q = np.array(qpos)
        return EstimatorRun(
            np.array(index),
            q,
            body_positions(h, q),
            np.zeros((len(q), 6)),
            0,
            np.zeros(len(q), bool),
            np.array(reproj),
            np.array(ms),
        )
    est = mod.BodyEstimator(cal, ground, mod.BodySettings(**params))
    last_resets: Any = None
    for i in range(len(stamps)):
        t0 = time.perf_counter()
        if follow_truth:
            assert truth is not None
            out = est.follow(int(stamps[i]), {0: truth[i]})
        else:
            out = est.step(int(stamps[i]), {0: (kp[i], names)})
        ms.append(1e3 * (time.perf_counter() - t0))
        e = out.get(0)
        if e is None:
            continue
        index.append(i)
        qpos.append(np.asarray(e.qpos, dtype=np.float64))
        bodies.append(np.asarray(e.bodies, dtype=np.float64).reshape(-1, 3))
        residual.append(np.asarray(e.residual, dtype=np.float64).reshape(6))
        failing.append(bool(e.failing))
        reset_now = bool(e.failing) or bool(getattr(e, "fail_safe", False))
        teleports.append(reset_now)
        if reset_now:
            jumps.append(float(getattr(e, "teleport_m", math.nan)))
            cause = getattr(e, "cause", None)  # an estimator without causes: the fail-safe's, or the simulation's
            causes.append(str(cause) if cause else ("value" if getattr(e, "fail_safe", False) else "sim"))
        reproj.append(float(e.reprojection_px))
        if isinstance(e.resets, (bool, np.bool_)):  # a flag per frame, or a running count
            resets += int(e.resets)
        else:
            last_resets = int(e.resets)
    if last_resets is not None:
        resets = last_resets
    n = len(index)
    return EstimatorRun(
        np.array(index, dtype=np.int64),
        np.array(qpos).reshape(n, -1),
        np.array(bodies).reshape(n, -1, 3),
        np.array(residual).reshape(n, 6),
        resets,
        np.array(failing, bool),
        np.array(reproj),
        np.array(ms),
        np.array(teleports, bool),
        np.array(jumps),
        causes,
    )


# ---- the evaluation --------------------------------------------------------------------------------------


def _root_gains(gains: tuple[float, float, float] | None) -> dict[str, Any]:
    """BodySettings overrides that put `gains` (tilt, heading, horizontal; rad/s) into the estimator's expert,
    and into a learned tracker's expert base (the tracker rows)."""
    if gains is None:
        return {}
    from physpose.simpoe.estimator import FOLLOW_EXPERT

    return {"expert": FOLLOW_EXPERT.with_root_gains(gains), "tracker_root_gains": tuple(gains)}


def evaluate(o: BodyEvalOptions) -> dict[str, Any]:
    """Per sequence and seed: every row's metrics (and the keypoints' error statistics); per seed, the
    frame-weighted means over the sequences; their mean and std over seeds."""
    from physpose.simpoe.kinfit import ground_from_extrinsics

    if o.keypoints not in KEYPOINT_SOURCES:
        raise ValueError(f"unknown keypoints {o.keypoints!r} (one of {', '.join(KEYPOINT_SOURCES)})")
    unknown = [r for r in o.rows if r not in ROWS]
    if unknown:
        raise ValueError(f"unknown rows {', '.join(unknown)} (rows: {', '.join(ROWS)})")
    rows = available_rows(o.rows, o.models, o.tracker)
    gains = _root_gains(o.root_gains)
    version = _estimator_version()  # of the source as imported now (it may be edited while this runs)
    if o.keypoints == "noisy":
        o.noise.scales()  # a noise model that cannot match the measured errors fails before anything runs
    tmp = None
    if o.work:
        work = Path(o.work)
        work.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="physpose-eval-body-")
        work = Path(tmp.name)
    try:
        results: dict[str, Any] = {
            "keypoints": o.keypoints,
            "rows": rows,
            "requested": list(o.rows),
            "sequences": {},
            "keypoint_errors": {},
        }
        if o.keypoints == "noisy":
            results["noise"] = asdict(o.noise) | {"scales_px": o.noise.scales()}
        for seq in _sequences(o, work):
            ground = ground_from_extrinsics(np.asarray(seq.arrays["cam0_extrinsics"])[0])
            cal = _calibration(seq.bag)
            kp, names, info = _keypoints(o, seq)
            if info:
                results["keypoint_errors"][seq.label] = info
            stamps = np.asarray(seq.arrays["stamps_ns"], dtype=np.int64)
            row: dict[str, Any] = {}
            truth = np.asarray(seq.arrays["qpos"], dtype=np.float64)
            for name in [r for r in rows if "policy" not in ROWS[r]]:
                _say(o, f"estimating {seq.label}: {name}")
                run = _run_estimator(_params(name, o, gains), cal, ground, stamps, kp, names, truth)
                row[name] = run_metrics(run, seq.arrays, physics=ROWS[name].get("physics", True))
            row[GROUND_TRUTH] = ground_truth_metrics(seq.arrays)
            models = list(o.models) or ["default"]
            for j, model in enumerate(models):
                mrow = dict(row)
                for name in [r for r in rows if "policy" in ROWS[r]]:
                    _say(o, f"estimating {seq.label}: {name}" + (f" (model {model})" if o.models else ""))
                    run = _run_estimator(_params(name, o, gains, model), cal, ground, stamps, kp, names)
                    mrow[name] = run_metrics(run, seq.arrays, physics=ROWS[name].get("physics", True))
                label = seq.label if len(models) == 1 else f"{seq.label}|m{j}"
                results["sequences"][label] = mrow
        if o.models:
            results["models"] = [_model_version(m) for m in o.models]
        results["summary"] = _summary(results["sequences"], rows)
        results["estimator"] = version
        return results
    finally:
        if tmp is not None:
            tmp.cleanup()


_COUNTED = ("resets", "failing")


def _summary(seqs: dict[str, Any], rows: Sequence[str]) -> dict[str, Any]:
    by_seed: dict[str, list[dict[str, Any]]] = {}
    for label, row in seqs.items():
        by_seed.setdefault(label.split("|", 1)[-1], []).append(row)
    per_seed: dict[str, dict[str, dict[str, float]]] = {}
    for seed, group in by_seed.items():
        agg: dict[str, dict[str, float]] = {}
        for name in [*rows, GROUND_TRUTH]:
            w = np.array([r[name]["frames"] for r in group])
            agg[name] = {}
            for k in group[0][name]:
                vals = np.array([r[name][k] for r in group])
                if k == "frames" or k in _COUNTED:
                    agg[name][k] = float(vals.sum())
                else:
                    ok = np.isfinite(vals)
                    agg[name][k] = float(np.average(vals[ok], weights=w[ok])) if ok.any() else float("nan")
        per_seed[seed] = agg
    return spread_over_seeds(per_seed)


def markdown(results: dict[str, Any]) -> str:
    cell = MeanStd(results["summary"])
    n = cell.seeds

    def pair(name: str, a: str, b: str, fmt: str) -> str:
        return "-" if not cell.has(name, a) else f"{cell(name, a, fmt)} / {cell(name, b, fmt)}"

    frames = sum(r[GROUND_TRUTH]["frames"] for r in results["sequences"].values())
    lines = [
        f"Body estimation from {results['keypoints']} keypoints ({len(results['sequences'])} sequence runs, "
        f"{int(frames)} frames, {n} seed(s); mean ± std over seeds):",
        "",
        "| method | MPJPE (mm) | PA-MPJPE (mm) | root (mm) | accel (mm/frame²) | foot sliding (mm) "
        "| ground penetration (mm) | residual force mean / p95 (N) | residual torque mean / p95 (N m) "
        "| resets | ms/frame p50 |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in [*results["rows"], GROUND_TRUTH]:
        lines.append(
            f"| {name} | {cell(name, 'MPJPE', '.1f')} | {cell(name, 'PA_MPJPE', '.1f')} | {cell(name, 'root', '.0f')} "
            f"| {cell(name, 'accel', '.1f')} | {cell(name, 'foot_sliding', '.2f')} "
            f"| {cell(name, 'ground_penetration', '.2f')} | {pair(name, 'force_mean', 'force_p95', '.0f')} "
            f"| {pair(name, 'torque_mean', 'torque_p95', '.1f')} | {cell(name, 'resets', '.1f')} "
            f"| {cell(name, 'ms_median', '.1f')} |"
        )
    physical = [r for r in results["rows"] if cell.has(r, "teleports_per_min")]

    def by_cause(name: str) -> str:
        keys = [f"teleports_{c}_per_min" for c in TELEPORT_CAUSES]
        if not all(cell.has(name, k) for k in keys):
            return "-"
        return " / ".join(format(cell.mean[name][k], ".1f") for k in keys)

    if physical:
        lines += [
            "",
            "What the physics cost, over every frame (resets included). The residual is the wrench applied, "
            "which the controller bounds (0.4 BW, 100 N m; a tracker row: its card's bound): a p95 on the bound "
            "is the bound hit, not met. Physically valid: residual force <= 0.05 BW and no teleport within 1 s. "
            "Teleports by cause, per minute: the head fell below the fit's / the pose came apart from it / the "
            "root too far from its / the value fail-safe / the simulation's own check:",
            "",
            "| method | teleports/min | by cause: head / pose / root / value / sim | jump (m) "
            "| residual force mean / p95 (BW) | impulse (BW s/s) "
            "| physically valid (%) | foot sliding, all frames (mm) | ground penetration, all frames (mm) |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for name in results["rows"]:
            if name in physical:
                lines.append(
                    f"| {name} | {cell(name, 'teleports_per_min', '.1f')} | {by_cause(name)} "
                    f"| {cell(name, 'jump_mean_m', '.2f')} "
                    f"| {pair(name, 'force_mean_bw', 'force_p95_bw', '.3f')} "
                    f"| {cell(name, 'impulse_bw_s_per_s', '.3f')} "
                    f"| {cell(name, 'valid_share', '.1%')} | {cell(name, 'foot_sliding_all', '.2f')} "
                    f"| {cell(name, 'ground_penetration_all', '.2f')} |"
                )
            elif cell.has(name, "foot_sliding_all"):
                lines.append(
                    f"| {name} | - | - | - | - | - | - | {cell(name, 'foot_sliding_all', '.2f')} "
                    f"| {cell(name, 'ground_penetration_all', '.2f')} |"
                )
    missing = [r for r in results.get("requested", ROWS) if r not in results["rows"]]
    if missing:
        lines += ["", f"Not run (no physpose.simpoe, or no SimPoE model): {', '.join(missing)}."]
    errs = results.get("keypoint_errors") or {}
    if errs:
        lines += ["", "Keypoint error against the ground-truth projection, median / p90 px (mean over runs):", ""]
        groups = [g for g in BLAZEPOSE_ERRORS_PX if any(g in e for e in errs.values())]
        lines += ["| " + " | ".join(["height (px)", *groups]) + " |", "|---" * (len(groups) + 1) + "|"]
        cells = [format(np.mean([e["height_px"] for e in errs.values()]), ".0f")]
        for g in groups:
            vals = np.array([e[g] for e in errs.values() if g in e])
            cells.append(f"{vals[:, 0].mean():.1f} / {vals[:, 1].mean():.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
