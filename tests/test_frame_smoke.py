"""Headless rendering works on a CPU-only machine (EGL through Mesa's llvmpipe by default)."""

import os
import subprocess
import sys

import numpy as np
import pytest

from pgmj import tasks


def test_physics_render_headless_is_not_blank():
    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
    env.reset()
    frame = env.physics.render(240, 320, camera_id=0)
    assert frame.shape == (240, 320, 3)
    assert frame.std() > 5, "the frame is blank"
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20


PROBE = """
import os, sys
before = dict(os.environ)
import pgmj
print("import", dict(os.environ) == before, "mujoco" in sys.modules)
env = pgmj.load("cartpole", "balance")
env.reset()
print("frame", env.physics.render(32, 32).std() > 1, os.environ["MUJOCO_GL"])
"""


def test_egl_is_chosen_at_the_first_render_without_a_display_not_at_import():
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        pytest.skip("a display is present: the platform's GLFW default applies")
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    result = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["import", "True", "False", "frame", "True", "egl"], result.stdout
    assert "GLFW" not in result.stderr and "DISPLAY" not in result.stderr, result.stderr


def test_a_backend_the_user_chose_is_respected(monkeypatch):
    from pgmj.rendering.backend import choose_gl_backend
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.delenv("DISPLAY", raising=False)
    assert choose_gl_backend() == "egl"
