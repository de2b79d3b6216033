"""Environments behind one small interface for the training loop: dm_control tasks and Gymnasium ids.

| task string        | made by                                  | adapter          |
|--------------------|------------------------------------------|------------------|
| ``domain/task``    | `pgmj.tasks.load` (+ an optional wrapper) | `DmEnvironment`  |
| ``gym:ID``         | `gymnasium.make`                          | `GymEnvironment` |

Both give ``reset(seed) -> observation vector`` and ``step(action) ->
(observation vector, reward, discount, last)``, with the task's action spec.

The training loop steps its B seeds × N envs through `env_rows`: ``reset(row, seed) -> observation`` and
``step(rows, actions) -> (observations, rewards, discounts, lasts)`` over arrays, one call a step:

| task string                    | rows                                                                     |
|--------------------------------|--------------------------------------------------------------------------|
| ``domain/task``                | `TaskRows`: one `pgmj.tasks.vector.EnvBatch` of B·N envs (batched rules on N MjData where the task has them) |
| ``gym:ID``, or an env_wrapper  | `AdapterRows`: B·N of the adapters above, stepped one by one             |
"""

import functools
import importlib
import json
import math
from typing import NamedTuple

import numpy as np

from pgmj.agents.policies import observation_size, observation_vector


GYM_SEED_MODULUS = 2**31  # `GymEnvironment.reset` takes its seed modulo this (Gymnasium's seeds are 32-bit signed)


def episode_seed(seed: int, episode: int) -> int:
    return int(np.random.SeedSequence([seed, episode]).generate_state(1)[0])


class DmEnvironment:
    """A dm_env environment with a dm_control task: `pgmj.tasks.load`'s, or a wrapper of it that exposes the same
    ``task`` (whose RandomState the episode seeds set) and ``step_limit`` (the episode length in control steps,
    inf for none), as `pgmj.study.transfer.CartPoleView` does."""

    def __init__(self, env):
        for name in ("task", "step_limit"):
            if not hasattr(env, name):
                raise ValueError(f"{type(env).__name__} has no {name!r}: an env_wrapper must keep the wrapped "
                                 f"environment's task and step_limit (see pgmj.study.transfer.CartPoleView)")
        self.env = env
        self.action_spec = env.action_spec()
        self.observation_size = observation_size(env.observation_spec())
        limit = env.step_limit
        self.step_limit = int(limit) if math.isfinite(limit) else None

    def reset(self, seed: int | None) -> np.ndarray:
        """The first observation; `seed` reseeds the task's RandomState (None: it goes on from where it is)."""
        if seed is not None:
            self.env.task.random.seed(seed)
        return observation_vector(self.env.reset().observation)

    def step(self, action):
        timestep = self.env.step(action)
        return observation_vector(timestep.observation), float(timestep.reward), float(timestep.discount), timestep.last()

    def info(self) -> dict:
        """The task's `step_info()` of the last step (the race's laps, lap times, progress), with ``is_success``
        (every lap driven) where the task counts laps; {} for a task without one."""
        task = self.env.task
        info = dict(getattr(task, "step_info", dict)())
        if "is_success" not in info and "laps" in info and hasattr(task, "laps"):
            info["is_success"] = info["laps"] >= task.laps
        return info


class GymEnvironment:
    def __init__(self, gym_id: str):
        import gymnasium
        from dm_env import specs

        import pgmj.tasks.gym_ids  # noqa: F401

        self.env = gymnasium.make(gym_id)
        self._space = self.env.observation_space
        self.observation_size = int(gymnasium.spaces.flatdim(self._space))
        space = self.env.action_space
        if isinstance(space, gymnasium.spaces.Discrete):
            self.action_spec = specs.DiscreteArray(int(space.n))
        elif isinstance(space, gymnasium.spaces.Box):
            self.action_spec = specs.BoundedArray(space.shape, np.float64, space.low.astype(np.float64),
                                                  space.high.astype(np.float64))
        else:
            raise ValueError(f"{gym_id}: pgmj's agents need a Discrete or Box action space, got {space}")
        self._flatten = gymnasium.spaces.flatten
        self.step_limit = self.env.spec.max_episode_steps

    def _vector(self, observation):
        return np.asarray(self._flatten(self._space, observation), dtype=np.float32).ravel()

    def reset(self, seed: int | None) -> np.ndarray:
        observation, _ = self.env.reset(seed=None if seed is None else seed % GYM_SEED_MODULUS)
        return self._vector(observation)

    def step(self, action):
        if isinstance(action, np.ndarray):
            action = action.astype(self.env.action_space.dtype)
        observation, reward, terminated, truncated, self._info = self.env.step(action)
        return self._vector(observation), float(reward), 0.0 if terminated else 1.0, bool(terminated or truncated)

    def info(self) -> dict:
        """The last step's Gymnasium info."""
        return dict(getattr(self, "_info", {}))


class TaskRows:
    """B·N envs of one pgmj task for the training loop, as one `pgmj.tasks.vector.EnvBatch`."""

    def __init__(self, config, num_envs: int, step_limit: int | None, threads: int | None = None):
        from pgmj.tasks import parse_task
        from pgmj.tasks.vector import EnvBatch

        self.batch = EnvBatch(*parse_task(config.task), num_envs, max_episode_steps=step_limit, threads=threads,
                              **config.task_kwargs)

    def reset(self, row: int, seed: int | None) -> np.ndarray:
        return self.batch.reset_env(row, seed).astype(np.float32)

    def step(self, rows, actions):
        observations, rewards, terminated, truncated = self.batch.step(rows, actions)
        return observations.astype(np.float32), rewards, np.where(terminated, 0.0, 1.0), terminated | truncated

    def info(self, row: int) -> dict:
        """Env `row`'s task's ``step_info()`` after its last step ({} for a task without one)."""
        return self.batch.step_info(row)

    def close(self):
        self.batch.close()


class AdapterRows:
    """B·N adapters (`DmEnvironment`, `GymEnvironment`) stepped one by one, behind `TaskRows`'s interface."""

    def __init__(self, adapters):
        self.adapters = adapters

    def reset(self, row: int, seed: int | None) -> np.ndarray:
        return self.adapters[row].reset(seed)

    def step(self, rows, actions):
        results = [self.adapters[row].step(action) for row, action in zip(np.asarray(rows).tolist(), actions)]
        observations, rewards, discounts, lasts = zip(*results)
        return np.stack(observations), np.array(rewards), np.array(discounts), np.array(lasts, bool)

    def info(self, row: int) -> dict:
        """Adapter `row`'s task's ``step_info()`` after its last step ({} for a task without one)."""
        adapter = self.adapters[row]
        step_info = getattr(getattr(getattr(adapter, "env", None), "task", None), "step_info", None)
        return dict(step_info()) if step_info is not None else {}

    def close(self):
        pass


def steps_as_one_batch(config) -> bool:
    """A run whose envs `env_rows` steps as one `TaskRows` batch (a pgmj task without an env_wrapper): it needs
    no adapter of its own, only its task's `TaskShape`."""
    return not config.task.startswith("gym:") and config.env_wrapper is None


class TaskShape(NamedTuple):
    """What the loop and a run's files need of a task that `TaskRows` steps: an adapter's three attributes."""
    observation_size: int
    action_spec: object
    step_limit: int | None


def task_shape(config) -> TaskShape:
    """The `TaskShape` of `config`'s task (a pgmj task, `steps_as_one_batch`), from one environment built per task
    and keyword arguments in this process (every seed of a batch shares it): B seeds build one, not B."""
    return _task_shape(config.task, json.dumps(config.task_kwargs, sort_keys=True))


@functools.lru_cache(maxsize=32)
def _task_shape(task: str, task_kwargs: str) -> TaskShape:
    from pgmj.tasks import load, parse_task

    env = DmEnvironment(load(*parse_task(task), task_kwargs=json.loads(task_kwargs)))
    try:
        return TaskShape(env.observation_size, env.action_spec, env.step_limit)
    finally:
        env.env.close()


def env_rows(configs, environments, envs: int, step_limit: int | None, threads: int | None = None):
    """The loop's B·N envs (row b·N + n: seed b's env n) of `configs` (B TrainConfigs of one group), whose
    `environments` (their runs' adapters, `make_environment`) serve as each seed's env 0 where adapters step
    (a batch of `TaskRows` needs none: they may be `TaskShape`s)."""
    first = configs[0]
    if steps_as_one_batch(first):
        return TaskRows(first, len(configs) * envs, step_limit, threads)
    adapters = []
    for config, environment in zip(configs, environments):
        adapters += [environment] + [make_environment(config, config.seed) for _ in range(envs - 1)]
    return AdapterRows(adapters)


def import_function(dotted: str):
    module_name, _, function_name = dotted.partition(":")
    try:
        function = getattr(importlib.import_module(module_name), function_name)
    except (ImportError, AttributeError) as error:
        raise ValueError(f"cannot import env_wrapper {dotted!r}: {error}") from None
    return function


def make_environment(config, seed: int = 0):
    """The environment of a `pgmj.training.loop.TrainConfig` (its task and env_wrapper), seeded."""
    if config.task.startswith("gym:"):
        if config.env_wrapper is not None:
            raise ValueError("env_wrapper wraps dm_control tasks; it cannot be used with a gym: task")
        return GymEnvironment(config.task[4:])
    from pgmj.tasks import load, parse_task

    env = load(*parse_task(config.task), task_kwargs={**config.task_kwargs, "random": seed})
    if config.env_wrapper is not None:
        env = wrapped(env, config.env_wrapper)
    return DmEnvironment(env)


def wrapped(env, dotted: str):
    """``MODULE:FUNCTION``(env), which must give a dm_env environment back; one sentence otherwise."""
    function = import_function(dotted)
    if not callable(function):
        raise ValueError(f"env_wrapper {dotted!r} is a {type(function).__name__}, not a function of an environment")
    try:
        result = function(env)
    except TypeError as error:  # e.g. os:getcwd, which takes no environment
        raise ValueError(f"env_wrapper {dotted!r} cannot be called with an environment ({error})") from None
    missing = [name for name in ("reset", "step", "action_spec", "observation_spec") if not hasattr(result, name)]
    if missing:
        raise ValueError(f"env_wrapper {dotted!r} returned a {type(result).__name__}, not a dm_env environment "
                         f"(it has no {missing[0]})")
    return result
