"""GL contexts for offscreen rendering, and their order at exit.

`gl_context` makes MuJoCo's GLContext for the backend in force (`pgmj.rendering.backend` chooses it at
the first render); `check_available` raises `RenderingUnavailableError`, one sentence naming MUJOCO_GL
and the packages to install, when no backend works. The rest is exit-time care: every live
`pgmj.rendering.renderer.Renderer` is freed before any EGL display is terminated, and dm_control's
contexts are freed while their render threads still run (`order_exit_hooks`, `track`).
"""

import atexit
import contextlib
import os
import sys
import weakref

import mujoco

from pgmj.rendering import backend as gl_backend


class RenderingUnavailableError(RuntimeError):
    """No offscreen OpenGL backend works on this machine."""


def unavailable_message(detail: str) -> str:
    return (f"offscreen rendering is unavailable with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} ({detail}); "
            "install EGL (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) or OSMesa "
            "(apt-get install libosmesa6 and set MUJOCO_GL=osmesa)")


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


def order_exit_hooks():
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


gl_backend.on_first_ensure(_register_thread_shutdown_hook)


def _context_class():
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
def current_egl_context_kept():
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
        raise RenderingUnavailableError(unavailable_message(gl_backend.backend_problem() or "rendering is disabled"))


def gl_context(width: int, height: int):
    check_available()
    try:
        with current_egl_context_kept():
            context = _context_class()(width, height)
    except Exception as error:  # ImportError, RuntimeError, GLError: all mean the same to the user
        raise RenderingUnavailableError(unavailable_message(f"{type(error).__name__}: {error}")) from None
    return context


def track(renderer):
    """Frees `renderer` at exit (before any EGL display is terminated) unless it is closed first."""
    _LIVE_RENDERERS.add(renderer)


def untrack(renderer):
    _LIVE_RENDERERS.discard(renderer)
