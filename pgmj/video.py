"""``pgmj video``: export a video of a policy, headless, as MP4 (H.264) or GIF.

    pgmj video --task cartpole/balance --policy scripted --out videos/cartpole.mp4
    pgmj video --task f1tenth/drive --policy scripted --camera top_down --out videos/eight.gif
    pgmj video --task cartpole/balance_v0 --policy runs/ac0 --episodes 3 --out videos/ac0.mp4
    pgmj video --task f1tenth/race --track ginkgo --laps 1 --out videos/ginkgo.mp4

An export first rolls the episodes out, recording the state of every control
step, then renders the recorded states with one reused `pgmj.rendering.renderer.Renderer`
and streams the frames to the encoder (`pgmj.rendering.encoder.AtomicVideoWriter`).
The file is written under a temporary name beside the final one and renamed
into place only once ffmpeg has exited cleanly and the file decodes to every
frame, so a killed export or a full disk never leaves a broken file under the
final name, nor replaces a good one.

Playback is real time: fps = 1 / control period unless ``--fps`` is given
(a GIF keeps real time by keeping every k-th frame, since GIF viewers do not
play faster than 50 frames/s). Car videos draw the kinematic bicycle's
prediction for the same inputs into the scene (`pgmj.rendering.ghost.BicycleGhost`), and a race's frames
its racing line (the task's `scene_decoration`, under the ghost; the edges are the model's paint).

Scripted policies (``--policy scripted``) are those of `pgmj.scripted`.
"""

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

import mujoco

from pgmj import tasks
from pgmj.rendering.encoder import AtomicVideoWriter
from pgmj.rendering.ghost import BicycleGhost
from pgmj.rendering import renderer as render
from pgmj.rendering import track_view
from pgmj.scripted import scripted_policy

DEFAULT_CAMERAS = {"cartpole": "fixed", "f1tenth": "top_down", "bicycle": "top_down"}  # by domain; the race: below
RACE_CAMERA = track_view.FOLLOW_CAMERA  # the race's default: the camera that follows the car
CAR_DOMAINS = ("f1tenth", "bicycle")  # the MuJoCo car, and the reference worlds drawn as the car posed at their state
GIF_MAX_FPS = 50.0
SIGTERM_INTERRUPTS = True  # pgmj.cli turns SIGTERM into KeyboardInterrupt while ``pgmj video`` runs


# ------------------------------------------------------------------ recording


@dataclasses.dataclass
class Episode:
    """One episode's recorded states, a row for the reset and one for every step.

    qpos: (T+1, nq). returns: (T+1,) the return so far. car_inputs: (T, 2)
    the (a, φ) the car received, or None. car_start: (x, y, θ, s, φ) at the reset.
    truth: (T+1, ...) what the simulator says each frame shows: the car's
    rear-axle pose (x, y, θ), or the cart-pole's (x, θ). decoration: the task's
    ``decorate(scene)`` for this episode's frames (the race's racing line), or None.
    info: the task's `step_info()` at the end (the race's laps and lap times), or None.
    """

    qpos: np.ndarray
    returns: np.ndarray
    truth: np.ndarray
    car_inputs: np.ndarray | None = None
    car_start: np.ndarray | None = None
    decoration: object = None
    info: dict | None = None

    @property
    def frames(self) -> int:
        return len(self.qpos)


def car_inputs_of(task, action) -> tuple:
    """The bicycle inputs (a, φ) that an f1tenth task applies for `action`: the drive's and the race's are (a, φ)
    themselves, the lane's a steering alone."""
    from pgmj.tasks.f1tenth import Drive, LANE_STEER_BY_ACTION
    from pgmj.tasks.race import Race
    if isinstance(task, (Drive, Race)):
        accel, steer = np.asarray(action, dtype=np.float64)
        return float(accel), float(steer)
    if getattr(task, "continuous", False):
        return 0.0, float(np.asarray(action, dtype=np.float64).ravel()[0])
    return 0.0, float(LANE_STEER_BY_ACTION[int(action)])


def _truth(domain, physics):
    if domain in CAR_DOMAINS:
        return physics.rear_axle_pose()
    return np.array((physics.cart_position(), physics.pole_angle()))


def scene_physics(physics):
    """The MuJoCo physics a frame shows: the env's own, or for a reference world (``bicycle/*``, no MuJoCo model of
    its own) the MuJoCo car posed at the model's state (`pgmj.tasks.bicycle.BicyclePhysics.posed`)."""
    return physics.posed() if hasattr(physics, "posed") else physics


def record_episode(env, domain: str, policy, max_steps: int | None = None) -> Episode:
    """Rolls one episode out with `policy.act(observation)`, recording every frame's state."""
    physics = env.physics
    timestep = env.reset()
    if hasattr(policy, "reset"):
        policy.reset()
    qpos, returns, truth, inputs = [scene_physics(physics).data.qpos.copy()], [0.0], [_truth(domain, physics)], []
    start = None
    car = domain in CAR_DOMAINS
    if car:
        start = np.array((*physics.rear_axle_pose(), physics.speed(), physics.steer_angle()))
    # the race's racing line, drawn into each frame (the track is the episode's: a train track is drawn at reset)
    decoration = env.task.scene_decoration() if hasattr(env.task, "scene_decoration") else None
    total, steps = 0.0, 0
    while not timestep.last() and (max_steps is None or steps < max_steps):
        action = policy.act(timestep.observation, greedy=True)
        if car:
            inputs.append(car_inputs_of(env.task, action))
        timestep = env.step(action)
        total += float(timestep.reward or 0.0)
        steps += 1
        qpos.append(scene_physics(physics).data.qpos.copy())
        returns.append(total)
        truth.append(_truth(domain, physics))
    info = env.task.step_info() if hasattr(env.task, "step_info") else None
    return Episode(np.array(qpos), np.array(returns), np.array(truth),
                   np.array(inputs).reshape(-1, 2) if car else None, start, decoration, info)


def single_track_prediction(episode: Episode, control_timestep: float) -> np.ndarray:
    """The single-track (ST) model's rear-axle poses (T+1, 3) for the episode's inputs, from its start
    (rolling without slip at the start's speed and steer)."""
    from pgmj.reference import bicycle
    x, y, theta, speed, steer = episode.car_start
    start = bicycle.single_track_from_rear_axle(np.array((x, y, theta, speed)), steer)
    if len(episode.car_inputs) == 0:
        return bicycle.rear_axle_from_single_track(start[None])
    states = bicycle.simulate_single_track(start, episode.car_inputs[:, 0], episode.car_inputs[:, 1],
                                           control_timestep)
    return bicycle.rear_axle_from_single_track(states)


def bicycle_prediction(episode: Episode, control_timestep: float) -> np.ndarray:
    """The kinematic bicycle's rear-axle poses (T+1, 3) for the episode's inputs, from its start."""
    from pgmj.reference import bicycle
    x, y, theta, speed, steer = episode.car_start
    if len(episode.car_inputs) == 0:
        return np.array([[x, y, theta]])
    states = bicycle.simulate_kinematic(np.array((x, y, theta, speed)), episode.car_inputs[:, 0],
                                        episode.car_inputs[:, 1], control_timestep, steer0=steer)
    return states[:, :3]


# ------------------------------------------------------------------ writing


# ------------------------------------------------------------------ rendering recorded states


class StateRenderer:
    """Draws recorded qpos rows of one model through a reused `render.Renderer`."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, preset: str = "fast"):
        self.model = model
        self.data = mujoco.MjData(model)
        self.renderer = render.Renderer(model, width, height, preset)

    def frame(self, qpos, camera, decorate=None, text=None) -> np.ndarray:
        self.data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self.data)
        return self.renderer.render(self.data, camera, decorate=decorate, text=text)

    def close(self):
        self.renderer.close()


def _overlay_text(episode_index, episodes, step, ret):
    left = "episode\nstep\nreturn" if episodes > 1 else "step\nreturn"
    right = (f"{episode_index + 1}/{episodes}\n" if episodes > 1 else "") + f"{step}\n{ret:.1f}"
    return left, right


def _decorations(*decorations):
    """One ``decorate(scene)`` calling each of `decorations` that is not None in order (the track's lines first, under
    the ghost), or None."""
    given = [d for d in decorations if d is not None]
    if len(given) < 2:
        return given[0] if given else None

    def decorate(scene):
        for each in given:
            each(scene)

    return decorate


def write_episodes(path, model, episodes, camera, width, height, fps, control_timestep, preset="fast",
                   overlay=True, ghost=True, frame_stride=1, quality=8.0, progress=True) -> dict:
    """Renders recorded episodes into one video file (atomically). Returns what it wrote."""
    from pgmj.training.progress import progress_bar

    total = sum(len(range(0, e.frames, frame_stride)) for e in episodes)
    state_renderer = StateRenderer(model, width, height, preset)
    try:
        camera_id = state_renderer.renderer.camera_id(camera)
        with AtomicVideoWriter(path, fps, quality) as writer, \
                progress_bar(total=total, unit="frame", desc=Path(path).name, disable=not progress, leave=False) as bar:
            for index, episode in enumerate(episodes):
                bicycle_ghost = None
                if ghost and episode.car_inputs is not None:
                    bicycle_ghost = BicycleGhost.for_model(
                        model, single_track_prediction(episode, control_timestep),
                        kinematic=bicycle_prediction(episode, control_timestep))
                for step in range(episode.frames):
                    decorate = _decorations(episode.decoration,
                                            bicycle_ghost.decorator(step, episode.truth[step]) if bicycle_ghost else None)
                    if step % frame_stride:
                        continue
                    text = _overlay_text(index, len(episodes), step, episode.returns[step]) if overlay else None
                    writer.append(state_renderer.frame(episode.qpos[step], camera_id, decorate, text))
                    bar.update()
        return {"path": str(path), "frames": writer.frames, "fps": fps, "width": width, "height": height,
                "returns": [float(e.returns[-1]) for e in episodes]}
    finally:
        state_renderer.close()


def _car_kwargs(domain: str, tyre: str | None) -> dict:
    """The ``tyre`` task keyword for a car task (None: the task's default); an error for another domain."""
    if tyre is None:
        return {}
    if domain != "f1tenth":
        raise ValueError(f"--tyre applies to the f1tenth tasks, not to {domain}")
    return {"tyre": tyre}


def _given_kwargs(domain: str, tyre: str | None, task_kwargs: dict | None) -> dict:
    if task_kwargs is not None and not isinstance(task_kwargs, dict):
        raise ValueError(f"--task-kwargs must be a JSON object, e.g. '{{\"track\": \"ginkgo\"}}', got {task_kwargs!r}")
    if task_kwargs and "random" in task_kwargs:
        raise ValueError("--task-kwargs cannot set 'random': --seed sets it")
    return {**(task_kwargs or {}), **_car_kwargs(domain, tyre)}


_UNSET = object()


def override_warning(run: str, run_kwargs: dict, given: dict) -> str | None:
    """One sentence when `given` (--task-kwargs, --tyre) changes a task setting of the run `run`, else None."""
    changed = {name: value for name, value in given.items() if run_kwargs.get(name, _UNSET) != value}
    if not changed:
        return None
    parts = ", ".join(f"{name}={value!r} (the run: {run_kwargs[name]!r})" if name in run_kwargs
                      else f"{name}={value!r} (the run: the task's default)" for name, value in changed.items())
    return f"pgmj video: warning: filming {run} with {parts}, not the settings it was trained with"



def load_task_policy(task_name: str | None, policy: str, seed: int, tyre: str | None = None,
                     task_kwargs: dict | None = None, warn=None):
    """(domain, task, env, policy object) for `--task` and `--policy` (a run folder or ``scripted``).

    A run is filmed with its own task settings (config.json's ``task_kwargs``: its track, lidar, speed, tyre);
    `task_kwargs` (``--task-kwargs``) and `tyre` are laid over them, and `warn` (a function of one sentence, e.g.
    print to stderr) hears of each setting they change. A scripted driver takes them as they are.
    """
    if policy == "scripted":
        if task_name is None:
            raise ValueError("--task is needed with --policy scripted")
        domain, task = tasks.parse_task(task_name)
        env = tasks.load(domain, task, task_kwargs={"random": seed, **_given_kwargs(domain, tyre, task_kwargs)})
        return domain, task, env, scripted_policy(domain, task, env.action_spec(), env.control_timestep(), env=env)
    from pgmj.training.policy_io import load_policy
    run = Path(policy)
    if not run.exists():
        raise FileNotFoundError(f"--policy {policy!r} is neither 'scripted' nor an existing run folder or policy file")
    trained = load_policy(run)
    if task_name is not None and task_name != trained.task:
        raise ValueError(f"the run {policy!r} was trained on {trained.task!r}, not {task_name!r}")
    if trained.task.startswith("gym:"):
        raise ValueError(f"the run {policy!r} trained on the Gymnasium id {trained.task!r}; "
                         "pgmj video renders pgmj's own tasks (domain/task)")
    domain, task = tasks.parse_task(trained.task)
    run_kwargs = dict(trained.config.get("task_kwargs") or {})
    given = _given_kwargs(domain, tyre, task_kwargs)
    message = override_warning(policy, run_kwargs, given)
    if message is not None and warn is not None:
        warn(message)
    env = tasks.load(domain, task, task_kwargs={**run_kwargs, **given, "random": seed})
    return domain, task, env, trained


def default_camera(domain: str, task: str) -> str:
    """The camera a task is filmed from when ``--camera`` is not given: the race's follows the car."""
    return RACE_CAMERA if task == "race" else DEFAULT_CAMERAS[domain]


def export_video(task: str | None, out, policy: str = "scripted", episodes: int = 1, camera=None,
                 width: int = 640, height: int = 480, fps: float | None = None, seed: int = 0,
                 preset: str = "fast", overlay: bool = True, ghost: bool = True, max_steps: int | None = None,
                 progress: bool = True, tyre: str | None = None, task_kwargs: dict | None = None,
                 warn=None) -> dict:
    """Exports `episodes` episodes of `policy` on `task` to `out` (.mp4 or .gif).

    `task_kwargs` are the task's settings (over a run's own, of which `warn` hears each one changed; see
    `load_task_policy`). Returns a dict: path, frames, fps, width, height, returns (one per episode, as filmed), and
    filmed_steps, episode_lengths and episode_returns: the whole episodes, which `max_steps` may
    have cut short on film; the race's also lap_times (s, a list an episode), finished, left_track (the arc m where
    the car left it, or None) and rear_axle_paths ((x, y) m a step, an episode's list).
    Raises ValueError / FileNotFoundError for bad arguments (one sentence each).
    """
    if episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {episodes}")
    if max_steps is not None and max_steps < 1:
        raise ValueError(f"--max-steps must be at least 1, got {max_steps}")
    if fps is not None and not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"--fps must be a positive number, got {fps}")
    if preset not in render.PRESETS:
        raise ValueError(f"unknown render preset {preset!r}; valid presets: {', '.join(render.PRESETS)}")
    if width % 2 or height % 2:
        raise ValueError(f"H.264 needs an even width and height, got {width} x {height}")
    out = Path(out)
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"--out must end in .mp4 or .gif, got {str(out)!r}")
    if out.is_dir():
        raise ValueError(f"--out {out} is a folder; give the video a file name, e.g. {out / ('video' + out.suffix)}")
    if not out.parent.is_dir():
        raise FileNotFoundError(f"the output folder {str(out.parent)!r} does not exist")
    render.check_available()
    domain, task_name, env, actor = load_task_policy(task, policy, seed, tyre, task_kwargs, warn)
    camera = default_camera(domain, task_name) if camera is None else camera
    model = scene_physics(env.physics).model.ptr
    render.camera_id(model, camera)
    control_timestep = env.control_timestep()
    frame_stride = 1
    if fps is None:
        fps = 1.0 / control_timestep
        if out.suffix.lower() == ".gif" and fps > GIF_MAX_FPS:
            frame_stride = math.ceil(fps / GIF_MAX_FPS)
            fps = fps / frame_stride
    recorded = [record_episode(env, domain, actor, max_steps) for _ in range(episodes)]
    # the reference worlds have no ghost: the car shown is the reference model itself
    result = write_episodes(out, model, recorded, camera, width, height, fps, control_timestep,
                            preset=preset, overlay=overlay, ghost=ghost and domain == "f1tenth",
                            frame_stride=frame_stride, progress=progress)
    # The whole episodes, when --max-steps cut the film short: the same seed replays them (no frames).
    whole = recorded
    if max_steps is not None:
        _, _, full_env, full_actor = load_task_policy(task, policy, seed, tyre, task_kwargs)
        whole = [record_episode(full_env, domain, full_actor, None) for _ in range(episodes)]
    result["filmed_steps"] = [len(episode.returns) - 1 for episode in recorded]
    result["episode_lengths"] = [len(episode.returns) - 1 for episode in whole]
    result["episode_returns"] = [float(episode.returns[-1]) for episode in whole]
    if task_name == "race":  # each whole episode's laps, and the rear axle's path (x, y) m, a row a step
        result["lap_times"] = [[float(t) for t in episode.info["lap_times"]] for episode in whole]
        result["finished"] = [bool(episode.info["is_success"]) for episode in whole]
        result["left_track"] = [episode.info["left_arc"] if episode.info["off_track"] else None for episode in whole]
        result["rear_axle_paths"] = [np.round(episode.truth[:, :2], 4).tolist() for episode in whole]
    return result


# ------------------------------------------------------------------ command line


def add_arguments(parser):
    parser.add_argument("--task", help="DOMAIN/TASK, e.g. cartpole/balance (default: the run's task)")
    parser.add_argument("--policy", default="scripted", help="a training run folder, or 'scripted' (default)")
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--camera", help=f"a camera of the model (default: fixed for cartpole, {RACE_CAMERA} for the "
                                         "race, top_down for the other car tasks)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--fps", type=float, help="frames per second (default: 1 / control period, real time)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--preset", choices=sorted(render.PRESETS), default="fast",
                        help="fast (default): no shadows, reflections or multisampling; antialiased: fast with "
                             "4x multisampling; quality: the model's look (shadows, reflections)")
    parser.add_argument("--max-steps", type=int, help="stop each episode after this many steps")
    parser.add_argument("--no-overlay", action="store_true", help="leave out the step and return text")
    parser.add_argument("--no-ghost", action="store_true",
                        help="leave out the ghost in car videos (the single-track model's car, the kinematic path as a line)")
    parser.add_argument("--tyre", choices=("slip", "rigid"),
                        help="the car's tyre, for f1tenth tasks (default: the task's, slip)")
    parser.add_argument("--task-kwargs", type=tasks.task_kwargs_argument, default=None, metavar="JSON",
                        help="the task's settings as a JSON object, e.g. '{\"track\": \"ginkgo\", \"lidar\": 8}' "
                             "(default: a run's own, from its config.json; a setting given here overrides the run's, "
                             "with a warning)")
    parser.add_argument("--track", type=race_track_argument, metavar="NAME|SEED|FILE.csv",
                        help="the race's track (a benchmark name, a generator seed or an f1tenth_racetracks CSV); "
                             "short for --task-kwargs '{\"track\": ...}'")
    parser.add_argument("--laps", type=int, help="the race's laps (default: the task's); short for --task-kwargs")
    parser.add_argument("--out", required=True, help="videos/NAME.mp4 or videos/NAME.gif")


def race_track_argument(text: str):
    """``--track``: a generator seed as an int, else the name or CSV path as given (the race judges it)."""
    return int(text) if text.lstrip("-").isdigit() else text


def _flag_kwargs(args) -> dict | None:
    """--task-kwargs with --track and --laps laid over it (None when none is given)."""
    given = {name: getattr(args, name, None) for name in ("track", "laps")}
    given = {name: value for name, value in given.items() if value is not None}
    if not given:
        return args.task_kwargs
    return {**(args.task_kwargs or {}), **given}


def run(args) -> int:
    try:
        result = export_video(args.task, args.out, policy=args.policy, episodes=args.episodes, camera=args.camera,
                              width=args.width, height=args.height, fps=args.fps, seed=args.seed,
                              preset=args.preset, overlay=not args.no_overlay, ghost=not args.no_ghost,
                              max_steps=args.max_steps, tyre=args.tyre, task_kwargs=_flag_kwargs(args),
                              warn=lambda message: print(message, file=sys.stderr))
    except render.RenderingUnavailableError as error:
        print(f"pgmj video: error: {error}", file=sys.stderr)
        return 2
    returns = ", ".join(f"{r:.1f}" for r in result["returns"])
    print(f"wrote {result['path']}: {result['frames']} frames, {result['width']}x{result['height']} "
          f"at {result['fps']:g} fps; episode returns {returns}")
    for times, finished in zip(result.get("lap_times", ()), result.get("finished", ())):
        laps = ", ".join(f"{t:.2f} s" for t in times) or "none"
        print(f"  laps: {laps}{'' if finished else ' (unfinished: the car left the track or ran out of time)'}")
    return 0
