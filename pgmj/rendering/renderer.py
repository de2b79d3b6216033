"""Offscreen rendering: `Renderer`, a reusable renderer of one model, and its presets.

Importing this module does no work. The GL backend is chosen at the first
render by `pgmj.rendering.backend.ensure_gl_backend` (called by `Renderer` and by the
tasks' ``physics.render``); `Renderer` then picks MuJoCo's GLContext class from
``MUJOCO_GL`` (`pgmj.rendering.contexts`). Scene decorations and the bicycle ghost
are in `pgmj.rendering.ghost`.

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

import dataclasses

import mujoco
import numpy as np

from pgmj.rendering import contexts
from pgmj.rendering.contexts import RenderingUnavailableError, check_available, unavailable_message  # noqa: F401

__all__ = ["PRESETS", "RenderPreset", "Renderer", "RenderingUnavailableError", "camera_id", "check_available"]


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
      max_extra_geoms: room in the scene for decorations (the bicycle ghost's 901, the race's lines' <= 1800).
    Raises:
      ValueError: a bad size or preset. RenderingUnavailableError: no GL backend works.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, preset: str = "fast",
                 max_extra_geoms: int = 3000):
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
        self._gl = contexts.gl_context(self.width, self.height)
        contexts.order_exit_hooks()
        contexts.track(self)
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
            with contexts.current_egl_context_kept():
                self._gl.free()
            self._gl = None
        contexts.untrack(self)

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
