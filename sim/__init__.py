"""The MuJoCo world, closed-loop runner, rerun adapter and the ``uavtrack`` CLI."""

import os

# MuJoCo picks its GL backend when it is first imported; headless EGL unless told otherwise.
GL_CHOSEN_BY_USER = "MUJOCO_GL" in os.environ
os.environ.setdefault("MUJOCO_GL", "egl")
