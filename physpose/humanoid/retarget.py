"""Skeleton clips onto the humanoid's qpos: resampling, hinge angles, grounding, loops, blends, mirroring.

- Rotations are resampled with slerp, positions linearly (clips come at 16 to 120 Hz).
- MuJoCo composes a body's three hinges (x, y, z, in XML order) about the rotated frame: intrinsic
  "XYZ" Euler angles; one-hinge joints take the twist about their axis. Angles are unwrapped in time.
- Grounding: one vertical shift puts the clip's lowest frames on the floor, then a smoothed per-frame
  correction puts frames whose lowest point is within 3 cm of the floor onto it (clips hover by 1-3 cm,
  which left the expert's residual to carry the whole weight) and lifts any remaining penetration.
- Looping clips do not close (the last frame differs from the first); the jump is spread as a
  zero-mean ramp over the cycle, and each new cycle is shifted by the cycle's displacement (turning
  clips also accumulate their heading, straight ones do not: that would walk in circles).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation, Slerp

from physpose.humanoid import quat
from physpose.humanoid.kinematics import lowest_points
from physpose.humanoid.loaders import RawClip
from physpose.humanoid.model import BODY_NAMES, Humanoid
from physpose.humanoid.motion import Motion, finite_difference_qvel

__all__ = [
    "TURN_THRESHOLD_DEG",
    "concatenate",
    "heading",
    "loop",
    "mirror",
    "resample",
    "retarget",
]

CONTACT_BAND = 0.03  # m: a lowest point this close to the floor is taken as touching it
TURN_THRESHOLD_DEG = 20.0  # a cycle that changes heading by more than this is a turn, and accumulates it


def heading(quat_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """Yaw (rad) of rows of root quaternions (`physpose.humanoid.quat.yaw`), always 1-D."""
    return np.atleast_1d(quat.yaw(np.atleast_2d(quat_wxyz)))


def _resample_raw(clip: RawClip, fps: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t_out = np.arange(0.0, clip.times[-1] + 1e-9, 1.0 / fps)
    root = np.stack([np.interp(t_out, clip.times, clip.root_pos[:, i]) for i in range(3)], axis=1)
    rot = np.empty((len(t_out), clip.local_rot.shape[1], 4))
    for j in range(clip.local_rot.shape[1]):
        rot[:, j] = quat.from_rotation(Slerp(clip.times, quat.to_rotation(clip.local_rot[:, j]))(t_out))
    return root, rot


def retarget(
    clip: RawClip, humanoid: Humanoid, *, fps: float = 30.0, clamp: bool = True, ground: bool = True
) -> Motion:
    """The clip as humanoid qpos/qvel at `fps`; info records the joint-range clamping and grounding shift."""
    root, rot = _resample_raw(clip, fps)
    n = root.shape[0]
    m = humanoid.model
    qpos = np.zeros((n, m.nq))
    # The clips' legs are the nominal model's; scale the root path with the subject's legs.
    qpos[:, :3] = root * humanoid.size.scale * humanoid.size.leg_scale
    qpos[:, 3:7] = rot[:, 0] * np.sign(rot[:, 0, :1] + 1e-12)
    body_index = {b: i for i, b in enumerate(BODY_NAMES)}
    for b in range(1, m.nbody):
        name = m.body(b).name
        if name not in body_index or m.body_jntnum[b] == 0 or m.jnt_type[m.body_jntadr[b]] != 3:
            continue
        first, count = int(m.body_jntadr[b]), int(m.body_jntnum[b])
        r = quat.to_rotation(rot[:, body_index[name]])
        adr = m.jnt_qposadr[first]
        if count == 3:
            qpos[:, adr : adr + 3] = np.unwrap(r.as_euler("XYZ"), axis=0)
        else:
            axis = m.jnt_axis[first]
            q = quat.from_rotation(r)
            angle = 2.0 * np.arctan2(q[:, 1:] @ axis, q[:, 0])
            qpos[:, adr] = np.unwrap(angle)
    info: dict[str, float] = {}
    hinge = humanoid.actuator_qpos
    lo, hi = humanoid.jnt_range[:, 0], humanoid.jnt_range[:, 1]
    over = np.maximum(qpos[:, hinge] - hi, lo - qpos[:, hinge])
    info["max_range_excess_deg"] = float(np.degrees(max(0.0, over.max())))
    if clamp:
        qpos[:, hinge] = np.clip(qpos[:, hinge], lo, hi)
    if ground:
        low = lowest_points(humanoid, qpos)
        shift = -float(np.percentile(low, 5))
        low = low + shift
        # Near the floor (within CONTACT_BAND) a frame is a contact frame: put it on the floor; frames
        # higher up are flight and keep their height. Smoothed so grounding adds no jitter.
        corr = np.where(low < CONTACT_BAND, -low, 0.0)
        if n > 3:
            corr = gaussian_filter1d(corr, 1.5)
        corr += np.maximum(0.0, -(low + corr))
        qpos[:, 2] += shift + corr
        info["ground_shift_m"] = shift
        info["ground_correction_max_m"] = float(np.abs(corr).max())
    qvel = finite_difference_qvel(m, qpos, 1.0 / fps)
    kind = clip.name.removeprefix("humanoid3d_")
    return Motion(clip.name, fps, qpos, qvel, loop=clip.loop, kind=kind, info=info)


def resample(motion: Motion, humanoid: Humanoid, fps: float) -> Motion:
    """A motion at another frame rate (slerp for the root rotation, linear for angles and positions)."""
    t_in = np.arange(motion.num_frames) / motion.fps
    t_out = np.arange(0.0, t_in[-1] + 1e-9, 1.0 / fps)
    qpos = np.empty((len(t_out), motion.qpos.shape[1]))
    for i in range(motion.qpos.shape[1]):
        qpos[:, i] = np.interp(t_out, t_in, motion.qpos[:, i])
    qpos[:, 3:7] = quat.from_rotation(Slerp(t_in, quat.to_rotation(motion.qpos[:, 3:7]))(t_out))
    return replace(motion, fps=fps, qpos=qpos, qvel=finite_difference_qvel(humanoid.model, qpos, 1.0 / fps))


def _rotate_about_z(qpos: NDArray[np.float64], yaw: float, pivot: NDArray[np.float64]) -> NDArray[np.float64]:
    out = qpos.copy()
    rz = Rotation.from_euler("z", [yaw])
    out[:, :3] = rz.apply(qpos[:, :3] - pivot) + pivot
    out[:, 3:7] = quat.from_rotation(rz * quat.to_rotation(qpos[:, 3:7]))
    return out


def loop(motion: Motion, humanoid: Humanoid, cycles: int) -> Motion:
    """`cycles` repetitions of a looping clip whose last frame is the next cycle's first."""
    q = motion.qpos.copy()
    n = q.shape[0]
    if n < 3 or cycles < 1:
        raise ValueError(f"{motion.name}: cannot loop {n} frames {cycles} times")
    ramp = (np.arange(n) / (n - 1) - 0.5)[:, None]
    hinge = humanoid.actuator_qpos
    q[:, hinge] -= ramp * (q[-1, hinge] - q[0, hinge])
    q[:, 2] -= ramp[:, 0] * (q[-1, 2] - q[0, 2])
    yaw = heading(q[[0, -1], 3:7])
    turn = float(quat.wrap_angle(yaw[1] - yaw[0]))
    if abs(np.degrees(turn)) <= TURN_THRESHOLD_DEG:
        corr = Rotation.from_euler("z", -ramp * turn)
        q[:, 3:7] = quat.from_rotation(corr * quat.to_rotation(q[:, 3:7]))
        turn = 0.0
    pieces = [q]
    for _ in range(cycles - 1):
        prev = pieces[-1]
        nxt = _rotate_about_z(q, turn, q[0, :3]) if turn else q.copy()
        nxt[:, :2] += prev[-1, :2] - nxt[0, :2]
        if turn:  # the new cycle starts where and how the last one ended
            yaw_gap = float(quat.wrap_angle(heading(prev[-1:, 3:7])[0] - heading(nxt[:1, 3:7])[0]))
            nxt = _rotate_about_z(nxt, yaw_gap, nxt[0, :3])
        pieces.append(nxt[1:])
    qpos = np.concatenate(pieces)
    qvel = finite_difference_qvel(humanoid.model, qpos, motion.dt)
    return replace(motion, name=f"{motion.name}x{cycles}", qpos=qpos, qvel=qvel, loop=False)


def _smoothstep(x: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(x * x * (3 - 2 * x))


def concatenate(motions: list[Motion], humanoid: Humanoid, blend_s: float = 0.5) -> Motion:
    """One long sequence: each clip is turned and moved to continue the previous one, cross-faded over blend_s."""
    if not motions:
        raise ValueError("nothing to concatenate")
    fps = motions[0].fps
    if any(abs(mo.fps - fps) > 1e-9 for mo in motions):
        raise ValueError("resample the clips to one frame rate first")
    out = motions[0].qpos.copy()
    for mo in motions[1:]:
        b = round(blend_s * fps)
        b = max(1, min(b, out.shape[0] - 1, mo.num_frames - 1))
        anchor = out[-b]
        nxt = mo.qpos.copy()
        yaw = float(heading(anchor[None, 3:7])[0] - heading(nxt[:1, 3:7])[0])
        nxt = _rotate_about_z(nxt, yaw, nxt[0, :3])
        nxt[:, :2] += anchor[:2] - nxt[0, :2]
        w = _smoothstep((np.arange(b) + 1) / (b + 1))[:, None]
        tail, head = out[-b:], nxt[:b]
        mixed = (1 - w) * tail + w * head
        for k in range(b):
            ends = quat.to_rotation(np.stack([tail[k, 3:7], head[k, 3:7]]))
            mixed[k, 3:7] = quat.from_rotation(Slerp([0.0, 1.0], ends)([w[k, 0]]))[0]
        out = np.concatenate([out[:-b], mixed, nxt[b:]])
    name = "+".join(mo.name for mo in motions)
    qvel = finite_difference_qvel(humanoid.model, out, 1.0 / fps)
    return Motion(name, fps, out, qvel, loop=False, kind="sequence")


def mirror(motion: Motion, humanoid: Humanoid) -> Motion:
    """The left-right mirror image (reflection y -> -y): swap sides, negate x and z hinge angles."""
    m = humanoid.model
    q = motion.qpos.copy()
    out = q.copy()
    out[:, 1] = -q[:, 1]
    out[:, 3:7] = q[:, 3:7] * np.array([1.0, -1.0, 1.0, -1.0])
    for j in range(1, m.njnt):
        name = m.joint(j).name
        other = name.replace("right_", "@").replace("left_", "right_").replace("@", "left_")
        src = m.jnt_qposadr[m.joint(other).id]
        sign = -1.0 if name.endswith(("_x", "_z")) else 1.0
        out[:, m.jnt_qposadr[j]] = sign * q[:, src]
    qvel = finite_difference_qvel(m, out, motion.dt)
    return replace(motion, name=f"{motion.name}_mirror", qpos=out, qvel=qvel)
