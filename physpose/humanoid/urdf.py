"""The humanoid as a URDF, for robot_state_publisher and RViz (REP-155's `/humans/bodies/<id>/urdf`).

Written from the compiled MuJoCo model, so it is the simulated body exactly: one URDF link per MuJoCo
body, one revolute joint per hinge (a body with several hinges gets a massless link between each, in
MuJoCo's order, so that joint angles compose as they do in the simulation), the root a free-floating
link whose pose comes from the root transform on /tf. Visuals are the collision geometry (capsules as
cylinders with spheres at their ends, as URDF has no capsule). Link and joint names carry the body id
(`body_<id>` is the root, REP-155's frame; `<body>_<id>`, `<joint>_<id>` the others) so that several
people can share one TF tree.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

import mujoco
import numpy as np
from numpy.typing import NDArray

__all__ = ["joint_name", "link_name", "root_link", "urdf"]

_EFFORT, _VELOCITY = 500.0, 20.0  # URDF requires limits on revolute joints; nominal, not used by RViz


def root_link(body_id: str) -> str:
    """REP-155's frame of a body: `body_<id>` (the pelvis)."""
    return f"body_{body_id}"


def link_name(body: str, body_id: str, root: str = "pelvis") -> str:
    return root_link(body_id) if body == root else f"{body}_{body_id}"


def joint_name(joint: str, body_id: str) -> str:
    return f"{joint}_{body_id}"


def _rpy(quat_wxyz: NDArray[np.float64]) -> tuple[float, float, float]:
    w, x, y, z = (float(v) for v in quat_wxyz)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return float(roll), float(pitch), float(yaw)


def _origin(pos: NDArray[np.float64], quat: NDArray[np.float64] | None = None) -> str:
    xyz = " ".join(f"{v:.6g}" for v in pos)
    rpy = " ".join(f"{v:.6g}" for v in (_rpy(quat) if quat is not None else (0.0, 0.0, 0.0)))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _visuals(model: mujoco.MjModel, body: int) -> list[str]:
    out = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body:
            continue
        kind, size = int(model.geom_type[g]), model.geom_size[g]
        pos, quat = model.geom_pos[g], model.geom_quat[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            shapes = [(pos, None, f'<sphere radius="{size[0]:.6g}"/>')]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:  # a cylinder along the geom's z and two end spheres
            axis = np.zeros(3)
            mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, size[1]]), quat)
            shapes = [
                (pos, quat, f'<cylinder radius="{size[0]:.6g}" length="{2 * size[1]:.6g}"/>'),
                (pos + axis, None, f'<sphere radius="{size[0]:.6g}"/>'),
                (pos - axis, None, f'<sphere radius="{size[0]:.6g}"/>'),
            ]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            shapes = [(pos, quat, f'<box size="{2 * size[0]:.6g} {2 * size[1]:.6g} {2 * size[2]:.6g}"/>')]
        else:
            continue
        for p, q, geometry in shapes:
            out.append(
                f"    <visual>{_origin(p, q)}<geometry>{geometry}</geometry>"
                f'<material name="body"><color rgba="0.8 0.6 0.4 1"/></material></visual>'
            )
    return out


def urdf(model: mujoco.MjModel, body_id: str, name: str = "physpose_humanoid") -> str:
    """The URDF text of a compiled humanoid model (hinges and one free root joint) for body `body_id`."""
    root = model.body(1).name
    links: list[str] = []
    joints: list[str] = []

    def add_link(link: str, visuals: list[str], mass: float = 0.0) -> None:
        inertial = (
            (
                f'    <inertial><mass value="{mass:.6g}"/><inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" '
                f'iyz="0" izz="1e-3"/></inertial>'
            )
            if mass > 0
            else ""
        )
        body = "\n".join([*visuals, inertial] if inertial else visuals)
        tag = f"<link name={quoteattr(link)}"
        links.append(f"  {tag}>\n{body}\n  </link>" if body else f"  {tag}/>")

    for b in range(1, model.nbody):
        body = model.body(b).name
        child = link_name(body, body_id, root)
        add_link(child, _visuals(model, b), float(model.body_mass[b]))
        if b == 1:
            continue  # the root: its pose is the transform world -> body_<id> on /tf
        hinges = [j for j in range(model.njnt) if model.jnt_bodyid[j] == b]
        if any(model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE for j in hinges):
            raise ValueError(f"body {body}: only hinge joints below the root can be written as URDF")
        if any(np.abs(model.jnt_pos[j]).max() > 1e-9 for j in hinges):
            raise ValueError(f"body {body}: hinges off the body's origin are not supported")
        parent = link_name(model.body(int(model.body_parentid[b])).name, body_id, root)
        offset = _origin(model.body_pos[b], model.body_quat[b])
        if not hinges:
            fixed = quoteattr(joint_name(body + "_fixed", body_id))
            joints.append(
                f'  <joint name={fixed} type="fixed"><parent link={quoteattr(parent)}/>'
                f"<child link={quoteattr(child)}/>{offset}</joint>"
            )
            continue
        for i, j in enumerate(hinges):
            last = i == len(hinges) - 1
            target = child if last else f"{child}_{model.joint(j).name}_link"
            if not last:
                add_link(target, [])
            lo, hi = model.jnt_range[j] if model.jnt_limited[j] else (-np.pi, np.pi)
            axis = " ".join(f"{v:.6g}" for v in model.jnt_axis[j])
            joints.append(
                f'  <joint name={quoteattr(joint_name(model.joint(j).name, body_id))} type="revolute">'
                f"<parent link={quoteattr(parent)}/><child link={quoteattr(target)}/>"
                f'{offset if i == 0 else _origin(np.zeros(3))}<axis xyz="{axis}"/>'
                f'<limit lower="{lo:.6g}" upper="{hi:.6g}" effort="{_EFFORT}" velocity="{_VELOCITY}"/></joint>'
            )
            parent = target
    return "\n".join(
        [f'<?xml version="1.0"?>\n<robot name={quoteattr(f"{name}_{body_id}")}>', *links, *joints, "</robot>\n"]
    )
