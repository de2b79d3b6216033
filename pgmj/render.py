"""Offscreen rendering: choice of the GL backend.

dm_control reads ``MUJOCO_GL`` once, when ``dm_control._render`` is first
imported, so the choice must be made before anything imports it.
"""

import os
import sys


def choose_gl_backend() -> str | None:
    """Default ``MUJOCO_GL`` to ``egl`` on a headless Linux machine.

    A value the user set is respected. Returns the backend in force, or None
    when the platform's own default (GLFW with a display) applies.
    """
    if "MUJOCO_GL" in os.environ:
        return os.environ["MUJOCO_GL"]
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if sys.platform.startswith("linux") and headless:
        os.environ["MUJOCO_GL"] = "egl"
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        return "egl"
    return None
