"""The scene builds, renders, is reproducible from its seed, and projections land where MuJoCo draws."""

from __future__ import annotations

import mujoco
import numpy as np

from physpose.humanoid.motion import Motion
from physpose.sim.cameras import PinholeCamera, camera_extrinsics, project
from physpose.sim.render import SceneRenderer
from physpose.sim.world import EGO_CAMERA, build_scene

GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)


def test_scene_randomized_from_seed_and_renders(walk: Motion) -> None:
    path = walk.qpos[:, :2]
    a = build_scene(np.random.default_rng(5), path)
    b = build_scene(np.random.default_rng(5), path)
    c = build_scene(np.random.default_rng(6), path)
    assert a.cameras == b.cameras and a.boxes == b.boxes
    assert a.cameras != c.cameras
    assert np.array_equal(a.model.tex_data, b.model.tex_data)
    assert not np.array_equal(a.model.tex_data, c.model.tex_data) or not np.array_equal(
        a.model.mat_rgba, c.model.mat_rgba
    )
    # The room holds the path, boxes keep off it, the camera is inside the walls.
    x0, x1, y0, _y1 = a.room
    assert x0 < path[:, 0].min() - 2 and x1 > path[:, 0].max() + 2 and y0 < path[:, 1].min() - 2
    for bx, by, _half in a.boxes:
        assert np.min(np.hypot(path[:, 0] - bx, path[:, 1] - by)) > 1.0
    with SceneRenderer(a) as ra, SceneRenderer(b) as rb:
        ra.set_state(walk.qpos[30])
        rb.set_state(walk.qpos[30])
        for cam in (EGO_CAMERA, "cam0"):
            img = ra.render(cam)
            assert img.shape == (240, 320, 3) and img.dtype == np.uint8
            assert img.std() > 10  # textures and lighting, not a blank frame
            # MuJoCo's software renderer is deterministic: same seed and state, same pixels; twice too.
            assert np.array_equal(img, rb.render(cam))
            assert np.array_equal(img, ra.render(cam))
        ra.set_state(walk.qpos[60])
        assert not np.array_equal(ra.render("cam0"), rb.render("cam0"))


def _add_markers(scene_seed: int, walk: Motion) -> tuple[SceneRenderer, list[tuple[str, np.ndarray]]]:
    """The scene with small marker spheres at known points in front of each camera."""
    from dataclasses import replace

    scene = build_scene(np.random.default_rng(scene_seed), walk.qpos[:, :2])
    r0 = SceneRenderer(scene)
    r0.set_state(walk.qpos[0])
    markers = []
    for cam in (EGO_CAMERA, "cam0"):
        cid = r0.camera_id(cam)
        ext = camera_extrinsics(r0.data, cid)
        inv = np.linalg.inv(ext)
        for i, (x, y, z) in enumerate([(0.3, -0.2, 2.5), (-0.6, 0.25, 3.0), (0.05, 0.1, 1.8)]):
            world = inv[:3, :3] @ np.array([x, y, z]) + inv[:3, 3]
            g = scene.spec.worldbody.add_geom()
            g.name, g.type, g.size, g.pos = f"marker_{cam}_{i}", mujoco.mjtGeom.mjGEOM_SPHERE, [0.025 * z, 0, 0], world
            g.contype = g.conaffinity = 0
            markers.append((cam, world))
    r0.close()
    return SceneRenderer(replace(scene, model=scene.spec.compile())), markers


def test_projection_matches_render(walk: Motion) -> None:
    r, markers = _add_markers(2, walk)
    with r:
        r.set_state(walk.qpos[0])
        for i, (cam, world) in enumerate(markers):
            cid = r.camera_id(cam)
            pin = PinholeCamera.from_model(r.model, cam, 320, 240)
            seg = r.segmentation(cid)
            gid = r.model.geom(f"marker_{cam}_{i % 3}").id
            mask = (seg[..., 0] == gid) & (seg[..., 1] == GEOM)
            assert mask.sum() > 10, f"marker {i} not drawn in {cam}"
            v, u = np.nonzero(mask)
            uv, z = project(world, camera_extrinsics(r.data, cid), pin.k)
            assert z[0] > 1.0
            # A small sphere's silhouette centre is its centre's projection to well under a pixel.
            assert abs(u.mean() - uv[0, 0]) < 0.4 and abs(v.mean() - uv[0, 1]) < 0.4, (cam, u.mean(), v.mean(), uv)


def test_projected_sites_land_on_the_body(walk: Motion) -> None:
    scene = build_scene(np.random.default_rng(4), walk.qpos[:, :2])
    names = [scene.model.site(i).name for i in range(scene.model.nsite)]
    sites = [
        i
        for i, n in enumerate(names)
        if n.startswith("kp_") and n not in ("kp_head_top", "kp_right_toe", "kp_left_toe")
    ]
    humanoid_geoms = {g for g in range(scene.model.ngeom) if scene.model.geom_bodyid[g] > 0}
    hits = total = 0
    with SceneRenderer(scene) as r:
        pin = PinholeCamera.from_model(scene.model, "cam0", 320, 240)
        for k in (0, 40, 80):
            r.set_state(walk.qpos[k])
            seg = r.segmentation("cam0")
            uv, z = project(r.data.site_xpos[sites], camera_extrinsics(r.data, r.camera_id("cam0")), pin.k)
            for (u, v), depth in zip(uv, z, strict=True):
                if depth <= 0 or not (0 <= u < 319.5 and 0 <= v < 239.5):
                    continue
                total += 1
                obj, kind = seg[round(v), round(u)]
                hits += int(kind == GEOM and obj in humanoid_geoms)
    assert total >= 30
    assert hits / total > 0.9, f"{hits}/{total} projected sites on the humanoid"


def test_intrinsics_follow_fovy() -> None:
    cam = PinholeCamera("c", 320, 240, 90.0)
    assert np.isclose(cam.f, 120.0) and np.allclose(cam.k[:2, 2], [159.5, 119.5])
    cal = cam.calibration()
    assert cal.width == 320 and np.allclose(cal.k, cam.k) and np.allclose(cal.d, 0)
