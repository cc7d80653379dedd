"""Offscreen rendering of a Scene's cameras with MuJoCo's renderer (EGL on the CPU here).

Shadows and reflections are off: on the software EGL renderer they cost more than the rest of a frame.
`MUJOCO_GL` must be chosen before mujoco creates its first GL context; `ensure_gl()` sets it to egl
when the user has not chosen, since without a display nothing else works on these machines.
"""

from __future__ import annotations

import os
import sys
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from physpose.errors import PhysposeError
from physpose.sim.world import Scene

__all__ = ["RenderError", "SceneRenderer", "ensure_gl", "make_renderer"]


class RenderError(PhysposeError, RuntimeError):
    """The offscreen renderer could not start (no GL backend) or a camera is unknown."""


def ensure_gl() -> str:
    """$MUJOCO_GL, set to egl when unset (effective only before mujoco's first import)."""
    return os.environ.setdefault("MUJOCO_GL", "egl")


def make_renderer(model: mujoco.MjModel, height: int, width: int) -> mujoco.Renderer:
    """mujoco.Renderer, on EGL when mujoco was imported before MUJOCO_GL was set and there is no display.

    mujoco reads MUJOCO_GL once, at import; a process that imported it first (another library, a test
    session) would get GLFW, which needs a display. The renderer looks the context class up when it is
    built, so lending it EGL's for that call is enough.
    """
    from mujoco.rendering.classic import gl_context

    chosen = str(getattr(gl_context, "_MUJOCO_GL", "egl"))
    if chosen or os.environ.get("DISPLAY") or sys.platform != "linux":
        return mujoco.Renderer(model, height=height, width=width)
    from mujoco.egl import GLContext

    previous = gl_context.GLContext
    gl_context.GLContext = GLContext
    try:
        return mujoco.Renderer(model, height=height, width=width)
    finally:
        gl_context.GLContext = previous


class SceneRenderer:
    """Renders the scene's cameras at the scene's size from a qpos of the humanoid."""

    def __init__(self, scene: Scene) -> None:
        ensure_gl()
        self.scene = scene
        self.model = scene.model
        self.data = mujoco.MjData(self.model)
        opts = scene.options
        try:
            self._renderer = make_renderer(self.model, opts.height, opts.width)
        except Exception as err:  # mujoco raises plain Exceptions for GL failures
            raise RenderError(
                f"cannot start MuJoCo's offscreen renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {err}; "
                "set MUJOCO_GL=egl before mujoco is first imported (importing physpose.sim first does that)"
            ) from err
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self._option = mujoco.MjvOption()
        self._segmenting = False
        self._last_camera: int | None = None
        # The first frame of a new GL context differs slightly (a few levels) from every later render of
        # the same state; drawing it once here makes render() a function of the state alone.
        self._draw(0 if self.model.ncam else -1)

    def camera_id(self, name: str) -> int:
        cid = int(mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, name))
        if cid < 0:
            raise RenderError(f"no camera {name!r} in the scene")
        return cid

    def set_state(self, qpos: NDArray[np.float64]) -> None:
        """Poses the render world (kinematics and cameras only: no physics here)."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def render(self, camera: str | int) -> NDArray[np.uint8]:
        """An RGB (H, W, 3) frame, top row first, of the current state."""
        self._set_segmentation(False)
        return np.asarray(self._draw(camera), dtype=np.uint8)

    def segmentation(self, camera: str | int) -> NDArray[np.int32]:
        """Per pixel (H, W, 2): object id and object type (mjtObj), -1 where nothing was drawn."""
        self._set_segmentation(True)
        return np.asarray(self._draw(camera), dtype=np.int32)

    def _set_segmentation(self, on: bool) -> None:
        if on != self._segmenting:
            if on:
                self._renderer.enable_segmentation_rendering()
            else:
                self._renderer.disable_segmentation_rendering()
            self._segmenting = on

    def _draw(self, camera: str | int) -> Any:
        cam = self.camera_id(camera) if isinstance(camera, str) else camera
        self._renderer.update_scene(self.data, camera=cam, scene_option=self._option)
        if cam != self._last_camera:
            # mjv_updateScene lays out the infinite floor around the camera of the previous update: after
            # a camera switch, a second update makes the frame independent of which camera came before.
            self._renderer.update_scene(self.data, camera=cam, scene_option=self._option)
            self._last_camera = cam
        return self._renderer.render()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
