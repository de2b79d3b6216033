"""Headless rendering works on a CPU-only machine (EGL through Mesa's llvmpipe by default)."""

import os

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


def test_egl_is_the_default_without_a_display():
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        pytest.skip("a display is set, so pgmj need not choose EGL")
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", "import os, pgmj; print(os.environ['MUJOCO_GL'])"],
                         env=env, capture_output=True, text=True, check=True).stdout.strip()
    assert out == "egl"


def test_a_backend_the_user_chose_is_respected(monkeypatch):
    from pgmj.render import choose_gl_backend
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.delenv("DISPLAY", raising=False)
    assert choose_gl_backend() == "egl"
