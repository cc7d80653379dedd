"""The humanoid MJCF: loads in mujoco, has the skeleton's mass and joints, stands, scales."""

from __future__ import annotations

import mujoco
import numpy as np

from physpose.humanoid.control import Action, Controller
from physpose.humanoid.model import BODY_NAMES, BodySize, Humanoid, model_dir


def test_model_mass_dofs_and_rates() -> None:
    h = Humanoid()
    m = h.model
    assert 60.0 <= h.mass <= 75.0
    assert (m.nq, m.nv, m.nu) == (35, 34, 28)
    assert all(m.body(n).id > 0 for n in BODY_NAMES)
    # the one body list (physpose.interfaces.bodies) is the MJCF's own order
    assert [m.body(i).name for i in range(1, m.nbody)] == list(BODY_NAMES)
    assert abs(1 / m.opt.timestep - 450) < 1e-6 and h.substeps == 15
    assert abs(h.control_dt - 1 / 30) < 1e-9
    assert m.camera("egocentric").bodyid[0] == m.body("head").id
    assert len(h.site_ids) >= 15
    # the robot file alone compiles too (scene kept apart)
    assert mujoco.MjModel.from_xml_path(str(model_dir() / "humanoid.xml")).nbody == 16


def test_stands_on_the_floor() -> None:
    h = Humanoid()
    q0 = h.model.qpos0.copy()
    h.reset(q0)
    assert abs(h.foot_corners()[..., 2].min()) < 1e-6  # the default pose rests on the floor
    c = Controller(h)
    for _ in range(60):  # 2 s holding the default pose with the servos, no residual force
        c.step(Action(targets=h.joint_qpos(q0)))
    assert h.data.qpos[2] > 0.85
    assert h.foot_corners()[..., 2].min() > -0.005  # at most 5 mm into the floor
    assert np.abs(h.data.qpos[:2]).max() < 0.05


def test_body_size_fits_height_and_mass() -> None:
    h = Humanoid(BodySize(height=1.80, mass=72.0, leg_scale=1.1))
    d = h.data
    mujoco.mj_forward(h.model, d)
    top = d.site_xpos[h.model.site("kp_head_top").id, 2]
    assert abs(top - 1.80) < 0.01
    assert abs(h.mass - 72.0) < 1e-6
    assert abs(h.foot_corners()[..., 2].min()) < 1e-6
    nominal = Humanoid()
    ratio = abs(h.model.body("right_shin").pos[2]) / abs(nominal.model.body("right_shin").pos[2])
    assert abs(ratio - 1.1 * BodySize(height=1.80, leg_scale=1.1).scale) < 1e-9
