"""`physpose eval ego`: EgoPose on synthetic egocentric sequences, through the nodes' own code in lockstep.

For each motion (a test sequence of physpose.egopose.sequences, or any motion file) and each seed: the
sequence is rendered (`physpose sim generate`, the seed picks the room and its lights), its images go
through the image_decoder and optical_flow nodes in a lockstep replay, and the flow through the ego_pose
node once per variant (thesis Table 7.1's rows): this method (value fail-safe), without fail-safe, the
naive fail-safe, PoseReg (the state regressor with integrated root velocities, no physics) and PoseReg
tracked physically (that estimate followed by the third-person estimator's body tracker; its N_reset are
that tracker's resets, teleports onto PoseReg's pose). Each
estimate is compared with the ground truth at the same stamp; frames of failing ground truth are left
out. Beside them, the trivial baselines (`BASELINES`): the training set's mean pose and the standing pose,
each held for the whole sequence; and an upper bound (`HEAD_BOUND`, physpose.egopose.head_bound): the body
regressed from the ground truth's own head trajectory, what a head camera could tell at best; and the head
camera's own motion read from the flow by geometry (physpose.egopose.head_motion) against the rendered truth.
Forecasts (thesis Table 7.2) are those the node published in the main variant and in the tracked one (the
card's learned forecaster followed physically, its kinematic forecast beside it), against holding the
current pose and against the kinematic recurrent baseline from the same estimated past.

Metrics (units in the table): E_pose, E_vel and A_accl as in thesis §7.4.3 on the pose vector p = (root
height, root orientation without heading, 28 joint angles) (physpose.humanoid.features.POSE_DIMS), with
velocities and accelerations per second; N_reset the fail-safe's resets; "head below 0.9 m", how often
the head went below the naive fail-safe's own trigger (so the naive rule never "falls" by construction);
falls/min, judged apart from any fail-safe (the pelvis below 0.5 m or a body other than the feet and hands
on the floor), per minute of sequence; MPJPE (mm) root-centred in each root's heading frame (an egocentric
estimate starts in its own odometry frame, so its heading is not comparable); foot sliding and ground
penetration of the foot boxes' corners (mm); the residual force (BW) and torque (N m) the estimate's
simulation applied.
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from physpose.evaluation.tables import MeanStd, nominal_humanoid, spread_over_seeds

__all__ = [
    "BASELINES",
    "HEAD_BOUND",
    "HORIZONS_S",
    "VARIANTS",
    "EvalOptions",
    "baseline_poses",
    "evaluate",
    "markdown",
    "within_horizons",
]

Array = NDArray[np.float64]

# row -> ego_pose node parameters
VARIANTS: dict[str, dict[str, Any]] = {
    "EgoPose (value fail-safe)": {"mode": "policy", "fail_safe": "value"},
    "EgoPose, no fail-safe": {"mode": "policy", "fail_safe": "off"},
    "EgoPose, naive fail-safe": {"mode": "policy", "fail_safe": "naive"},
    "PoseReg": {"mode": "posereg"},
    "PoseReg, tracked physically": {"mode": "tracked"},  # the body tracker of physpose.simpoe following PoseReg
}
# variant -> the key of its forecasts' scores (what the node publishes: the learned forecaster followed
# physically, from the policy's estimate and from the tracked one)
FORECAST_ROWS = {"EgoPose (value fail-safe)": "forecast", "PoseReg, tracked physically": "forecast tracked"}
# trivial baselines: one pose held for the whole sequence (no video read at all)
BASELINES = ("mean pose (training set)", "standing pose")
# the upper bound: the body regressed from the true head trajectory (physpose.egopose.head_bound)
HEAD_BOUND = "true head -> body (upper bound)"
FALL_PELVIS_M = 0.5  # a fall: the pelvis below this, or a body other than the feet and hands on the floor
FALL_CONTACT_M = 0.05  # ... a body origin this close to the floor
HORIZONS_S = (1 / 3, 2 / 3, 1.0, 2.0, 3.0)  # the thesis's forecasting horizons: E_pose within each
EGO_TOPICS = ("/ego/image_raw/compressed", "/human_pose", "/clock")


@dataclass
class EvalOptions:
    motions: Sequence[str] = ()  # motion files or clip names; empty: the test sequences
    split: str = "test"  # the sequences of physpose.egopose.sequences when motions is empty
    bag: str | None = None  # evaluate this bag (ego images + /human_pose) instead of rendering
    seeds: Sequence[int] = (0, 1, 2)
    seconds: float = 20.0  # length of a sequence made from a motion file
    models: Sequence[str] = ()  # model folders (e.g. one per training seed); empty: models/egopose
    work: str | None = None  # where the rendered bags go (default: a temporary folder)
    data: str | None = None
    forecast_every: int = 3  # evaluate every n-th published forecast
    head_bound: bool = True  # also the body regressed from the true head (fitted on the train split, chosen on
    # val: about 2 minutes, once per evaluation, cached in `work`)
    progress: Callable[[str], None] | None = field(default=None, repr=False)


@dataclass
class _Run:
    """Poses by stamp: an estimate's (with its fail-safe resets) or the ground truth's (with its failing frames)."""

    stamps: NDArray[np.int64]
    qpos: Array
    qvel: Array
    bodies: Array
    residual: Array
    fail_safe: NDArray[np.bool_]
    failing: NDArray[np.bool_]
    forecasts: list[tuple[int, Any, Array]] = field(default_factory=list)


def _say(o: EvalOptions, text: str) -> None:
    (o.progress or (lambda t: print(t, file=sys.stderr, flush=True)))(text)


def _sequences(o: EvalOptions, work: Path) -> list[tuple[str, Path]]:
    """(label, bag) of every sequence x seed, rendering what is not there yet."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from physpose.egopose.sequences import EGO_SEQUENCES, build_motion, motion_from_file
    from physpose.sim.generate import GenerateOptions, generate

    if o.bag:
        return [(Path(o.bag).stem, Path(o.bag))]
    specs = [motion_from_file(m, o.seconds) for m in o.motions] if o.motions else list(EGO_SEQUENCES[o.split])
    out = []
    for spec in specs:
        for seed in o.seeds:
            bag = work / f"{spec.name}-seed{seed}.mcap"
            if not bag.is_file():
                _say(o, f"rendering {spec.name} (seed {seed})")
                opts = GenerateOptions(
                    motion=spec.name,
                    cameras=("ego",),
                    seconds=spec.seconds,
                    seed=1000 + seed,
                    jpeg_quality=spec.quality if not o.motions else 80,
                    data=o.data,
                    overwrite=True,
                )
                generate(opts, bag, progress=None, motion=build_motion(spec, o.data))
            out.append((f"{spec.name}|{seed}", bag))
    return out


def _ground_truth(bag: Path) -> _Run:
    from physpose.bag import BagReader
    from physpose.interfaces import deserialize, ns_from_time

    rows = []
    with BagReader(bag) as r:
        for m in r.messages(["/human_pose"]):
            msg = deserialize(m.data, "physpose_msgs/msg/HumanPose")
            rows.append(
                (
                    ns_from_time(msg.header.stamp),
                    np.array(msg.qpos),
                    np.array(msg.qvel),
                    np.array(msg.body_positions).reshape(-1, 3),
                    bool(msg.failing),
                )
            )
    if not rows:
        raise ValueError(f"{bag}: no ground truth on /human_pose")
    return _Run(
        np.array([r[0] for r in rows]),
        np.stack([r[1] for r in rows]),
        np.stack([r[2] for r in rows]),
        np.stack([r[3] for r in rows]),
        np.zeros((len(rows), 6)),
        np.zeros(len(rows), bool),
        np.array([r[4] for r in rows]),
    )


def _flow_bag(bag: Path, out: Path) -> Path:
    """The bag's ego images through image_decoder and optical_flow, recorded (lockstep)."""
    from physpose.nodes.camera import ImageDecoder
    from physpose.nodes.optical_flow import OpticalFlowNode
    from physpose.replay import Lockstep

    if out.is_file():
        return out
    with Lockstep(bag, output=out, record=["/ego/optical_flow"], topics=EGO_TOPICS, overwrite=True) as replay:
        replay.add_node(
            ImageDecoder(
                replay.options(
                    name="image_decoder",
                    remappings=["image_raw/compressed:=/ego/image_raw/compressed", "image:=/ego/image"],
                )
            )
        )
        replay.add_node(
            OpticalFlowNode(
                replay.options(
                    name="optical_flow",
                    remappings=["image:=/ego/image", "optical_flow:=/ego/optical_flow"],
                    report_s=0.0,
                )
            )
        )
        replay.run()
    return out


def _head_motion(bag: Path, flow_bag: Path) -> dict[str, float] | None:
    """The head camera's motion read from the flow by geometry (physpose.egopose.head_motion) against the
    rendered truth (the sequence's arrays; None for a bag without them)."""
    from physpose.bag import BagReader
    from physpose.egopose.head_motion import motion_errors
    from physpose.interfaces import deserialize, ns_from_time
    from physpose.sim.generate import arrays_path

    arrays = arrays_path(bag)
    if not arrays.is_file():
        return None
    with np.load(arrays, allow_pickle=False) as a:
        if "ego_extrinsics" not in a.files:
            return None
        stamps, extrinsics, k = np.asarray(a["stamps_ns"]), np.asarray(a["ego_extrinsics"]), np.asarray(a["ego_K"])
    flows = []
    with BagReader(flow_bag) as r:
        for m in r.messages(["/ego/optical_flow"]):
            msg = deserialize(m.data, "physpose_msgs/msg/OpticalFlow")
            grid = np.asarray(msg.flow, np.float32).reshape(msg.grid_height, msg.grid_width, 2)
            stamp, before = ns_from_time(msg.header.stamp), ns_from_time(msg.previous_stamp)
            flows.append((stamp, before, grid, int(msg.image_width), int(msg.image_height)))
    return motion_errors(flows, stamps, extrinsics, k)


def _estimate(flow_bag: Path, models: str | None, params: dict[str, Any], forecasts: bool) -> _Run:
    """The flow through one ego_pose node in lockstep; its poses (and forecasts) collected in memory."""
    from physpose.interfaces import ns_from_time
    from physpose.nodes.ego_pose import EgoPoseNode
    from physpose.replay import Lockstep

    poses: list[Any] = []
    with Lockstep(flow_bag, record=[]) as replay:
        node = EgoPoseNode(
            replay.options(
                name="ego_pose",
                remappings=["optical_flow:=/ego/optical_flow"],
                models=models or "",
                background=False,
                forecast=forecasts,
                report_s=0.0,
                **params,
            )
        )
        node.forecast_log = [] if forecasts else None
        replay.add_node(node)
        peer = replay.options(name="collector")
        from physpose.node import Node

        sink = Node("collector", peer)
        sink.create_subscription("physpose_msgs/msg/HumanPose", "/ego_pose", poses.append)
        replay.executor.add_node(sink)
        replay.run()
        log = node.forecast_log or []
    run = _Run(
        np.array([ns_from_time(p.header.stamp) for p in poses]),
        np.stack([np.array(p.qpos) for p in poses]),
        np.stack([np.array(p.qvel) for p in poses]),
        np.stack([np.array(p.body_positions).reshape(-1, 3) for p in poses]),
        np.stack(
            [
                [
                    p.residual.force.x,
                    p.residual.force.y,
                    p.residual.force.z,
                    p.residual.torque.x,
                    p.residual.torque.y,
                    p.residual.torque.z,
                ]
                for p in poses
            ]
        ),
        np.array([bool(p.fail_safe) for p in poses]),
        np.array([bool(p.failing) for p in poses]),
    )
    run.forecasts = list(log)
    return run


def _pose_vectors(qpos: Array, qvel: Array) -> Array:
    from physpose.humanoid.features import POSE_DIMS, state_features

    h = nominal_humanoid()
    return np.array([state_features(h, q, v)[:POSE_DIMS] for q, v in zip(qpos, qvel, strict=True)])


def _corners(qpos: Array) -> Array:
    from physpose.humanoid.kinematics import foot_corner_positions

    return foot_corner_positions(nominal_humanoid(), qpos)


def _metrics(est: _Run, gt: _Run, physics: bool) -> dict[str, float]:
    from physpose.humanoid import metrics as M

    index = {int(s): i for i, s in enumerate(gt.stamps)}
    pairs = [(i, index[int(s)]) for i, s in enumerate(est.stamps) if int(s) in index]
    keep = [(i, j) for i, j in pairs if not gt.failing[j]]
    ei = np.array([i for i, _ in keep])
    gj = np.array([j for _, j in keep])
    fps = 30.0
    p = _pose_vectors(est.qpos[ei], est.qvel[ei])
    g = _pose_vectors(gt.qpos[gj], gt.qvel[gj])
    h = nominal_humanoid()
    joints = est.qpos[ei][:, h.actuator_qpos]
    corners = _corners(est.qpos[ei])
    down = est.bodies[ei, 2, 2] < 0.9  # the head (body 2) below the naive fail-safe's height
    fallen = _fallen(est.bodies[ei])
    minutes = max(len(ei), 1) / fps / 60.0
    out = {
        "frames": float(len(ei)),
        "E_pose": M.pose_error(p, g),
        "E_vel": M.velocity_error(p, g, 1 / fps),
        "A_accl": M.average_acceleration(joints, 1 / fps),
        "N_reset": float(est.fail_safe.sum()),
        "teleports_per_min": float(est.fail_safe[ei].sum()) / minutes,  # resets onto the estimate, per minute
        "falls": float(M.number_of_resets(down)),
        # falls judged apart from any fail-safe's trigger, per minute of sequence
        "falls_per_min": float(M.number_of_resets(fallen.astype(np.float64))) / minutes,
        "MPJPE": M.mpjpe(
            M.heading_centred(est.bodies[ei], est.qpos[ei, 3:7]), M.heading_centred(gt.bodies[gj], gt.qpos[gj, 3:7])
        ),
        "foot_sliding": M.foot_sliding(corners.reshape(len(ei), -1, 3)),
        "ground_penetration": M.ground_penetration(corners),
    }
    if physics:
        force = np.linalg.norm(est.residual[ei, :3], axis=1) / h.weight
        torque = np.linalg.norm(est.residual[ei, 3:], axis=1)
        out.update(
            force_mean=float(force.mean()),
            force_p95=float(np.percentile(force, 95)),
            force_max=float(force.max()),
            torque_mean=float(torque.mean()),
            torque_p95=float(np.percentile(torque, 95)),
            torque_max=float(torque.max()),
        )
    return out


def _fallen(bodies: Array) -> NDArray[np.bool_]:
    """Per frame: the body is on the floor, judged apart from any fail-safe's trigger: the pelvis below
    FALL_PELVIS_M, or a body other than the feet and hands (their bodies and the shins') within
    FALL_CONTACT_M of the floor."""
    from physpose.interfaces.bodies import HUMANOID_BODIES

    allowed = {
        "right_foot",
        "left_foot",
        "right_hand",
        "left_hand",
        "right_shin",
        "left_shin",
        "right_lower_arm",
        "left_lower_arm",
    }
    others = [i for i, n in enumerate(HUMANOID_BODIES) if n not in allowed]
    pelvis = bodies[:, HUMANOID_BODIES.index("pelvis"), 2] < FALL_PELVIS_M
    touching = (bodies[:, others, 2] < FALL_CONTACT_M).any(axis=1)
    return np.asarray(pelvis | touching)


def _constant(gt: _Run, qpos: Array) -> _Run:
    """One pose held at every stamp of the ground truth."""
    from physpose.humanoid.kinematics import body_positions

    h = nominal_humanoid()
    q = np.repeat(np.asarray(qpos, np.float64)[None], len(gt.stamps), axis=0)
    bodies = np.repeat(body_positions(h, q[:1]), len(q), axis=0)
    n = len(q)
    return _Run(gt.stamps, q, np.zeros((n, h.nv)), bodies, np.zeros((n, 6)), np.zeros(n, bool), np.zeros(n, bool))


def _head_bound_motions(split: str, data: str | None) -> list[Array]:
    """The split's ego motions as the data generator's ground truth moves (its physics pass), qpos each."""
    from physpose.egopose.sequences import EGO_SEQUENCES, build_motion
    from physpose.humanoid.expert import track
    from physpose.sim.generate import fit_length

    h = nominal_humanoid()
    return [track(None, fit_length(build_motion(s, data), h, s.seconds)).qpos for s in EGO_SEQUENCES[split]]


def _head_bound(o: EvalOptions, work: Path) -> Any:
    """The true-head regressor, fitted on the train split's ground-truth bodies, chosen on val's."""
    from physpose.egopose.head_bound import fit_head_bound

    cache = work / "head_bound_data.npz"
    if cache.is_file():
        with np.load(cache, allow_pickle=False) as f:
            train = [np.asarray(f[k]) for k in sorted(f.files) if k.startswith("train")]
            val = [np.asarray(f[k]) for k in sorted(f.files) if k.startswith("val")]
    else:
        _say(o, "simulating the train and val motions for the true-head bound")
        train, val = _head_bound_motions("train", o.data), _head_bound_motions("val", o.data)
        arrays = {f"train{i:03d}": q for i, q in enumerate(train)} | {f"val{i:03d}": q for i, q in enumerate(val)}
        np.savez(cache, allow_pickle=False, **arrays)
    bound, choice = fit_head_bound(nominal_humanoid(), train, val)
    _say(o, f"true-head bound: {choice}")
    return bound


def _from_head(gt: _Run, bound: Any) -> _Run:
    """The body regressed from the ground truth's own head trajectory, at its stamps."""
    from physpose.humanoid.kinematics import body_positions
    from physpose.humanoid.motion import finite_difference_qvel

    h = nominal_humanoid()
    q = bound.predict(gt.qpos)
    n = len(q)
    qvel = finite_difference_qvel(h.model, q, 1 / 30.0)
    return _Run(gt.stamps, q, qvel, body_positions(h, q), np.zeros((n, 6)), np.zeros(n, bool), np.zeros(n, bool))


def baseline_poses(models: Any) -> dict[str, Array]:
    """The trivial baselines' poses: the mean of the training set's poses (the motion database of the
    model, which holds the training split; hinges and root height averaged, the root upright at the mean
    tilt) and the humanoid's standing pose (its model's qpos0)."""
    from physpose.humanoid import quat

    h = nominal_humanoid()
    with np.load(models.folder / models.card.database, allow_pickle=False) as f:
        q = np.asarray(f["qpos"], np.float64)
    mean = q.mean(axis=0)
    tilts = np.stack([quat.mul(quat.yaw_quat(-float(quat.yaw(r))), r) for r in q[:, 3:7]])  # headings removed
    tilt = tilts.mean(axis=0)
    mean[:2], mean[3:7] = 0.0, tilt / np.linalg.norm(tilt)
    standing = np.asarray(h.model.qpos0, np.float64).copy()
    return {BASELINES[0]: mean, BASELINES[1]: standing}


def within_horizons(err: Array, fps: float = 30.0) -> list[float]:
    """A forecast's per-frame errors (from its first frame) averaged within each of HORIZONS_S (a forecast
    shorter than a horizon: over all of it)."""
    return [float(err[: min(round(hz * fps), len(err))].mean()) for hz in HORIZONS_S]


def _forecast_metrics(
    est: _Run, gt: _Run, models: Any, every: int, learned: bool = False
) -> dict[str, dict[str, float]]:
    """E_pose within each horizon for the node's forecasts, constant pose and the kinematic baseline on the same
    past; with `learned`, the card's learned forecaster's own (kinematic) forecast from that past too."""
    from physpose.humanoid.features import POSE_DIMS

    index = {int(s): i for i, s in enumerate(gt.stamps)}
    g_all = _pose_vectors(gt.qpos, gt.qvel)
    names = [
        "EgoPose forecast",
        *(["learned forecast, kinematic"] if learned else []),
        "constant pose",
        "kinematic recurrent",
    ]
    sums: dict[str, Array] = {k: np.zeros(len(HORIZONS_S)) for k in names}
    count = np.zeros(len(HORIZONS_S))
    resets, force, torque = 0, 0.0, 0.0
    weight = nominal_humanoid().weight
    for n, (stamp, forecast, past) in enumerate(est.forecasts):
        if n % every or int(stamp) not in index:
            continue
        j = index[int(stamp)]
        t = forecast.states.shape[0]
        if j + t >= len(g_all) or gt.failing[j : j + t + 1].any():
            continue
        truth = g_all[j + 1 : j + 1 + t]
        preds = {
            "EgoPose forecast": forecast.states[:, :POSE_DIMS],
            "constant pose": np.repeat(past[-1:, :POSE_DIMS], t, axis=0),
            "kinematic recurrent": models.kinematic_forecast(past, t)[:, :POSE_DIMS],
        }
        if learned:
            preds["learned forecast, kinematic"] = models.learned_forecast(past, t)[:, :POSE_DIMS]
        for name, pred in preds.items():
            err = np.linalg.norm(pred - truth, axis=1)
            sums[name] += within_horizons(err)
        count += 1
        resets += forecast.resets
        force += forecast.residual_force / weight
        torque += forecast.residual_torque
    out = {
        name: {f"{hz:.2f}s": float(v / max(c, 1)) for hz, v, c in zip(HORIZONS_S, s, count, strict=True)}
        | {"forecasts": float(count[0])}
        for name, s in sums.items()
    }
    if learned:  # the learned forecast followed physically: what its body took (its teleports, its residual)
        scored = max(float(count[0]), 1.0)
        out["EgoPose forecast"].update(resets=float(resets), force_mean=force / scored, torque_mean=torque / scored)
    return out


def evaluate(o: EvalOptions) -> dict[str, Any]:
    """Per sequence, model and seed: every variant's metrics and the forecasts'; plus, per run (a model and
    a render seed), means over the sequences, and their mean and spread over runs."""
    from physpose.egopose.models import EgoModels

    folders: list[str | None] = list(o.models) or [None]
    loaded = [EgoModels(f) for f in folders]  # PolicyError for a missing model, before anything is rendered
    tmp = None
    if o.work:
        work = Path(o.work)
        work.mkdir(parents=True, exist_ok=True)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="physpose-eval-ego-")
        work = Path(tmp.name)
    try:
        results: dict[str, Any] = {"sequences": {}}
        sequences = _sequences(o, work)  # a bad clip name or bag fails here, before the bound's fit
        bound = _head_bound(o, work) if o.head_bound else None
        for label, bag in sequences:
            gt = _ground_truth(bag)
            flow = _flow_bag(bag, work / f"{bag.stem}.flow.mcap")
            head = _head_motion(bag, flow)
            for m, (folder, models) in enumerate(zip(folders, loaded, strict=True)):
                run = f"{label}|model{m}" if len(folders) > 1 else label
                _say(o, f"evaluating {run}")
                row: dict[str, Any] = {}
                for name, params in VARIANTS.items():
                    key = FORECAST_ROWS.get(name)  # the variants whose forecasts are scored
                    tracked = params.get("mode") == "tracked"
                    forecasts = key is not None and (not tracked or models.has_forecaster)
                    est = _estimate(flow, folder, params, forecasts=forecasts)
                    row[name] = _metrics(est, gt, physics=params.get("mode") != "posereg")
                    if forecasts and key is not None:
                        learned = models.has_forecaster  # the node's forecasts are the learned forecaster's
                        row[key] = _forecast_metrics(est, gt, models, o.forecast_every, learned=learned)
                for name, pose in baseline_poses(models).items():
                    row[name] = _metrics(_constant(gt, pose), gt, physics=False)
                if bound is not None:
                    row[HEAD_BOUND] = _metrics(_from_head(gt, bound), gt, physics=False)
                row["ground truth"] = _metrics(gt, gt, physics=False)
                if head is not None:
                    row["head motion"] = head
                results["sequences"][run] = row
        results["summary"] = _summary(results["sequences"])
        results["models"] = [{"folder": str(m.folder), "sha256": m.card.sha256} for m in loaded]
        return results
    finally:
        if tmp is not None:
            tmp.cleanup()


def _summary(seqs: dict[str, Any]) -> dict[str, Any]:
    """Per run (render seed, and model when several): frame-weighted means over sequences; then mean and
    std over runs."""
    by_seed: dict[str, list[dict[str, Any]]] = {}
    for label, row in seqs.items():
        by_seed.setdefault(label.split("|", 1)[-1], []).append(row)
    per_seed: dict[str, dict[str, dict[str, float]]] = {}
    for seed, rows in by_seed.items():
        agg: dict[str, dict[str, float]] = {}
        for name in [*VARIANTS, *BASELINES, HEAD_BOUND, "ground truth"]:
            if name not in rows[0]:
                continue
            w = np.array([r[name]["frames"] for r in rows])
            keys = [k for k in rows[0][name] if k != "frames"]
            agg[name] = {k: float(np.average([r[name][k] for r in rows], weights=w)) for k in keys}
            for counted in ("N_reset", "falls"):
                agg[name][counted] = float(sum(r[name][counted] for r in rows))
        if all("head motion" in r for r in rows):  # per-sequence medians, weighted by their frames
            w = np.array([r["head motion"]["frames"] for r in rows])
            keys = [k for k in rows[0]["head motion"] if k not in ("frames", "no_motion_frames", "floor_frames")]
            agg["head motion"] = {k: float(np.average([r["head motion"][k] for r in rows], weights=w)) for k in keys}
        for key in FORECAST_ROWS.values():
            if not all(key in r for r in rows):
                continue
            for name in rows[0][key]:
                w = np.array([r[key][name]["forecasts"] for r in rows])
                keys = [k for k in rows[0][key][name] if k not in ("forecasts", "resets", "force_mean", "torque_mean")]
                agg[f"{key}: {name}"] = {
                    k: float(np.average([r[key][name][k] for r in rows], weights=np.maximum(w, 1e-9))) for k in keys
                }
                if "resets" in rows[0][key][name]:  # per forecast, over every forecast of the run
                    total, cells = max(w.sum(), 1), [r[key][name] for r in rows]
                    out = agg[f"{key}: {name}"]
                    out["resets_per_forecast"] = float(sum(c["resets"] for c in cells) / total)  # a count each
                    for k in ("force_mean", "torque_mean"):  # a mean over each sequence's forecasts
                        out[f"{k}_per_forecast"] = float(sum(c[k] * c["forecasts"] for c in cells) / total)
        per_seed[seed] = agg
    return spread_over_seeds(per_seed)


def markdown(results: dict[str, Any]) -> str:
    cell = MeanStd(results["summary"])
    n = cell.seeds

    lines = [
        f"Estimation ({len(results['sequences'])} sequence runs, {n} run(s) of model and render seed; "
        "mean ± std over runs):",
        "",
        "| method | E_pose | E_vel (/s) | A_accl (rad/s²) | N_reset | teleports/min | head below 0.9 m | falls/min "
        "| MPJPE (mm) | foot sliding (mm) | ground penetration (mm) | residual force mean / p95 / max (BW) "
        "| residual torque mean / p95 / max (N m) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name in [*VARIANTS, *BASELINES, HEAD_BOUND, "ground truth"]:
        if not cell.has(name, "E_pose"):
            continue
        forces = " / ".join(cell(name, k, ".3f") for k in ("force_mean", "force_p95", "force_max"))
        torques = " / ".join(cell(name, k, ".1f") for k in ("torque_mean", "torque_p95", "torque_max"))
        lines.append(
            f"| {name} | {cell(name, 'E_pose', '.3f')} | {cell(name, 'E_vel', '.3f')} | {cell(name, 'A_accl', '.2f')} "
            f"| {cell(name, 'N_reset', '.1f')} | {cell(name, 'teleports_per_min', '.1f')} "
            f"| {cell(name, 'falls', '.1f')} | {cell(name, 'falls_per_min', '.2f')} "
            f"| {cell(name, 'MPJPE', '.1f')} "
            f"| {cell(name, 'foot_sliding', '.2f')} "
            f"| {cell(name, 'ground_penetration', '.2f')} | {forces if cell.has(name, 'force_mean') else '-'} "
            f"| {torques if cell.has(name, 'torque_mean') else '-'} |"
        )
    if cell.has("head motion", "rotation_error_deg_s"):
        hm = "head motion"
        lines += [
            "",
            "The head camera's motion read from the flow by geometry (physpose.egopose.head_motion; medians over "
            "frames), against the truth; a guess of no motion is wrong by the true speeds:",
            "",
            "| rotation error (deg/s) | true angular speed (deg/s) | speed error (m/s) | true speed (m/s) "
            "| direction of travel error (deg) |",
            "|---|---|---|---|---|",
            f"| {cell(hm, 'rotation_error_deg_s', '.2f')} | {cell(hm, 'angular_speed_deg_s', '.1f')} "
            f"| {cell(hm, 'speed_error_m_s', '.3f')} | {cell(hm, 'speed_m_s', '.2f')} "
            f"| {cell(hm, 'direction_error_deg', '.1f')} |",
        ]
    titles = {
        "forecast": "Forecasting from the policy's estimate (the node's forecast: the learned forecaster followed "
        "physically, or with a card without one the policy's motion match continued)",
        "forecast tracked": "Forecasting from the tracked estimate (the learned forecaster, followed physically as "
        "the node publishes it; its kinematic forecast beside it)",
    }
    for key, title in titles.items():
        rows = [
            n
            for n in ("EgoPose forecast", "learned forecast, kinematic", "constant pose", "kinematic recurrent")
            if cell.has(f"{key}: {n}", "0.33s")
        ]
        if not rows:
            continue
        lines += [
            "",
            f"{title}, E_pose within each horizon:",
            "",
            "| method | " + " | ".join(f"{h:.2f} s" for h in HORIZONS_S) + " |",
            "|---|" + "---|" * len(HORIZONS_S),
        ]
        for name in rows:
            k = f"{key}: {name}"
            lines.append(f"| {name} | " + " | ".join(cell(k, f"{h:.2f}s", ".3f") for h in HORIZONS_S) + " |")
        k = f"{key}: EgoPose forecast"
        if cell.has(k, "resets_per_forecast"):
            lines.append(
                f"\nWhat the forecast's simulated body took, per forecast: {cell(k, 'resets_per_forecast', '.2f')} "
                f"teleports, residual force {cell(k, 'force_mean_per_forecast', '.3f')} BW and torque "
                f"{cell(k, 'torque_mean_per_forecast', '.1f')} N m (means over its steps)."
            )
    return "\n".join(lines)
