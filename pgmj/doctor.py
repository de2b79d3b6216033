"""``pgmj doctor``: what this machine can do, and the one command that installs what is missing.

    pgmj doctor

Prints the GL backend that works (a frame is really rendered, as `pgmj video`
would), what is missing with the command that installs it, the versions pgmj
runs on, torch's threads, ffmpeg, and whether the optional packages (Ray,
TensorBoard, moviepy, Stable-Baselines3) are installed. Exits 1 when offscreen rendering cannot work, 0
otherwise.
"""

import importlib.metadata
import importlib.util
import os
import platform
import sys

DISTRIBUTIONS = ("pgmj", "mujoco", "dm-control", "gymnasium", "shimmy", "torch", "numpy", "imageio",
                 "imageio-ffmpeg", "matplotlib", "tqdm", "scipy")
# optional package -> (its module, the command that installs it, what it is for)
EXTRAS = {"ray": ("ray", "pip install 'pgmj[ray]'", "pgmj study --backend ray"),
          "tensorboard": ("tensorboard", "pip install 'pgmj[tensorboard]'", "pgmj train|compare|study --tensorboard DIR"),
          "moviepy": ("moviepy", "pip install 'pgmj[video]'", "Gymnasium's RecordVideo (pgmj video needs only imageio)"),
          "stable-baselines3": ("stable_baselines3", "pip install stable-baselines3",
                                "scripts/sb3_ppo.py, SB3's make_vec_env and check_env on the ids")}
INSTALL = {"egl": "apt-get install libegl1 libgl1-mesa-dri",
           "osmesa": "apt-get install libosmesa6   (then MUJOCO_GL=osmesa)"}


def _version(distribution: str) -> str:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def render_problem() -> str | None:
    """Renders one cart-pole frame through pgmj's Renderer; returns why it failed, or None."""
    from pgmj import tasks
    from pgmj.rendering import renderer as render

    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
    env.reset()
    try:
        with render.Renderer(env.physics.model.ptr, 64, 48) as renderer:
            frame = renderer.render(env.physics.data.ptr, "fixed")
    except render.RenderingUnavailableError as error:
        return str(error)
    if frame.std() <= 1.0:
        return "a frame was rendered but it is blank"
    return None


def add_arguments(parser):
    del parser  # no options


def run(args) -> int:
    del args
    from pgmj.rendering import backend as gl_backend

    print(f"pgmj doctor: Python {platform.python_version()} on {platform.platform()}")
    print("\nVersions")
    for name in DISTRIBUTIONS:
        print(f"  {name:15s} {_version(name)}")

    print("\nRendering")
    user_choice = os.environ.get("MUJOCO_GL")
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    print(f"  display          {display or 'none (headless)'}")
    print(f"  MUJOCO_GL        {user_choice or 'not set (pgmj chooses at the first render)'}")
    missing = []
    for backend, problem in (("egl", gl_backend.egl_problem()), ("osmesa", gl_backend.osmesa_problem())):
        print(f"  {backend:15s}  {'available' if problem is None else problem}")
        if problem is not None:
            missing.append(backend)
    problem = render_problem()
    backend = os.environ.get("MUJOCO_GL", "platform default")
    if problem is None:
        print(f"  render           OK with MUJOCO_GL={backend}")
    else:
        print(f"  render           FAILED: {problem}")
    for name in missing:
        print(f"  to add {name:9s} {INSTALL[name]}")
    try:
        import imageio_ffmpeg

        print(f"  ffmpeg           {imageio_ffmpeg.get_ffmpeg_exe()}")
    except (ImportError, RuntimeError) as error:
        print(f"  ffmpeg           missing ({error}); pip install imageio-ffmpeg")

    import torch

    print("\nCompute")
    print(f"  cores            {os.cpu_count()}")
    print(f"  torch threads    {torch.get_num_threads()} (intra-op), {torch.get_num_interop_threads()} (inter-op)")
    print(f"  CUDA             {'available: ' + torch.cuda.get_device_name(0) if torch.cuda.is_available() else 'not available (pgmj trains on the CPU)'}")

    print("\nOptional packages")
    for distribution, (module, install, purpose) in EXTRAS.items():
        present = importlib.util.find_spec(module) is not None
        state = f"installed ({_version(distribution)})" if present else f"absent: {install}"
        print(f"  {distribution:17s}  {state}   for {purpose}")

    if problem is not None:
        print("\npgmj doctor: offscreen rendering cannot work here; videos and the video check will fail.",
              file=sys.stderr)
        return 1
    print("\npgmj doctor: everything pgmj needs works.")
    return 0
