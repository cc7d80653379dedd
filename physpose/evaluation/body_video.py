"""`physpose eval body-video`: the body graph on a real video with a guessed calibration, per person followed.

The video goes frame by frame, in order and without dropping frames, through the keypoint estimator as the
main launch configures it (physpose.evaluation.tracking's settings: its person detector every 3rd
frame, BlazePose per person) and then through the body estimator as the body_pose node runs it
(physpose.simpoe.estimator.BodyEstimator: the kinematic fit, the SimPoE policy's refinement and control, one
simulated humanoid per person). The camera is guessed: a pinhole of the video's size with a horizontal field
of view, and a ground plane from a height and pitch (`physpose calibrate ground --height H --pitch P`) or from
a ground YAML. Nothing is known of the people, so what is reported is what the physics cost (issue 22's
numbers), per track: frames, seconds, the share of frames where the person was seen whole (at least
`WHOLE_SHARE` of the keypoints above the fit's confidence), teleports (resets onto the fit) in all and per
20 s, the residual root force's median / mean / p95 in body weights, and the stages' ms per frame.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["WHOLE_SHARE", "BodyVideoOptions", "evaluate_body_video", "markdown"]

WHOLE_SHARE = 0.8  # a frame sees the person whole when this share of the keypoints is confident
MIN_SECONDS = 2.0  # tracks shorter than this are counted apart, not tabled


@dataclass
class BodyVideoOptions:
    video: str | Path
    hfov_deg: float = 60.0
    height_m: float = 1.8
    pitch_deg: float = 10.0
    ground: str | Path | None = None  # a ground YAML instead of height and pitch
    fps: float | None = None  # the video's own rate unless given
    policy: str | None = "default"  # SimPoE model folder ("default": models/simpoe; None: the expert alone)
    max_frames: int | None = None
    tracker: str | None = None  # a learned tracker folder acting instead of the expert and SimPoE's control
    progress: Callable[[int, int], None] | None = field(default=None, repr=False)


def evaluate_body_video(o: BodyVideoOptions) -> dict[str, Any]:
    """Per-person physics costs of the body graph on `o.video` (see the module's doc)."""
    from physpose.calibration.ground import ground_from_height_pitch, read_ground
    from physpose.calibration.people import intrinsics_from_fov
    from physpose.camera.video_file import VideoFile
    from physpose.evaluation.tracking import TrackingOptions, main_launch_estimator
    from physpose.humanoid.model import Humanoid
    from physpose.simpoe.estimator import BodyEstimator, BodySettings

    video = VideoFile(o.video)
    width, height = video.width, video.height
    fps = o.fps or video.fps or 30.0
    total = video.frame_count
    cal = intrinsics_from_fov(width, height, o.hfov_deg)
    ground = read_ground(o.ground) if o.ground else ground_from_height_pitch(o.height_m, o.pitch_deg)
    keypoints = main_launch_estimator(TrackingOptions(video=str(o.video), gt=""))
    body = BodyEstimator(cal, ground, BodySettings(policy=o.policy, tracker=o.tracker))
    min_conf = body.settings.fit.min_confidence
    weight = Humanoid().weight
    names = keypoints.keypoint_names
    tracks: dict[int, dict[str, Any]] = {}
    t_kp = t_body = 0.0
    try:
        for index, rgb in enumerate(video.frames(o.max_frames)):
            stamp = round(index * 1e9 / fps)
            t0 = time.perf_counter()
            found = keypoints(rgb)
            t1 = time.perf_counter()
            people = {}
            for pid, kp in zip(found.track_ids.tolist(), found.keypoints, strict=True):
                kp = np.asarray(kp, np.float64)
                if (np.nan_to_num(kp[:, 2]) > 0).any() and np.isfinite(kp[:, :2]).all(axis=1).any():
                    people[int(pid)] = (kp, names)
            estimates = body.step(stamp, people) if people else {}
            t_body += time.perf_counter() - t1
            t_kp += t1 - t0
            for pid, e in estimates.items():
                t = tracks.setdefault(
                    pid, {"frames": 0, "whole": 0, "teleports": 0, "fail_safe": 0, "force_bw": [], "jumps": []}
                )
                t["frames"] += 1
                conf = np.nan_to_num(people[pid][0][:, 2])
                t["whole"] += int((conf > min_conf).mean() >= WHOLE_SHARE)
                t["teleports"] += int(e.failing or e.fail_safe)
                t["fail_safe"] += int(e.fail_safe)
                if e.failing or e.fail_safe:
                    t["jumps"].append(e.teleport_m)
                t["force_bw"].append(float(np.linalg.norm(e.residual[:3])) / weight)
            if o.progress is not None:
                o.progress(index + 1, total)
    finally:
        video.close()
        keypoints.close()
    frame = video.read
    if frame == 0:
        raise ValueError(f"{o.video}: no frames could be read")
    people_out = []
    short = 0
    for pid, t in sorted(tracks.items()):
        seconds = t["frames"] / fps
        if seconds < MIN_SECONDS:
            short += 1
            continue
        f = np.asarray(t["force_bw"])
        people_out.append(
            {
                "id": pid,
                "frames": t["frames"],
                "seconds": round(seconds, 2),
                "whole_share": round(t["whole"] / t["frames"], 3),
                "teleports": t["teleports"],
                "by_fail_safe": t["fail_safe"],
                "teleports_per_20s": round(t["teleports"] * 20.0 / seconds, 2),
                "jump_mean_m": round(float(np.mean(t["jumps"])), 3) if t["jumps"] else None,
                "force_median_bw": round(float(np.median(f)), 3),
                "force_mean_bw": round(float(f.mean()), 3),
                "force_p95_bw": round(float(np.percentile(f, 95)), 3),
            }
        )
    return {
        "video": str(o.video),
        "size": [width, height],
        "fps": fps,
        "frames": frame,
        "camera": {
            "hfov_deg": o.hfov_deg,
            "ground": str(o.ground) if o.ground else None,
            "height_m": round(ground.height_m, 3),
            "pitch_deg": round(ground.angles_deg()[1], 2),
        },
        "policy": o.policy,
        "people": people_out,
        "short_tracks": short,
        "ms_per_frame": {"keypoints": round(1e3 * t_kp / frame, 1), "body": round(1e3 * t_body / frame, 1)},
    }


def markdown(results: dict[str, Any]) -> str:
    """A row per person followed for at least MIN_SECONDS."""
    name = Path(results["video"]).name
    cam = results["camera"]
    lines = [
        f"{name}: {results['size'][0]}x{results['size'][1]}, {results['frames']} frames at {results['fps']:g} fps; "
        f"camera guessed: hfov {cam['hfov_deg']:g} deg, {cam['height_m']:g} m high, pitch {cam['pitch_deg']:g} deg; "
        f"policy {results['policy']}; keypoints {results['ms_per_frame']['keypoints']} ms/frame, body "
        f"{results['ms_per_frame']['body']} ms/frame; {results['short_tracks']} tracks under {MIN_SECONDS:g} s "
        "left out",
        "",
        "| person | s | seen whole | teleports (by the value fail-safe) | per 20 s | jump (m) "
        "| residual force median / mean / p95 (BW) |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in results["people"]:
        jump = "-" if p["jump_mean_m"] is None else f"{p['jump_mean_m']:.2f}"
        lines.append(
            f"| {p['id']} | {p['seconds']:.1f} | {100 * p['whole_share']:.0f} % | "
            f"{p['teleports']} ({p['by_fail_safe']}) | "
            f"{p['teleports_per_20s']:.1f} | {jump} | {p['force_median_bw']:.3f} / {p['force_mean_bw']:.3f} / "
            f"{p['force_p95_bw']:.3f} |"
        )
    return "\n".join(lines)
