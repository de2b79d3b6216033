"""pgmj's tasks as `gymnasium.Env`s: the task's own control step (`pgmj.tasks.base.Environment.transition`)
behind Gymnasium's API, with no adapter layer in between.

| Gymnasium             | from the dm_control task                                                        |
|-----------------------|---------------------------------------------------------------------------------|
| observation_space     | the task's one observation array as a Box (e.g. ``state``), or a Dict of Boxes  |
| action_space          | DiscreteArray n -> Discrete(n); BoundedArray -> Box(minimum, maximum), float64  |
| terminated            | the step's discount is 0 (the task's termination, or a physics blow-up)         |
| truncated             | Gymnasium's TimeLimit (the id's ``max_episode_steps``); the task itself has none |
| reset(seed=s)         | reseeds the task's RandomState with s (dm_control tasks draw their starts from it) |
| metadata render_fps   | 1 / control_timestep, this instance's own (no class-level value shared by ids)  |
| info                  | the task's ``step_info()`` where it has one (the race: laps, lap times, progress), else empty |
| render                | ``rgb_array`` or ``depth_array``: `dm_control.mujoco.Physics.render(**render_kwargs)`, by default from the car's ``follow_car`` camera where the model has one; a reference world (``bicycle/*``) draws the MuJoCo car posed at its state; the race draws its racing line too (`Race.scene_decoration`) |

Shimmy (`shimmy.DmControlCompatibilityV0`) adapts any dm_env; this class is the same mapping for pgmj's
tasks without Shimmy's per-step conversions (measured by scripts/bench_env.py), and with an episode length
that Gymnasium's ``max_episode_steps`` sets: the task is built without a time limit unless ``time_limit`` is
passed, so ``gymnasium.make(id, max_episode_steps=n)`` runs n steps.
"""

import math
from typing import Any

import gymnasium
import numpy as np
from dm_env import specs

from pgmj.rendering import track_view

RENDER_MODES = ("rgb_array", "depth_array")


def space_of(spec: specs.Array | dict) -> gymnasium.spaces.Space:
    """The Gymnasium space of a dm_env spec (as Shimmy's ``dm_spec2gym_space``: the same bounds and dtypes)."""
    if isinstance(spec, dict):
        return gymnasium.spaces.Dict({name: space_of(value) for name, value in spec.items()})
    if isinstance(spec, specs.DiscreteArray):
        return gymnasium.spaces.Discrete(spec.num_values)
    if isinstance(spec, specs.BoundedArray):
        low = np.broadcast_to(spec.minimum, spec.shape).astype(spec.dtype)
        high = np.broadcast_to(spec.maximum, spec.shape).astype(spec.dtype)
        return gymnasium.spaces.Box(low, high, spec.shape, spec.dtype)
    return gymnasium.spaces.Box(-np.inf, np.inf, spec.shape, spec.dtype)


class TaskEnv(gymnasium.Env):
    """A pgmj task (``domain/task``) as a `gymnasium.Env` (see the module doc).

    Args:
      domain, task: as `pgmj.tasks.load`.
      render_mode: None, "rgb_array" or "depth_array".
      render_kwargs: keyword arguments of dm_control's ``Physics.render`` (height, width, camera_id, ...).
      **task_kwargs: the task's keyword arguments (e.g. ``tyre``, ``theta_threshold``); ``time_limit`` gives the
        task its own time limit (a final step with discount 1 is then ``truncated``).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": None}  # render_fps: set per instance

    def __init__(self, domain: str, task: str, render_mode: str | None = None,
                 render_kwargs: dict[str, Any] | None = None, **task_kwargs: Any):
        from pgmj.tasks import load

        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {', '.join(RENDER_MODES)}, got {render_mode!r}")
        task_kwargs.setdefault("time_limit", math.inf)  # Gymnasium's TimeLimit truncates (max_episode_steps)
        self._env = load(domain, task, task_kwargs=task_kwargs)
        self.render_mode = render_mode
        self.render_kwargs = dict(render_kwargs or {})
        self._default_camera = None  # found at the first render
        self.metadata = {**TaskEnv.metadata, "render_fps": 1.0 / self._env.control_timestep()}
        observation_spec = self._env.observation_spec()
        self._key = next(iter(observation_spec)) if len(observation_spec) == 1 else None
        self.observation_space = space_of(observation_spec if self._key is None else observation_spec[self._key])
        self.action_space = space_of(self._env.action_spec())
        self._step_info = getattr(self._env.task, "step_info", dict)  # e.g. the race's laps and lap times

    @property
    def dm_env(self):
        """The dm_control Environment this env steps (`pgmj.tasks.base.Environment`)."""
        return self._env

    @property
    def physics(self):
        return self._env.physics

    @property
    def task(self):
        return self._env.task

    @property
    def dt(self) -> float:
        """Seconds of simulated time a step (the task's control timestep)."""
        return self._env.control_timestep()

    def _observation(self, observation):
        return observation[self._key] if self._key is not None else dict(observation)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self._env.task.random.seed(seed)
        return self._observation(self._env.reset().observation), self._step_info()

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        reward, discount, observation = self._env.transition(action)
        if discount is None:
            return self._observation(observation), reward, False, False, self._step_info()
        return self._observation(observation), reward, discount == 0.0, discount != 0.0, self._step_info()

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() was called without a render_mode; pass render_mode='rgb_array' to make")
            return None
        physics = self._env.physics
        kwargs = self.render_kwargs
        if "camera_id" not in kwargs:  # the car on a track: the camera that follows it (`pgmj.rendering.track_view`)
            if self._default_camera is None:  # a reference world's frames show the MuJoCo car posed at its state
                scene = physics.posed() if hasattr(physics, "posed") else physics
                self._default_camera = track_view.default_camera(scene.model.ptr)
            kwargs = {**kwargs, "camera_id": self._default_camera}
        task = self._env.task
        if hasattr(task, "scene_decoration") and "scene_callback" not in kwargs:  # the race: its racing line
            kwargs = {**kwargs, "scene_callback": task.scene_decoration()}
        return physics.render(depth=self.render_mode == "depth_array", **kwargs)

    def close(self) -> None:
        self._env.close()
