"""Offscreen rendering: the GL backend, a reusable renderer, the bicycle ghost.

Importing this module does no work. The GL backend is chosen at the first
render by `pgmj.rendering.backend.ensure_gl_backend` (called by `Renderer` and by the
tasks' ``physics.render``); `Renderer` then picks MuJoCo's GLContext class from
``MUJOCO_GL``.

Backends, in order: a ``MUJOCO_GL`` the user set is used as it is (and
``MUJOCO_EGL_DEVICE_ID`` is passed through to MuJoCo's EGL device choice);
otherwise, on a headless Linux machine, EGL (a GPU, or Mesa's llvmpipe on the
CPU), then OSMesa (Debian's libosmesa6). When neither works, rendering is
disabled and `Renderer` raises `RenderingUnavailableError`, one sentence that
names MUJOCO_GL and the packages to install; everything that does not render
keeps working.

`Renderer` keeps one GL context, one MuJoCo render context and one scene for
all its frames, and has two presets: ``fast`` drops shadows, reflections, the
skybox, haze and multisampling; ``antialiased`` is ``fast`` with 4x
multisampling (for measurement-grade frames, see `pgmj.checks.video`);
``quality`` keeps the model's settings.
"""

import atexit
import contextlib
import dataclasses
import os
import sys
import weakref

import mujoco
import numpy as np

from pgmj.rendering import backend as gl_backend


class RenderingUnavailableError(RuntimeError):
    """No offscreen OpenGL backend works on this machine."""


def unavailable_message(detail: str) -> str:
    return (f"offscreen rendering is unavailable with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} ({detail}); "
            "install EGL (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) or OSMesa "
            "(apt-get install libosmesa6 and set MUJOCO_GL=osmesa)")


@dataclasses.dataclass(frozen=True)
class RenderPreset:
    """What a frame costs: each effect below is one more pass, or 4x the pixels, on llvmpipe."""

    shadows: bool
    reflections: bool
    skybox: bool
    haze: bool
    multisamples: int | None  # None: the model's <quality offsamples> (MuJoCo's default 4)


PRESETS = {
    "fast": RenderPreset(shadows=False, reflections=False, skybox=False, haze=False, multisamples=0),
    # fast plus 4x multisampling: edges keep their sub-pixel coverage, which the video check measures by
    "antialiased": RenderPreset(shadows=False, reflections=False, skybox=False, haze=False, multisamples=4),
    "quality": RenderPreset(shadows=True, reflections=True, skybox=True, haze=True, multisamples=None),
}

# Every live Renderer, freed at exit before any EGL display is terminated.
_LIVE_RENDERERS = weakref.WeakSet()
_EXIT_HOOK_REGISTERED = False


def _free_renderers_at_exit():
    for renderer in list(_LIVE_RENDERERS):
        renderer.close()


def _free_dm_control_contexts_before_thread_shutdown():
    """Frees dm_control's live GL contexts while their render threads still run.

    dm_control renders on an offloading thread and frees its contexts in
    atexit hooks, which run after Python has shut its thread pools down:
    each context then prints "cannot schedule new futures after shutdown"
    (seen with OSMesa). Freeing them first makes dm_control's hooks no-ops.
    They are found by a scan of the live objects, so only with those backends.
    """
    base = sys.modules.get("dm_control._render.base")
    # seen with dm_control's OSMesa and GLFW contexts; EGL's exit is clean, and the scan costs ~0.2 s
    if base is None or not any(f"dm_control._render.{name}" in sys.modules
                               for name in ("pyopengl.osmesa_renderer", "glfw_renderer")):
        return
    import gc
    context_class = base.ContextBase
    # type(), not isinstance(): isinstance reads __class__, which lazy modules and weak proxies answer oddly
    contexts = [obj for obj in gc.get_objects() if issubclass(type(obj), context_class)]
    for context in contexts:
        try:
            if not context.terminated:
                context._free_unconditionally()
        except Exception:  # a context past saving is released with the process
            pass


def _order_exit_hooks():
    """Frees pgmj's renderers first at exit, and never lets MuJoCo terminate the display early.

    dm_control's EGL module terminates its display in an atexit hook it
    registers at import, after its contexts are freed. mujoco.egl registers a
    second termination of the same display (Mesa returns one display per
    device) when its first context is made, which then runs *before*
    dm_control frees its contexts: each of them prints an EGL_BAD_DISPLAY
    traceback at exit. pgmj drops mujoco.egl's hook (dm_control's, or the end of
    the process, releases the display) and frees its own renderers first.
    """
    global _EXIT_HOOK_REGISTERED
    egl_module = sys.modules.get("mujoco.egl")
    if egl_module is not None and hasattr(egl_module, "_terminate_display"):
        atexit.unregister(egl_module._terminate_display)
    if not _EXIT_HOOK_REGISTERED:
        atexit.register(_free_renderers_at_exit)  # registered last: runs first
        _EXIT_HOOK_REGISTERED = True


def _register_thread_shutdown_hook():
    import concurrent.futures.thread  # noqa: F401  (its shutdown hook must be registered before ours)
    import threading
    if hasattr(threading, "_register_atexit"):  # these run before thread pools stop, last registered first
        threading._register_atexit(_free_dm_control_contexts_before_thread_shutdown)


gl_backend._ON_FIRST_ENSURE.append(_register_thread_shutdown_hook)


def _gl_context_class():
    """MuJoCo's GLContext class for the backend in force.

    Chosen from MUJOCO_GL now rather than taken from ``mujoco.GLContext``,
    which mujoco fixed when it was imported: a script that imported mujoco
    before pgmj would otherwise get GLFW on a headless machine.
    """
    backend = os.environ.get("MUJOCO_GL", "").lower()
    if backend == "egl":
        from mujoco.egl import GLContext
    elif backend == "osmesa":
        from mujoco.osmesa import GLContext
    else:
        GLContext = mujoco.GLContext
    return GLContext


@contextlib.contextmanager
def _current_egl_context_kept():
    """Restores the thread's current EGL context after the block.

    mujoco.egl's GLContext calls eglReleaseThread when it is made, which
    unbinds a dm_control context that is current on this thread; dm_control
    believes it still is and would then draw with no context (black frames).
    """
    if os.environ.get("MUJOCO_GL", "").lower() != "egl":
        yield
        return
    from mujoco.egl import egl_ext as EGL
    binding = (EGL.eglGetCurrentDisplay(), EGL.eglGetCurrentSurface(EGL.EGL_DRAW),
               EGL.eglGetCurrentSurface(EGL.EGL_READ), EGL.eglGetCurrentContext())
    try:
        yield
    finally:
        if binding[3]:
            EGL.eglMakeCurrent(*binding)


def check_available():
    """Chooses the backend if not yet chosen; raises RenderingUnavailableError at once when none works."""
    gl_backend.ensure_gl_backend()
    if os.environ.get("MUJOCO_GL", "").lower() in ("disable", "disabled", "off", "false", "0"):
        raise RenderingUnavailableError(unavailable_message(gl_backend._BACKEND_PROBLEM or "rendering is disabled"))


def _gl_context(width: int, height: int):
    check_available()
    try:
        with _current_egl_context_kept():
            context = _gl_context_class()(width, height)
    except Exception as error:  # ImportError, RuntimeError, GLError: all mean the same to the user
        raise RenderingUnavailableError(unavailable_message(f"{type(error).__name__}: {error}")) from None
    return context


def camera_id(model: mujoco.MjModel, camera) -> int:
    """A camera name or id -> its id in `model`; -1 is MuJoCo's free camera. Raises ValueError."""
    if isinstance(camera, str):
        found = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if found < 0:
            names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
            raise ValueError(f"the model has no camera {camera!r}; its cameras: {', '.join(names) or 'none'}")
        return found
    found = int(camera)
    if not -1 <= found < model.ncam:
        raise ValueError(f"camera id must be in [-1, {model.ncam - 1}], got {found}")
    return found


class Renderer:
    """Renders frames of one MjModel offscreen, reusing one context and one scene.

        with Renderer(physics.model.ptr, 320, 240, preset="fast") as renderer:
            frame = renderer.render(physics.data.ptr, camera="fixed")  # (240, 320, 3) uint8

    Args:
      model: a `mujoco.MjModel` (dm_control's ``physics.model.ptr``).
      width, height: the frame size in pixels.
      preset: ``"fast"`` or ``"quality"`` (see `PRESETS`).
      max_extra_geoms: room in the scene for decorations (the bicycle ghost).
    Raises:
      ValueError: a bad size or preset. RenderingUnavailableError: no GL backend works.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, preset: str = "fast",
                 max_extra_geoms: int = 1000):
        if preset not in PRESETS:
            raise ValueError(f"unknown render preset {preset!r}; valid presets: {', '.join(PRESETS)}")
        if not (isinstance(width, (int, np.integer)) and isinstance(height, (int, np.integer))
                and 16 <= width <= 8192 and 16 <= height <= 8192):
            raise ValueError(f"width and height must be integers in [16, 8192], got {width!r} x {height!r}")
        self.model, self.width, self.height = model, int(width), int(height)
        self.preset = PRESETS[preset]
        self._gl = None
        self._context = None
        # The render context reads the framebuffer size and multisampling from a
        # model; a copy keeps the caller's model untouched.
        context_model = _copy_model(model)
        context_model.vis.global_.offwidth = max(context_model.vis.global_.offwidth, self.width)
        context_model.vis.global_.offheight = max(context_model.vis.global_.offheight, self.height)
        if self.preset.multisamples is not None:
            context_model.vis.quality.offsamples = self.preset.multisamples
        self._gl = _gl_context(self.width, self.height)
        _order_exit_hooks()
        _LIVE_RENDERERS.add(self)
        font_scale = mujoco.mjtFontScale.mjFONTSCALE_150 if self.height >= 360 else mujoco.mjtFontScale.mjFONTSCALE_100
        try:
            with self._gl.as_current():
                self._context = mujoco.MjrContext(context_model, font_scale)
                mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        except mujoco.FatalError as error:  # e.g. GLFW with no display: no context was made current
            self.close()
            raise RenderingUnavailableError(unavailable_message(str(error))) from None
        self.scene = mujoco.MjvScene(model, maxgeom=model.ngeom + max_extra_geoms)
        flags = self.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.preset.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.preset.reflections
        flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = self.preset.skybox
        flags[mujoco.mjtRndFlag.mjRND_HAZE] = self.preset.haze
        self.option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        self._pixels = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def camera_id(self, camera) -> int:
        return camera_id(self.model, camera)

    def render(self, data: mujoco.MjData, camera=-1, decorate=None, text=None, out=None) -> np.ndarray:
        """One RGB frame, (height, width, 3) uint8, row 0 at the top.

        Args:
          data: the state to draw (kinematics must be current, as after mj_step).
          camera: a camera name or id; -1 is the free camera.
          decorate: optional ``decorate(scene)``, called after the scene is
            built from `data` and before it is drawn, to add geoms.
          text: optional (left column, right column) drawn at the top left.
          out: optional array to write into (a new one otherwise).
        """
        if self._context is None:
            raise RuntimeError("this Renderer was closed")
        camera_id = self.camera_id(camera)
        if camera_id == -1:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            mujoco.mjv_defaultFreeCamera(self.model, self._camera)
        else:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._camera.fixedcamid = camera_id
        mujoco.mjv_updateScene(self.model, data, self.option, None, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        if decorate is not None:
            decorate(self.scene)
        # as_current restores whatever context was current: dm_control tracks its own
        # current context per thread and would otherwise draw into this one.
        with self._gl.as_current():
            mujoco.mjr_render(self._viewport, self.scene, self._context)
            if text is not None:
                mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT, self._viewport,
                                   text[0], text[1], self._context)
            mujoco.mjr_readPixels(self._pixels, None, self._viewport, self._context)
        if out is None:
            out = np.empty_like(self._pixels)
        np.copyto(out, self._pixels[::-1])  # OpenGL's row 0 is the bottom
        return out

    def close(self):
        """Frees the GL resources; safe to call twice (and called at exit)."""
        if self._context is not None:
            with self._gl.as_current():
                self._context.free()
            self._context = None
        if self._gl is not None:
            with _current_egl_context_kept():
                self._gl.free()
            self._gl = None
        _LIVE_RENDERERS.discard(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc_info):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: the GL library may be gone already
            pass


def _copy_model(model: mujoco.MjModel) -> mujoco.MjModel:
    import copy
    return copy.copy(model)


# ---------------------------------------------------------------- decorations


def _add_geom(scene: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    geom = scene.geoms[scene.ngeom]
    scene.ngeom += 1
    return geom


def add_path(scene: mujoco.MjvScene, points: np.ndarray, rgba, width_px: float = 3.0, max_segments: int = 400):
    """Draws a polyline through (N, 3) world points as MuJoCo line geoms."""
    points = np.asarray(points, dtype=np.float64)
    if len(points) < 2:
        return
    stride = max(1, int(np.ceil((len(points) - 1) / max_segments)))
    points = np.concatenate([points[::stride], points[-1:]])
    identity = np.eye(3).ravel()
    for start, end in zip(points[:-1], points[1:]):
        geom = _add_geom(scene)
        if geom is None:
            return
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), identity,
                            np.asarray(rgba, dtype=np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width_px, start, end)
        geom.category = mujoco.mjtCatBit.mjCAT_DECOR


def add_box(scene: mujoco.MjvScene, centre, yaw: float, half_sizes, rgba):
    """Draws a box at `centre`, turned by `yaw` about z (a translucent rgba for a ghost)."""
    geom = _add_geom(scene)
    if geom is None:
        return
    c, s = np.cos(yaw), np.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_BOX, np.asarray(half_sizes, dtype=np.float64),
                        np.asarray(centre, dtype=np.float64), rotation.ravel(), np.asarray(rgba, dtype=np.float32))
    geom.category = mujoco.mjtCatBit.mjCAT_DECOR


@dataclasses.dataclass
class BicycleGhost:
    """A reference model's prediction drawn into a car's scene.

    `predicted` holds the reference's rear-axle poses (x, y, θ), one a frame, for
    the inputs the MuJoCo car received (`pgmj.video` passes the single-track
    model's). Each frame draws the predicted path so far (a narrow cyan line),
    the car's own path so far (a wide orange line underneath), a translucent
    box, the ghost car, at the predicted pose, and, when `kinematic` is given,
    the kinematic bicycle's path so far as a thin magenta line.

    Attributes:
      predicted: (N, 3) reference poses (x, y, θ), one a frame.
      kinematic: (N, 3) kinematic-bicycle poses, drawn as a line only, or None.
      body_offset: the body box's centre ahead of the rear axle (m) and its height.
      body_half_sizes: the body box's half sizes (m).
    """

    predicted: np.ndarray
    kinematic: np.ndarray | None = None
    body_offset: tuple = (0.1651, 0.0, 0.094)
    body_half_sizes: tuple = (0.29, 0.155, 0.03)
    ghost_rgba: tuple = (0.3, 0.8, 1.0, 0.35)
    path_rgba: tuple = (0.3, 0.8, 1.0, 1.0)
    actual_rgba: tuple = (1.0, 0.35, 0.2, 1.0)
    kinematic_rgba: tuple = (0.9, 0.2, 0.9, 1.0)
    height: float = 0.01

    def __post_init__(self):
        self.predicted = np.asarray(self.predicted, dtype=np.float64)
        if self.kinematic is not None:
            self.kinematic = np.asarray(self.kinematic, dtype=np.float64)
        self._actual = []

    @classmethod
    def for_model(cls, model: mujoco.MjModel, predicted, body_geom: str = "body", **kwargs):
        """A ghost shaped like the model's body box (its geom `body_geom` on the chassis)."""
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, body_geom)
        if geom < 0:
            return cls(predicted, **kwargs)
        body = model.geom_bodyid[geom]
        # the chassis frame sits at the wheel radius above the floor: the body's world height is its own z plus that
        offset = model.geom_pos[geom] + np.array([0.0, 0.0, model.body_pos[body][2]])
        return cls(predicted, body_offset=tuple(offset), body_half_sizes=tuple(model.geom_size[geom] * 1.02), **kwargs)

    def decorator(self, frame: int, actual_pose):
        """Returns ``decorate(scene)`` for frame `frame`, the car's pose (x, y, θ) recorded."""
        self._actual.append(np.asarray(actual_pose, dtype=np.float64)[:2])

        def decorate(scene):
            upto = min(frame, len(self.predicted) - 1)
            predicted = self.predicted[:upto + 1]
            # the ghost box first, so that a full scene drops path segments, never the ghost
            x, y, theta = predicted[-1]
            dx, dy, dz = self.body_offset
            centre = (x + dx * np.cos(theta) - dy * np.sin(theta), y + dx * np.sin(theta) + dy * np.cos(theta), dz)
            add_box(scene, centre, theta, self.body_half_sizes, self.ghost_rgba)
            # the car's path wide underneath, the prediction narrow on top: both show where they agree;
            # three paths of at most 300 segments fit the renderer's 1000 extra geoms
            actual = np.array(self._actual)
            add_path(scene, np.hstack([actual, np.full((len(actual), 1), self.height)]), self.actual_rgba, 5.0,
                     max_segments=300)
            z = np.full((len(predicted), 1), 2 * self.height)
            add_path(scene, np.hstack([predicted[:, :2], z]), self.path_rgba, 2.0, max_segments=300)
            if self.kinematic is not None:
                kinematic = self.kinematic[:min(frame, len(self.kinematic) - 1) + 1, :2]
                add_path(scene, np.hstack([kinematic, np.full((len(kinematic), 1), 3 * self.height)]),
                         self.kinematic_rgba, 1.5, max_segments=300)

        return decorate
