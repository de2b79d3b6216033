"""Offscreen rendering: backend choice, the reusable renderer, coexistence with dm_control, clean exit."""

import os
import subprocess
import sys
import textwrap

import mujoco
import numpy as np
import pytest

import pgmj  # noqa: F401
from pgmj import tasks
from pgmj.rendering import backend as gl_backend
from pgmj.rendering.ghost import BicycleGhost
from pgmj.rendering import renderer as render
from pgmj.checks.video import PinholeCamera


@pytest.fixture(autouse=True)
def gl_environment_restored():
    """The backend tests change MUJOCO_GL and PYOPENGL_PLATFORM; monkeypatch.delenv of an unset name restores nothing."""
    saved = {name: os.environ.get(name) for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    yield
    for name, value in saved.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value


@pytest.fixture
def cartpole():
    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
    env.reset()
    return env.physics


def _run_python(code: str, env_overrides=None, timeout=120):
    env = {k: v for k, v in dict(os.environ, **(env_overrides or {})).items() if v is not None}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env=env, timeout=timeout)


def test_choose_gl_backend_respects_a_user_mujoco_gl(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    assert gl_backend.choose_gl_backend() == "osmesa"
    assert os.environ["MUJOCO_GL"] == "osmesa" and os.environ["PYOPENGL_PLATFORM"] == "osmesa"


def test_choose_gl_backend_falls_back_to_osmesa_with_a_message_when_egl_fails(monkeypatch, capsys):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setattr(gl_backend, "egl_problem", lambda: "eglInitialize failed")
    monkeypatch.setattr(gl_backend, "osmesa_problem", lambda: None)
    monkeypatch.setattr(gl_backend, "_BACKEND_PROBLEM", None)
    assert gl_backend.choose_gl_backend() == "osmesa"
    message = capsys.readouterr().err
    assert "eglInitialize failed" in message and "OSMesa" in message and "MUJOCO_GL" in message
    assert os.environ["PYOPENGL_PLATFORM"] == "osmesa"


def test_no_backend_gives_one_error_naming_mujoco_gl_and_the_packages(monkeypatch, cartpole):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setattr(gl_backend, "egl_problem", lambda: "libEGL.so.1 is not installed")
    monkeypatch.setattr(gl_backend, "osmesa_problem", lambda: "libOSMesa is not installed (apt-get install libosmesa6)")
    monkeypatch.setattr(gl_backend, "_BACKEND_PROBLEM", None)
    assert gl_backend.choose_gl_backend() == "disabled"
    with pytest.raises(render.RenderingUnavailableError) as error:
        render.Renderer(cartpole.model.ptr, 64, 48)
    message = str(error.value)
    assert "MUJOCO_GL" in message and "libosmesa6" in message and "libegl1" in message
    assert "\n" not in message


def test_egl_probe_succeeds_on_this_machine():
    # EGL through Mesa's llvmpipe is on the machine image (docs/REFERENCE.md)
    assert gl_backend.egl_problem() is None


def test_mujoco_egl_device_id_out_of_range_is_reported(monkeypatch):
    monkeypatch.setenv("MUJOCO_EGL_DEVICE_ID", "99")
    assert "MUJOCO_EGL_DEVICE_ID=99" in gl_backend.egl_problem()


def test_fast_and_quality_presets_draw_the_pole_and_differ(cartpole):
    frames = {}
    for preset in ("fast", "quality"):
        with render.Renderer(cartpole.model.ptr, 160, 120, preset) as renderer:
            frames[preset] = renderer.render(cartpole.data.ptr, "fixed")
    for frame in frames.values():
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
        r, g, b = (frame[..., i].astype(int) for i in range(3))
        assert ((np.minimum(r, g) - b) > 60).sum() > 8  # the yellow pole (24 px long here) is there
    # the quality preset keeps the floor's reflection and the shadows
    assert np.abs(frames["fast"].astype(int) - frames["quality"]).max() > 30


def test_renderer_reuses_its_scene_and_returns_new_arrays(cartpole):
    with render.Renderer(cartpole.model.ptr, 64, 48) as renderer:
        first = renderer.render(cartpole.data.ptr, "fixed")
        cartpole.data.qpos[1] = 0.5
        mujoco.mj_forward(cartpole.model.ptr, cartpole.data.ptr)
        second = renderer.render(cartpole.data.ptr, "fixed")
    assert first is not second and np.any(first != second)


def test_renderer_rejects_bad_arguments_with_one_sentence(cartpole):
    with pytest.raises(ValueError, match="unknown render preset"):
        render.Renderer(cartpole.model.ptr, 64, 48, preset="cinematic")
    with pytest.raises(ValueError, match="width and height"):
        render.Renderer(cartpole.model.ptr, 0, 48)
    with render.Renderer(cartpole.model.ptr, 64, 48) as renderer:
        with pytest.raises(ValueError, match="no camera 'nope'.*fixed"):
            renderer.render(cartpole.data.ptr, "nope")


def test_pgmj_renderer_leaves_dm_control_rendering_intact(cartpole):
    before = cartpole.render(48, 64, camera_id="fixed")
    renderer = render.Renderer(cartpole.model.ptr, 64, 48, "fast")
    renderer.render(cartpole.data.ptr, "fixed")
    during = cartpole.render(48, 64, camera_id="fixed")
    renderer.close()
    after = cartpole.render(48, 64, camera_id="fixed")
    np.testing.assert_array_equal(before, during)
    np.testing.assert_array_equal(before, after)


def test_no_egl_traceback_at_exit_with_several_renderers():
    result = _run_python("""
        import mujoco, pgmj
        from pgmj import tasks
        from pgmj.rendering import renderer as render
        envs = [tasks.load("cartpole", "balance") for _ in range(2)]
        for env in envs:
            env.reset()
            env.physics.render(32, 32)
        renderers = [render.Renderer(envs[0].physics.model.ptr, 32, 32, p) for p in ("fast", "quality", "fast")]
        for r in renderers:
            r.render(envs[0].physics.data.ptr)
        renderers[1].close()
        for env in envs:
            env.physics.render(32, 32)
        print("rendered")
    """)
    assert result.returncode == 0, result.stderr
    assert "rendered" in result.stdout
    assert "Traceback" not in result.stderr and "EGL_BAD" not in result.stderr, result.stderr


def test_user_platform_default_without_a_display_gives_the_one_clear_error():
    result = _run_python("""
        import pgmj
        from pgmj import tasks
        from pgmj.rendering import renderer as render
        env = tasks.load("cartpole", "balance"); env.reset()
        try:
            render.Renderer(env.physics.model.ptr, 32, 32)
        except render.RenderingUnavailableError as error:
            print("ERROR", error)
    """, env_overrides={"MUJOCO_GL": "glfw", "DISPLAY": None})
    assert result.returncode == 0, result.stderr
    assert "ERROR" in result.stdout and "MUJOCO_GL='glfw'" in result.stdout, result.stdout


def test_import_order_mujoco_before_pgmj_still_renders_headless():
    result = _run_python("""
        import mujoco
        import pgmj
        from pgmj import tasks
        from pgmj.rendering import renderer as render
        env = tasks.load("cartpole", "balance"); env.reset()
        frame = render.Renderer(env.physics.model.ptr, 32, 32).render(env.physics.data.ptr, "fixed")
        print("mean", frame.mean())
    """, env_overrides={"MUJOCO_GL": None, "PYOPENGL_PLATFORM": None, "DISPLAY": None})
    assert result.returncode == 0, result.stderr
    assert float(result.stdout.split()[-1]) > 1.0  # a drawn frame, not a black one


def test_bicycle_ghost_is_drawn_at_its_predicted_pose():
    env = tasks.load("f1tenth", "drive")
    env.reset()
    physics = env.physics
    predicted = np.array([[2.0, 1.0, 0.5]])  # the ghost away from the car, at (2, 1)
    ghost = BicycleGhost(predicted, ghost_rgba=(1.0, 0.0, 1.0, 0.6))
    width, height = 320, 240
    with render.Renderer(physics.model.ptr, width, height) as renderer:
        plain = renderer.render(physics.data.ptr, "top_down")
        drawn = renderer.render(physics.data.ptr, "top_down", decorate=ghost.decorator(0, (0.0, 0.0, 0.0)))
    camera = PinholeCamera(physics.model.ptr, "top_down", width, height)
    col, row = camera.project(np.array([[2.0 + 0.1651 * np.cos(0.5), 1.0 + 0.1651 * np.sin(0.5), 0.12]]))[0]
    pixel, plain_pixel = drawn[int(row), int(col)].astype(int), plain[int(row), int(col)].astype(int)
    assert pixel[0] > pixel[1] + 40 and pixel[2] > pixel[1] + 40, pixel  # magenta-tinted floor
    # without the ghost the same pixel is plain floor: the tint is the ghost's, drawn where the bicycle predicts
    assert not (plain_pixel[0] > plain_pixel[1] + 40 and plain_pixel[2] > plain_pixel[1] + 40), plain_pixel
    assert np.abs(pixel - plain_pixel).sum() > 40, (pixel, plain_pixel)
    assert np.abs(drawn.astype(int) - plain).sum(axis=2).astype(bool).sum() > 20


def test_without_any_egl_device_pgmj_video_fails_with_one_clear_line_or_falls_back_to_osmesa(tmp_path):
    # libglvnd with no vendor file finds no EGL device: a machine without EGL, for real
    out = tmp_path / "x.mp4"
    result = subprocess.run([sys.executable, "-m", "pgmj.cli", "video", "--task", "cartpole/balance",
                             "--width", "32", "--height", "32", "--max-steps", "2", "--out", str(out)],
                            capture_output=True, text=True, timeout=120,
                            env={k: v for k, v in dict(os.environ, __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent.json")
                                 .items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "DISPLAY")})
    if gl_backend.osmesa_problem() is None:  # libosmesa6 installed: the fallback renders, and says so
        assert result.returncode == 0, result.stderr
        assert "using OSMesa" in result.stderr and out.is_file()
    else:
        assert result.returncode == 2
        lines = [line for line in result.stderr.splitlines() if line.strip()]
        assert len(lines) == 1, result.stderr
        assert "MUJOCO_GL" in lines[0] and "libosmesa6" in lines[0] and "libegl1" in lines[0]
        assert not out.exists()


@pytest.mark.skipif(gl_backend.osmesa_problem() is not None, reason="libosmesa6 is not installed")
def test_osmesa_backend_renders_and_exits_cleanly_with_dm_control_contexts():
    result = _run_python("""
        import pgmj
        from pgmj import tasks
        from pgmj.rendering import renderer as render
        envs = [tasks.load("cartpole", "balance") for _ in range(2)]
        for env in envs:
            env.reset()
            env.physics.render(32, 32)
        frame = render.Renderer(envs[0].physics.model.ptr, 64, 48).render(envs[0].physics.data.ptr, "fixed")
        print("mean", frame.mean())
    """, env_overrides={"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": None})
    assert result.returncode == 0, result.stderr
    assert float(result.stdout.split()[-1]) > 1.0
    assert "Traceback" not in result.stderr, result.stderr


def test_ghost_draws_the_kinematic_path_as_a_line_beside_the_single_track_ghost_and_keeps_the_box_when_full():
    import mujoco
    env = tasks.load("f1tenth", "drive")
    model = env.physics.model.ptr
    n = 2000
    t = np.linspace(0, 1, n)
    single_track = np.c_[t, 0.1 * t, np.zeros(n)]
    kinematic = np.c_[t, 0.2 * t, np.zeros(n)]

    def drawn(ghost, room):
        scene = mujoco.MjvScene(model, maxgeom=room)
        for frame in range(n):
            decorate = ghost.decorator(frame, single_track[frame])
        decorate(scene)
        return scene

    alone = drawn(BicycleGhost(single_track), 2000)
    both = drawn(BicycleGhost(single_track, kinematic=kinematic), 2000)
    line = mujoco.mjtGeom.mjGEOM_LINE
    kinematic_rgba = np.array(BicycleGhost.kinematic_rgba, dtype=np.float32)
    lines = [g for g in both.geoms[:both.ngeom] if g.type == line and np.allclose(g.rgba, kinematic_rgba)]
    assert both.ngeom - alone.ngeom == len(lines) and 250 < len(lines) <= 300  # the KS path, at most 300 segments
    # a scene with room for only a few decorations still holds the ghost car (drawn first)
    tight = drawn(BicycleGhost(single_track, kinematic=kinematic), 3)
    assert tight.geoms[0].type == mujoco.mjtGeom.mjGEOM_BOX
