"""Looking at poses: MP4 videos and PNG contact sheets of bags, and Rerun logging for 3D viewing.

Importing it quiets PyOpenGL's "No OpenGL_accelerate module loaded" (an INFO line that `import mujoco` with
MUJOCO_GL=egl logs, of no use to a viewer's user): import this package before mujoco."""

import logging

logging.getLogger("OpenGL.acceleratesupport").setLevel(logging.WARNING)
