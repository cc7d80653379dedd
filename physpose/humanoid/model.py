"""The humanoid MJCF (models/humanoid/) loaded through `mujoco.MjSpec`, with body-size fitting.

Body size is applied by editing the spec in code (not by templating XML): a uniform scale from the
subject's height, extra factors for arm and leg length, and the total mass. Everything else (joint
order, names, gains) comes from the XML, which stays the single source of truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.interfaces.bodies import HUMANOID_BODIES
from physpose.resources import share_dir

__all__ = [
    "BODY_NAMES",
    "END_EFFECTORS",
    "FOOT_GEOMS",
    "NOMINAL_HEIGHT",
    "BodySize",
    "Humanoid",
    "build_spec",
    "model_dir",
]

BODY_NAMES = HUMANOID_BODIES  # the bodies in HumanPose order (physpose.interfaces.bodies)
END_EFFECTORS: tuple[str, ...] = ("head", "right_hand", "left_hand", "right_foot", "left_foot")
FOOT_GEOMS: tuple[str, ...] = ("right_foot", "left_foot")

_ARM = {"right_lower_arm", "right_hand", "left_lower_arm", "left_hand"}  # bodies whose offset is arm length
_ARM_GEOMS = {"right_upper_arm", "right_lower_arm", "left_upper_arm", "left_lower_arm"}
_LEG = {"right_shin", "right_foot", "left_shin", "left_foot"}
_LEG_GEOMS = {"right_thigh", "right_shin", "left_thigh", "left_shin"}
_LEG_LENGTH = 0.421546 + 0.40987  # hip to ankle of the nominal skeleton (m)
_NON_LEG_HEIGHT = 0.05 + 0.73  # sole to ankle, plus hip to head top (m)
NOMINAL_HEIGHT = _NON_LEG_HEIGHT + _LEG_LENGTH  # standing height of the unscaled model, about 1.61 m


def model_dir() -> Path:
    return share_dir() / "models" / "humanoid"


@dataclass(frozen=True)
class BodySize:
    """A subject's size: standing height (m), arm and leg length factors, total mass (kg)."""

    height: float = NOMINAL_HEIGHT
    arm_scale: float = 1.0
    leg_scale: float = 1.0
    mass: float | None = None  # None: the nominal 65 kg scaled with volume

    @property
    def scale(self) -> float:
        """The uniform factor that gives `height` once the legs carry their own factor."""
        return self.height / (_NON_LEG_HEIGHT + self.leg_scale * _LEG_LENGTH)


def build_spec(size: BodySize | None = None, *, scene: bool = True) -> mujoco.MjSpec:
    """The humanoid (on its floor when `scene`) as an editable spec, scaled to `size`."""
    path = model_dir() / ("scene.xml" if scene else "humanoid.xml")
    spec = mujoco.MjSpec.from_file(str(path))
    if size is None or size == BodySize():
        return spec
    s = size.scale
    for body in spec.bodies:
        if body.name == "world":
            continue
        f = s * (size.arm_scale if body.name in _ARM else size.leg_scale if body.name in _LEG else 1.0)
        body.pos = np.asarray(body.pos) * f
        if body.name == "pelvis":  # the root stands on the (scaled) legs
            body.pos = np.asarray(body.pos) + np.array([0.0, 0.0, s * (size.leg_scale - 1.0) * _LEG_LENGTH])
        for site in body.sites:
            site.pos = np.asarray(site.pos) * s
        for cam in body.cameras:
            cam.pos = np.asarray(cam.pos) * s
    volume_mass = 0.0
    for geom in spec.geoms:
        if geom.name == "floor":
            continue
        along = size.arm_scale if geom.name in _ARM_GEOMS else size.leg_scale if geom.name in _LEG_GEOMS else 1.0
        if not np.isnan(geom.fromto[0]):
            geom.fromto = np.asarray(geom.fromto) * s * np.array([1, 1, along, 1, 1, along])
        geom.pos = np.asarray(geom.pos) * s
        geom.size = np.asarray(geom.size) * s
        geom.mass = geom.mass * s**3 * along
        volume_mass += geom.mass
    if size.mass is not None:
        for geom in spec.geoms:
            if geom.name != "floor":
                geom.mass = geom.mass * size.mass / volume_mass
    return spec


@dataclass
class Humanoid:
    """A compiled humanoid with named accessors: the physics handle the other modules share."""

    size: BodySize = field(default_factory=BodySize)
    scene: bool = True

    def __post_init__(self) -> None:
        self.spec = build_spec(self.size, scene=self.scene)
        self.model: mujoco.MjModel = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.substeps = int(m.numeric("control_substeps").data[0])
        self.control_dt = m.opt.timestep * self.substeps
        self.hinge_names: tuple[str, ...] = tuple(m.joint(i).name for i in range(1, m.njnt))
        # Actuator i drives hinge actuator_trnid[i]: map through it rather than assume the order.
        self.actuator_dof = np.array([m.jnt_dofadr[m.actuator_trnid[i, 0]] for i in range(m.nu)])
        self.actuator_qpos = np.array([m.jnt_qposadr[m.actuator_trnid[i, 0]] for i in range(m.nu)])
        self.body_ids = np.array([m.body(n).id for n in BODY_NAMES])
        self.end_effector_ids = np.array([m.body(n).id for n in END_EFFECTORS])
        self.foot_geom_ids = np.array([m.geom(n).id for n in FOOT_GEOMS])
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        self._corner_offsets = signs[None] * m.geom_size[self.foot_geom_ids][:, None, :]  # (2, 8, 3), geom frames
        self.floor_id = m.geom("floor").id if self.scene else -1
        self.mass = float(m.body_subtreemass[1])
        self.weight = self.mass * float(np.linalg.norm(m.opt.gravity))
        self.jnt_range = np.array([m.jnt_range[m.actuator_trnid[i, 0]] for i in range(m.nu)])
        self.kp = m.actuator_gainprm[:, 0].copy()
        self.kd = -m.actuator_biasprm[:, 2].copy()

    @property
    def nq(self) -> int:
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @cached_property
    def site_ids(self) -> NDArray[np.int64]:
        """Keypoint sites (`kp_*`), in model order."""
        return np.array([i for i in range(self.model.nsite) if self.model.site(i).name.startswith("kp_")])

    def joint_qpos(self, qpos: NDArray[np.float64]) -> NDArray[np.float64]:
        """The hinge angles of a qpos (or of rows of qpos), in actuator order."""
        return np.asarray(qpos)[..., self.actuator_qpos]

    def reset(self, qpos: NDArray[np.float64], qvel: NDArray[np.float64] | None = None) -> None:
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = qpos
        d.qvel[:] = 0.0 if qvel is None else qvel
        mujoco.mj_forward(self.model, d)

    def foot_corners(self, data: mujoco.MjData | None = None) -> NDArray[np.float64]:
        """World positions of the 8 corners of each foot box, shape (2, 8, 3)."""
        d = self.data if data is None else data
        g = self.foot_geom_ids
        rot = d.geom_xmat[g].reshape(-1, 3, 3)
        return np.asarray(d.geom_xpos[g][:, None, :] + np.einsum("gcj,gij->gci", self._corner_offsets, rot))
