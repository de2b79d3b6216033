"""The headless GL backend: EGL, else OSMesa, else rendering disabled with one clear error.

Nothing here runs at import. Two moments matter:

- `prefer_headless` (no probe, no library loaded): called by `pgmj.tasks`
  just before dm_control is first imported, since dm_control and mujoco read
  ``MUJOCO_GL`` once, at import. On a headless Linux machine where the user
  set no ``MUJOCO_GL``, it imports mujoco and ``dm_control._render`` with
  ``MUJOCO_GL=disabled`` and then removes the variable again: dm_control
  neither tries GLFW (which warns that there is no DISPLAY and keeps a
  renderer that cannot work) nor probes EGL at import (which fails the
  import on a machine without EGL), and ``os.environ`` is left as it was, so
  child processes choose for themselves.
- `ensure_gl_backend`, at the first render: probes EGL as MuJoCo will use it,
  falls back to OSMesa (with a message) or to ``disabled`` (then rendering
  raises one sentence naming the packages to install), and points an
  already-imported ``dm_control._render`` at the backend chosen.

A ``MUJOCO_GL`` the user set is always respected (``MUJOCO_EGL_DEVICE_ID`` is
passed through to MuJoCo's EGL device choice).
"""

import ctypes
import ctypes.util
import os
import sys

_EGL_PLATFORM_DEVICE_EXT = 0x313F
_OSMESA_LIBRARIES = ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")
# Why the automatic choice fell back or failed; None when it did not.
_BACKEND_PROBLEM = None
# Called once by ensure_gl_backend (pgmj.rendering.renderer registers its exit hooks here).
_ON_FIRST_ENSURE = []


def backend_problem() -> str | None:
    """Why the automatic choice fell back to OSMesa or disabled rendering; None when it did not."""
    return _BACKEND_PROBLEM


def on_first_ensure(hook):
    """Registers `hook()` to run at the first `ensure_gl_backend` (pgmj.rendering.renderer's exit hooks)."""
    _ON_FIRST_ENSURE.append(hook)


def egl_problem() -> str | None:
    """Initialises an EGL display on a device as MuJoCo does; returns why it failed, or None."""
    try:
        egl = ctypes.CDLL("libEGL.so.1")
    except OSError:
        return "libEGL.so.1 is not installed"
    egl.eglGetProcAddress.restype = ctypes.c_void_p
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    query_address = egl.eglGetProcAddress(b"eglQueryDevicesEXT")
    display_address = egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
    if not (query_address and display_address):
        return "the EGL driver lacks the device extensions (EGL_EXT_device_enumeration, EGL_EXT_platform_device)"
    query_devices = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p),
                                     ctypes.POINTER(ctypes.c_int))(query_address)
    get_display = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p)(display_address)
    devices, count = (ctypes.c_void_p * 16)(), ctypes.c_int(0)
    if not query_devices(16, devices, ctypes.byref(count)) or count.value == 0:
        return "EGL found no device (neither a GPU nor Mesa's llvmpipe; is libgl1-mesa-dri installed?)"
    index = int(os.environ.get("MUJOCO_EGL_DEVICE_ID", "0") or 0)
    if not 0 <= index < count.value:
        return f"MUJOCO_EGL_DEVICE_ID={index} but EGL has {count.value} device(s)"
    display = get_display(_EGL_PLATFORM_DEVICE_EXT, devices[index], None)
    egl.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int)]
    major, minor = ctypes.c_int(), ctypes.c_int()
    if not display or not egl.eglInitialize(display, ctypes.byref(major), ctypes.byref(minor)):
        return "eglInitialize failed on the EGL device"
    return None


def osmesa_problem() -> str | None:
    for name in _OSMESA_LIBRARIES + tuple(filter(None, [ctypes.util.find_library("OSMesa")])):
        try:
            ctypes.CDLL(name).OSMesaCreateContextExt  # noqa: B018  (the symbol must exist)
            return None
        except (OSError, AttributeError):
            continue
    return "libOSMesa is not installed (Debian/Ubuntu: apt-get install libosmesa6)"


def choose_gl_backend() -> str | None:
    """Chooses ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``) before dm_control or mujoco is imported.

    A ``MUJOCO_GL`` the user set is respected. Otherwise, on headless Linux:
    ``egl`` when an EGL device initialises, else ``osmesa`` (with a message on
    stderr), else ``disabled`` (and `Renderer` raises one clear error). Returns
    the backend in force, or None when the platform's own default (GLFW with a
    display) applies. Calling it again changes nothing.
    """
    global _BACKEND_PROBLEM
    if os.environ.get("MUJOCO_GL"):  # set and not empty (mujoco reads an empty value as unset too)
        backend = os.environ["MUJOCO_GL"]
        if backend.lower() in ("egl", "osmesa"):
            os.environ.setdefault("PYOPENGL_PLATFORM", backend.lower())
        return backend
    if not _headless_linux():
        return None
    egl_failure = egl_problem()
    if egl_failure is None:
        backend = "egl"
    else:
        osmesa_failure = osmesa_problem()
        if osmesa_failure is None:
            backend = "osmesa"
            _BACKEND_PROBLEM = f"EGL is unavailable ({egl_failure}); using OSMesa, software rendering"
            print(f"pgmj: {_BACKEND_PROBLEM}. For EGL install libegl1 and libgl1-mesa-dri "
                  "(or a GPU driver), or set MUJOCO_GL.", file=sys.stderr)
        else:
            backend = "disabled"
            _BACKEND_PROBLEM = f"EGL: {egl_failure}; OSMesa: {osmesa_failure}"
    os.environ["MUJOCO_GL"] = backend
    if backend != "disabled":
        os.environ["PYOPENGL_PLATFORM"] = backend
    return backend


def _sync_dm_control(backend: str):
    """Points an already-imported ``dm_control._render`` at `backend` (it chose when it was imported)."""
    render_module = sys.modules.get("dm_control._render")
    if render_module is None:
        return  # it will read MUJOCO_GL itself when it is imported
    importers = {"egl": "_import_egl", "osmesa": "_import_osmesa", "glfw": "_import_glfw"}
    wanted = backend.lower()
    if wanted in ("disable", "disabled", "off", "false", "0"):
        render_module.Renderer, render_module.BACKEND = render_module._no_renderer(), "disable"
    elif wanted in importers and render_module.BACKEND != wanted:
        render_module.Renderer = getattr(render_module, importers[wanted])()
        render_module.BACKEND = wanted
        render_module.USING_GPU = wanted in ("egl", "glfw")


_ENSURED = False
_SYNCED = None  # the backend dm_control was last pointed at


def _headless_linux() -> bool:
    return sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def prefer_headless():
    """Before dm_control's first import, on headless Linux with no ``MUJOCO_GL``: dm_control without GLFW.

    Imports mujoco and ``dm_control._render`` while ``MUJOCO_GL=disabled``,
    then removes the variable: nothing is probed and ``os.environ`` ends as it
    began. `ensure_gl_backend` chooses the real backend at the first render.
    """
    if os.environ.get("MUJOCO_GL") or "dm_control._render" in sys.modules or not _headless_linux():
        return
    os.environ["MUJOCO_GL"] = "disabled"
    try:
        import mujoco  # noqa: F401  (reads MUJOCO_GL at import)
        import dm_control._render  # noqa: F401  (reads MUJOCO_GL at import)
    finally:
        del os.environ["MUJOCO_GL"]


def ensure_gl_backend() -> str | None:
    """Chooses the backend (`choose_gl_backend`) at a render, and tells dm_control when it changed.

    The first call also runs the hooks that free GL contexts in the right
    order at exit. Returns the backend in force (None: the platform's
    default, a display's GLFW).
    """
    global _ENSURED, _SYNCED
    backend = choose_gl_backend()
    if backend is not None and backend != _SYNCED:
        _sync_dm_control(backend)
        _SYNCED = backend
    if not _ENSURED:
        for hook in _ON_FIRST_ENSURE:
            hook()
        _ENSURED = True
    return backend
