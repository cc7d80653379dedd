"""The rendered world: the project's humanoid in a room with a textured floor, walls and boxes.

Randomized (from an injected numpy Generator, so a seed gives the same world) are the textures and
colours of floor, walls and boxes, the lights, and the placement of the third-person cameras. The room
is sized around the path the motion's root will take, boxes stand away from that path (they are scenery
without collision: the physics runs on the humanoid's own model, which the expert was tuned on), and
each third-person camera is fixed (a calibrated camera) and aims at the path with a field of view wide
enough to keep the whole path in view.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.humanoid.model import BodySize, build_spec

__all__ = ["EGO_CAMERA", "CameraPlacement", "Scene", "SceneOptions", "build_scene"]

Array = NDArray[np.float64]

EGO_CAMERA = "egocentric"  # the head camera of models/humanoid/humanoid.xml


@dataclass(frozen=True)
class SceneOptions:
    width: int = 320
    height: int = 240
    third_cameras: int = 1
    boxes: tuple[int, int] = (3, 7)  # how many boxes, inclusive range
    margin: float = 2.5  # free floor between the path and the walls (m)
    wall_height: float = 3.0


@dataclass(frozen=True)
class CameraPlacement:
    """A fixed third-person camera: position, point it looks at, vertical field of view (degrees)."""

    name: str
    pos: tuple[float, float, float]
    target: tuple[float, float, float]
    fovy: float

    def xyaxes(self) -> tuple[float, ...]:
        """MuJoCo's camera x and y axes for looking from pos at target with the world's z up."""
        fwd = np.subtract(self.target, self.pos)
        fwd /= np.linalg.norm(fwd)
        x = np.cross(fwd, [0.0, 0.0, 1.0])
        x /= np.linalg.norm(x)
        y = np.cross(x, fwd)
        return (*x.tolist(), *y.tolist())


@dataclass
class Scene:
    """The compiled render world and what was randomized in it."""

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    options: SceneOptions
    cameras: list[CameraPlacement]
    room: tuple[float, float, float, float]  # x_min, x_max, y_min, y_max
    boxes: list[tuple[float, float, float]] = field(default_factory=list)  # x, y, half size

    @property
    def third_names(self) -> list[str]:
        return [c.name for c in self.cameras]


def _colour(rng: np.random.Generator, lo: float = 0.1, hi: float = 0.9) -> list[float]:
    return [float(v) for v in rng.uniform(lo, hi, 3)]


def _texture(spec: mujoco.MjSpec, rng: np.random.Generator, name: str, kinds: tuple[str, ...]) -> None:
    tex = spec.add_texture()
    tex.name = name
    tex.type = mujoco.mjtTexture.mjTEXTURE_2D
    kind = str(rng.choice(kinds))
    tex.builtin = {
        "checker": mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        "gradient": mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        "flat": mujoco.mjtBuiltin.mjBUILTIN_FLAT,
    }[kind]
    tex.width = tex.height = 256
    tex.rgb1 = _colour(rng)
    tex.rgb2 = _colour(rng)
    tex.mark = mujoco.mjtMark.mjMARK_RANDOM if rng.random() < 0.5 else mujoco.mjtMark.mjMARK_EDGE
    tex.markrgb = _colour(rng)
    tex.random = float(rng.uniform(0.0, 0.05))
    mat = spec.add_material()
    mat.name = name
    mat.textures = [""] + [name] + [""] * 8  # slot 1 is mjTEXROLE_RGB
    repeat = float(rng.uniform(0.5, 3.0))
    mat.texrepeat = [repeat, repeat]
    mat.texuniform = True
    mat.reflectance = 0.0
    mat.specular = float(rng.uniform(0.0, 0.3))


def _place_cameras(
    rng: np.random.Generator, center: Array, radius: float, options: SceneOptions
) -> list[CameraPlacement]:
    aspect = options.height / options.width
    cams = []
    start = rng.uniform(0.0, 2.0 * math.pi)
    for i in range(options.third_cameras):
        angle = start + 2.0 * math.pi * i / max(1, options.third_cameras) + rng.uniform(-0.3, 0.3)
        dist = radius + rng.uniform(2.5, 4.0)
        height = rng.uniform(1.3, 2.6)
        pos = (float(center[0] + dist * math.cos(angle)), float(center[1] + dist * math.sin(angle)), float(height))
        target = (
            float(center[0] + rng.uniform(-0.3, 0.3)),
            float(center[1] + rng.uniform(-0.3, 0.3)),
            float(rng.uniform(0.7, 1.0)),
        )
        # Wide enough for the path's width at the target and a standing person at the nearest point.
        half_h = max((radius + 0.8) / dist * aspect, 1.1 / max(dist - radius, 1.0))
        fovy = float(np.clip(math.degrees(2.0 * math.atan(half_h)), 30.0, 100.0))
        cams.append(CameraPlacement(f"cam{i}", pos, target, fovy))
    return cams


def build_scene(
    rng: np.random.Generator,
    path_xy: Array,
    options: SceneOptions | None = None,
    size: BodySize | None = None,
) -> Scene:
    """The world around the root path `path_xy` (T, 2), randomized from `rng`."""
    opts = options or SceneOptions()
    spec = build_spec(size, scene=True)
    spec.visual.quality.shadowsize = 0
    spec.visual.global_.offwidth = max(opts.width, 640)
    spec.visual.global_.offheight = max(opts.height, 480)
    spec.visual.headlight.ambient = [float(rng.uniform(0.15, 0.4))] * 3
    spec.visual.headlight.diffuse = [float(rng.uniform(0.2, 0.5))] * 3
    path = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    lo, hi = path.min(axis=0), path.max(axis=0)
    center = (lo + hi) / 2.0
    radius = float(np.linalg.norm(hi - lo) / 2.0)
    cameras = _place_cameras(rng, center, radius, opts)
    # The room holds the path, its margin and every camera.
    extent = np.vstack([lo - opts.margin, hi + opts.margin, *[np.array(c.pos[:2]) for c in cameras]])
    x0, y0 = extent.min(axis=0) - 0.5
    x1, y1 = extent.max(axis=0) + 0.5

    for name, kinds in (("floor_tex", ("checker", "checker", "flat")), ("wall_tex", ("gradient", "flat", "checker"))):
        _texture(spec, rng, name, kinds)
    for i in range(3):
        _texture(spec, rng, f"box_tex{i}", ("checker", "gradient", "flat"))
    spec.geom("floor").material = "floor_tex"
    spec.geom("floor").size = [0.0, 0.0, 0.1]

    world = spec.worldbody
    t, h = 0.1, opts.wall_height
    walls = {
        "wall_n": ([(x0 + x1) / 2, y1 + t, h / 2], [(x1 - x0) / 2 + t, t, h / 2]),
        "wall_s": ([(x0 + x1) / 2, y0 - t, h / 2], [(x1 - x0) / 2 + t, t, h / 2]),
        "wall_e": ([x1 + t, (y0 + y1) / 2, h / 2], [t, (y1 - y0) / 2 + t, h / 2]),
        "wall_w": ([x0 - t, (y0 + y1) / 2, h / 2], [t, (y1 - y0) / 2 + t, h / 2]),
    }
    for name, (pos, halfsize) in walls.items():
        g = world.add_geom()
        g.name, g.type, g.pos, g.size = name, mujoco.mjtGeom.mjGEOM_BOX, pos, halfsize
        g.material, g.contype, g.conaffinity = "wall_tex", 0, 0

    boxes: list[tuple[float, float, float]] = []
    wanted = int(rng.integers(opts.boxes[0], opts.boxes[1] + 1))
    tries = 0
    while len(boxes) < wanted and tries < 500:
        tries += 1
        half = float(rng.uniform(0.15, 0.5))
        x, y = rng.uniform(x0 + half, x1 - half), rng.uniform(y0 + half, y1 - half)
        if np.min(np.linalg.norm(path - [x, y], axis=1)) < 1.0 + half * 1.5:
            continue  # the humanoid walks through scenery that does not collide: keep it off the path
        if any(math.hypot(x - c.pos[0], y - c.pos[1]) < 1.0 + half for c in cameras):
            continue
        if any(math.hypot(x - bx, y - by) < half + bh + 0.1 for bx, by, bh in boxes):
            continue
        g = world.add_geom()
        g.name, g.type = f"box{len(boxes)}", mujoco.mjtGeom.mjGEOM_BOX
        g.pos, g.size = [x, y, half], [half, half * rng.uniform(0.6, 1.4), half]
        g.quat = [math.cos(a := rng.uniform(0, math.pi) / 2), 0.0, 0.0, math.sin(a)]
        g.material, g.contype, g.conaffinity = f"box_tex{int(rng.integers(3))}", 0, 0
        boxes.append((float(x), float(y), half))

    # Clothing and skin: upper body, legs and bare parts get their own random colours.
    skin = (np.array([0.85, 0.65, 0.5]) * rng.uniform(0.45, 1.1)).clip(0, 1).tolist()
    shirt, trousers = _colour(rng, 0.05, 0.95), _colour(rng, 0.05, 0.8)
    for g in spec.geoms:
        name = g.name
        if name in ("head", "neck", "right_hand", "left_hand", "right_lower_arm", "left_lower_arm"):
            g.rgba = [*skin, 1.0]
        elif "thigh" in name or "shin" in name or name == "pelvis":
            g.rgba = [*trousers, 1.0]
        elif name in ("waist", "chest", "shoulders", "right_upper_arm", "left_upper_arm"):
            g.rgba = [*shirt, 1.0]

    sun = spec.light("sun")
    sun.dir = [float(rng.uniform(-0.4, 0.4)), float(rng.uniform(-0.4, 0.4)), -1.0]
    sun.diffuse = [float(rng.uniform(0.3, 0.7))] * 3
    sun.castshadow = False
    for i in range(int(rng.integers(1, 3))):
        light = world.add_light()
        light.name = f"lamp{i}"
        light.pos = [rng.uniform(x0, x1), rng.uniform(y0, y1), h - 0.2]
        light.dir = [0.0, 0.0, -1.0]
        light.diffuse = (rng.uniform(0.2, 0.5) * rng.uniform(0.8, 1.0, 3)).tolist()
        light.castshadow = False
        light.attenuation = [1.0, 0.0, 0.0]

    for cam in cameras:
        c = world.add_camera()
        c.name, c.pos, c.fovy = cam.name, list(cam.pos), cam.fovy
        c.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
        c.alt.xyaxes = list(cam.xyaxes())
    model = spec.compile()
    return Scene(spec, model, opts, cameras, (float(x0), float(x1), float(y0), float(y1)), boxes)
