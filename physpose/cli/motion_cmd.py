"""`physpose motion`: list the motion clips, track them with the inverse-dynamics expert."""

from __future__ import annotations

import argparse

import numpy as np

from physpose.cli import CliError

__all__ = ["add_parser"]


def add_parser(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser("motion", help="motion clips: list, track with the physics expert")
    sub = parser.add_subparsers(dest="motion_command", metavar="SUBCOMMAND")
    ls = sub.add_parser("list", help="clips with duration, fps, type and split")
    ls.add_argument("--data", help="data folder (default $PHYSPOSE_DATA or ../shared/data)")
    ls.add_argument("--split", choices=("train", "val", "test"), help="only this split")
    ls.set_defaults(func=_list)
    tr = sub.add_parser(
        "track", help="run the expert on a clip: tracking error, residual force and torque, resets and their causes"
    )
    tr.add_argument("clip", help="clip key, file stem or short name (walk, run, amp/walk), or 'all'")
    tr.add_argument("--data", help="data folder (default $PHYSPOSE_DATA or ../shared/data)")
    tr.add_argument("--seconds", type=float, default=10.0, help="seconds to track (looping clips are repeated)")
    tr.add_argument("--pd", default="position", choices=("position", "stable", "explicit"), help="PD variant")
    tr.add_argument("--markdown", action="store_true", help="print a markdown table row per clip")
    tr.add_argument("--force-bound", type=float, default=0.4, help="residual force bound, body weights")
    tr.add_argument("--torque-bound", type=float, default=100.0, help="residual torque bound, N m")
    tr.add_argument("--no-bound", action="store_true", help="unbounded residual: what the motion would need")
    tr.add_argument(
        "--residual-cost",
        type=float,
        default=1.0,
        help="the expert's price on the residual wrench against the same tracking error (default 1; "
        "10 or 30: the residual as a last resort, which shows what the controller alone can balance)",
    )
    tr.add_argument(
        "--tracker",
        default=None,
        metavar="DIR",
        help="a learned tracker (physpose train tracker: DIR/tracker.json) acts instead of the expert; its card "
        "sets the residual price and bound",
    )
    tr.set_defaults(func=_track)

    def usage(args: argparse.Namespace) -> int:
        parser.print_help()
        return 2

    parser.set_defaults(func=usage)


def _dataset(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from physpose.humanoid.dataset import MotionDataset
    from physpose.resources import data_dir

    try:
        return MotionDataset(data_dir(args.data))
    except FileNotFoundError as err:
        raise CliError(str(err)) from err


def _list(args: argparse.Namespace) -> int:
    ds = _dataset(args)
    clips = ds.clips if args.split is None else ds.split(args.split)
    print(f"{'clip':45s} {'format':9s} {'seconds':>8s} {'fps':>6s} {'frames':>7s} {'loop':>5s} {'type':15s} split")
    for c in clips:
        print(
            f"{c.key:45s} {c.format:9s} {c.duration:8.2f} {c.fps:6.1f} {c.num_frames:7d} "
            f"{'yes' if c.loop else 'no':>5s} {c.type:15s} {c.split}"
        )
    return 0


def _track(args: argparse.Namespace) -> int:
    from physpose.humanoid.control import ResidualBound
    from physpose.humanoid.env import Physics
    from physpose.humanoid.expert import ExpertSettings, track
    from physpose.humanoid.kinematics import foot_corner_positions
    from physpose.humanoid.metrics import foot_sliding, ground_penetration, mean_joint_error_deg, physics_report
    from physpose.humanoid.retarget import loop

    if args.force_bound <= 0 or args.torque_bound <= 0:
        raise CliError(f"the residual bounds must be positive (got {args.force_bound} BW, {args.torque_bound} N m)")
    if not args.residual_cost > 0:
        raise CliError(f"--residual-cost must be positive (got {args.residual_cost})")
    settings = ExpertSettings(residual_cost=args.residual_cost)
    policy = None
    if args.tracker is not None:
        from physpose.errors import ModelCardError, PolicyError
        from physpose.policies.tracker import TrackerPolicy

        try:
            policy = TrackerPolicy(args.tracker)
        except (ModelCardError, PolicyError) as err:
            raise CliError(str(err)) from err
        settings = policy.expert_settings
    bound = ResidualBound.none() if args.no_bound else ResidualBound(args.force_bound, args.torque_bound)
    if policy is not None and policy.card.base == "expert" and not args.no_bound:
        bound = policy.card.bound  # what it was trained with
    ds = _dataset(args)
    try:
        infos = ds.clips if args.clip == "all" else [ds.find(args.clip)]
    except KeyError as err:
        raise CliError(str(err.args[0])) from err
    if args.markdown:
        print(
            "| clip | type | s | joint error (deg) | residual force mean / p95 / max (BW) "
            "| residual torque mean / p95 / max (N m) | bound cut (% steps) | resets (causes) | teleports/min "
            "| jump (m) | physically valid (%) | foot sliding (mm) | ground penetration (mm) | ms/step |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for info in infos:
        physics = Physics(bound=bound, mode=args.pd)
        h = physics.humanoid
        mo = ds.motion(info.key, h)
        if mo.loop and mo.duration < args.seconds:
            mo = loop(mo, h, int(np.ceil(args.seconds / max(mo.duration, 1e-3))))
        n = min(mo.num_frames, round(args.seconds * mo.fps) + 1)
        r = track(physics, mo.window(0, n), settings=settings, policy=policy)
        joint_err = mean_joint_error_deg(h.joint_qpos(r.qpos), h.joint_qpos(r.ref_qpos))
        force = np.linalg.norm(r.residuals[:, :3], axis=1) / h.weight
        torque = np.linalg.norm(r.residuals[:, 3:], axis=1)
        f = f"{force.mean():.3f} / {np.percentile(force, 95):.3f} / {force.max():.3f}"
        t = f"{torque.mean():.1f} / {np.percentile(torque, 95):.1f} / {torque.max():.1f}"
        cut = 100.0 * float(r.saturated.mean()) if r.saturated.size else 0.0
        tele = np.zeros(len(r.qpos), dtype=bool)
        tele[r.reset_frames] = True
        per_frame = np.vstack([np.zeros((1, 6)), r.residuals])  # the step into each frame (none into the first)
        rep = physics_report(per_frame, tele, fps=mo.fps, weight=h.weight, jumps_m=np.asarray(r.jumps_m))
        corners = foot_corner_positions(h, r.qpos)
        fs = foot_sliding(corners.reshape(len(r.qpos), -1, 3))
        gp = ground_penetration(corners)
        jump = "-" if not r.jumps_m else f"{rep['jump_mean_m']:.2f}"
        causes = ", ".join(f"{c} {r.reset_causes.count(c)}" for c in sorted(set(r.reset_causes)))
        seconds = (n - 1) / mo.fps
        if args.markdown:
            print(
                f"| {info.key} | {info.type} | {seconds:.1f} | {joint_err:.2f} | {f} | {t} | {cut:.1f} | "
                f"{r.falls}{f' ({causes})' if causes else ''} | {rep['teleports_per_min']:.1f} | {jump} "
                f"| {100 * rep['valid_share']:.1f} | {fs:.1f} | {gp:.1f} | {r.ms_per_step:.2f} |",
                flush=True,
            )
        else:
            print(
                f"{info.key}: {seconds:.1f} s, joint error {joint_err:.2f} deg; residual force {f} BW, torque {t} "
                f"N m (mean / p95 / max), bound cut {cut:.1f} % of steps; resets {r.falls}"
                f"{f' ({causes})' if causes else ''}, {rep['teleports_per_min']:.1f} per minute (jump {jump} m); "
                f"physically valid {100 * rep['valid_share']:.1f} % of frames; foot sliding {fs:.1f} mm, ground "
                f"penetration {gp:.1f} mm; {r.ms_per_step:.2f} ms per control step "
                f"({r.ms_per_step_sim:.2f} of it simulation)",
                flush=True,
            )
    return 0
