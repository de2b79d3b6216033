"""N environments of one task stepped as one batch: the training loop's step and a native Gymnasium vector env.

    envs = gymnasium.make_vec("pgmj/CartPole-v1", num_envs=64, vectorization_mode="vector_entry_point")

`EnvBatch` is the step, written once: the training loop (`pgmj.training.loop`, B seeds × N envs of one task)
and `TaskVectorEnv` (Gymnasium's face, with its autoreset) both call it. Each control step is one call for the
envs that step:

| part                | how                                                                                  |
|---------------------|--------------------------------------------------------------------------------------|
| engine, batched     | a task with batched rules (``task.batched``) on MuJoCo, `BATCHED_MIN_ENVS` envs or more: N MjData of one MjModel (of N copies where the model's parameters follow the state: the slip tyre's springs), each env's control step the single env's `pgmj.tasks.base.MjStep` (the tyre's update, `mujoco.mj_step` × the substeps released from the GIL, the instability count), its envs shared between the calling thread and a persistent pool of `threads` − 1; actions to controls by the task's `batch_controls`, observation, reward and termination by its `batch_outcome` over qpos (N, nq) and qvel (N, nv): the same rule functions as the single env's |
| engine, bicycle     | the ``bicycle`` worlds: N envs of the task whose physics are the N envs of one `pgmj.tasks.bicycle.BicyclePhysics`, the equations of all N stepped by one RK4 over arrays (N, ...); each env's task sets its commands and reads its outcome |
| engine, per env     | any other task (the race, a per-env track), and any task below `BATCHED_MIN_ENVS` envs (8: there the single env's own step costs less than the batched engine's): N of the task's own environments, each stepped by its control step (`pgmj.tasks.base.Environment.transition`); one env is the single env itself |
| blow-ups            | the single env's test (a MuJoCo instability warning since the episode began, `MjStep.advance`, or a non-finite state) and rule, `pgmj.tasks.base.blowup`: discount 0, reward 0, the last finite observation, one `PhysicsBlowupWarning` naming the envs; the other engines' envs apply it themselves |
| time limit          | ``max_episode_steps``, by the single env's rule (`pgmj.tasks.base.at_time_limit`: steps ≥ the limit): ``truncated`` when an episode reaches it, as Gymnasium's TimeLimit (a termination on that step is ``terminated`` too: the training loop's discount 0, the single env's order) |
| resets              | env i's start from its own RandomState: ``reset_env(i, seed)`` seeds it (the training loop: `episode_seed(seed, episode)`); the task's own reset, on a template environment copied into env i's MjData (`mj_copyData`) for the batched engine |

`TaskVectorEnv`: Gymnasium 1.x's next-step autoreset (``metadata["autoreset_mode"]``: the step after an episode
ends resets that env, with reward 0); ``reset(seed=s)`` seeds env i with s + i, ``reset(seed=[s_0, ..., s_N-1])``
each with its own, as SyncVectorEnv does; ``tracks=[...]`` gives env i the race track ``tracks[i]``. Each env's
trajectory is that of `pgmj.tasks.gym_env.TaskEnv` under Gymnasium's SyncVectorEnv, bit for bit (tests/test_vector.py).

Why not `mujoco.rollout`: it returns the state but not the solver's warm start, so a model with contacts (the car)
would not step as the single env does; and per env, the Python call of mj_step costs under a microsecond against
10-150 µs of physics (scripts/bench_vector.py measures both).
"""

import copy
import math
import os
from concurrent.futures import ThreadPoolExecutor

import gymnasium
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pgmj.tasks.base import Environment, MjStep, at_time_limit, blowup, check_actions
from pgmj.tasks.gym_env import space_of
from pgmj.tasks.tyre import LoadFollowingTyre

_CTRL = int(mujoco.mjtState.mjSTATE_CTRL)
_QPOS_QVEL = int(mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL)
# Below this many environments a step runs in the calling thread: a pool's hand-off costs more than it saves.
POOL_MIN_ENVS = 8
# Below this many environments a task with batched rules steps as N of its own single envs (the per-env engine):
# each env's row costs the batched engine about as much Python as the single env's scalar rules do, and its
# array calls a fixed 10-15 µs more a step (one thread, µs a batch step, batched / per env: cart-pole 27 / 18 at
# N = 1, 64 / 59 at 4, 114 / 114 at 8; the lane 96 / 86 at 1, 329 / 338 at 4).
BATCHED_MIN_ENVS = 8


def flat_observation(observation) -> np.ndarray:
    """A dm_env observation (a mapping of arrays) as one float64 vector, in its keys' order."""
    values = list(observation.values())
    if len(values) == 1:
        return np.asarray(values[0], dtype=np.float64).ravel()
    return np.concatenate([np.asarray(value, dtype=np.float64).ravel() for value in values])


class BatchedEngine:
    """The N envs of a task with batched rules on MuJoCo (see the module doc)."""

    def __init__(self, template, num_envs: int, threads: int):
        self.template = template
        physics = template.physics
        self._model, self._template_data = physics.model.ptr, physics.data.ptr
        self._sub_steps = template.n_sub_steps
        has_tyre = getattr(physics, "tyre", None) is not None
        self._models = [copy.copy(self._model) if has_tyre else self._model for _ in range(num_envs)]
        self._datas = [mujoco.MjData(model) for model in self._models]
        # each env's control step (`pgmj.tasks.base.MjStep`: its tyre's update, the substeps, the instability count)
        self._steps = [MjStep(m, d, self._sub_steps, LoadFollowingTyre(m, d) if has_tyre else None)
                       for m, d in zip(self._models, self._datas)]
        self._variables = [[] for _ in range(num_envs)]  # each env's task.episode_variables()
        model = self._model
        # qpos and qvel of every env, side by side: one mj_getState a step writes an env's row
        self._state = np.zeros((num_envs, model.nq + model.nv))
        self._qpos, self._qvel = self._state[:, :model.nq], self._state[:, model.nq:]
        self._ctrl = np.zeros((num_envs, model.nu))
        self._unstable = np.zeros(num_envs, bool)
        use_pool = threads > 1 and num_envs >= POOL_MIN_ENVS
        self._threads = threads if use_pool else 1
        # the calling thread steps one share of the envs itself, the pool's threads the others
        self._pool = ThreadPoolExecutor(threads - 1, thread_name_prefix="pgmj-vector") if use_pool else None

    def reset_env(self, i: int, random) -> np.ndarray:
        template = self.template
        template.task.random = random
        observation = flat_observation(template.reset().observation)
        mujoco.mj_copyData(self._datas[i], self._model, self._template_data)
        step = self._steps[i]
        if step.tyre is not None:
            step.tyre.reset()  # the springs at the static load, as the template's reset left its own
        self._variables[i] = template.task.episode_variables()
        mujoco.mj_getState(self._model, self._datas[i], self._state[i], _QPOS_QVEL)
        step.begin()
        return observation

    def _step_rows(self, rows):
        models, datas, steps, ctrl, state, unstable = (self._models, self._datas, self._steps, self._ctrl,
                                                       self._state, self._unstable)
        set_state, get_state = mujoco.mj_setState, mujoco.mj_getState
        for i in rows:
            model, data = models[i], datas[i]
            set_state(model, data, ctrl[i], _CTRL)
            if steps[i].advance():
                unstable[i] = True
            get_state(model, data, state[i], _QPOS_QVEL)

    def step(self, rows: np.ndarray, actions):
        """(observations, rewards, terminated, ended by the task with discount 1: none) of the envs `rows` after one
        control step by `actions`."""
        task = self.template.task
        listed = rows.tolist()
        variables = [self._variables[i] for i in listed]
        ctrl = self._ctrl[rows]
        task.batch_controls(actions, ctrl, variables, self.template.physics)
        self._ctrl[rows] = ctrl
        if self._pool is None or len(listed) < POOL_MIN_ENVS:
            self._step_rows(listed)
        else:
            chunks = [listed[k::self._threads] for k in range(self._threads)]
            futures = [self._pool.submit(self._step_rows, chunk) for chunk in chunks[1:]]
            self._step_rows(chunks[0])
            for future in futures:
                future.result()
        state, nq = self._state[rows], self._qpos.shape[1]  # the rows' qpos and qvel, one copy
        observations, rewards, terminated = task.batch_outcome(state[:, :nq], state[:, nq:], ctrl, variables)
        observations, rewards = observations.reshape(len(rows), -1), np.array(rewards, np.float64)
        # only the rows that stepped can be unstable; the whole batch's finiteness at once: one reduction a step
        if self._unstable.any() or not np.isfinite(state).all():
            blown = self._unstable[rows] | ~np.isfinite(state).all(axis=1)
            self._unstable[rows] = False
            envs = rows[blown].tolist()
            reward, _, observations[blown] = blowup(  # its discount 0: terminated
                self.last_observations[rows[blown]], f"{type(task).__name__} in envs {envs} of a batch",
                [self._datas[i].time for i in envs], stacklevel=3)
            rewards[blown], terminated = reward, terminated | blown
        return observations, rewards, terminated, np.zeros(len(rows), bool)

    def close(self):
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None


class EnvEngine:
    """N of the task's own environments, each stepped by its control step (see the module doc)."""

    def __init__(self, envs):
        self.envs = envs
        self.template = envs[0]

    def reset_env(self, i: int, random) -> np.ndarray:
        env = self.envs[i]
        env.task.random = random
        return flat_observation(env.reset().observation)

    def step(self, rows: np.ndarray, actions):
        """(observations, rewards, terminated, ended by the task with discount 1) of the envs `rows`; a blow-up is
        the env's own (`pgmj.tasks.base.Environment.transition`: discount 0, reward 0, the last finite observation)."""
        envs, discrete = self.envs, not self.template.action_spec().shape
        n = len(rows)
        observations, rewards = None, np.zeros(n)
        terminated, finished = np.zeros(n, bool), np.zeros(n, bool)
        for k, i in enumerate(rows.tolist()):
            action = actions[k]
            if discrete and isinstance(action, np.integer):
                action = int(action)
            reward, discount, observation = envs[i].transition(action)
            flat = flat_observation(observation)
            if observations is None:
                observations = np.empty((n, flat.size))
            observations[k] = flat
            rewards[k] = reward
            terminated[k], finished[k] = discount == 0.0, discount == 1.0
        return observations, rewards, terminated, finished

    def step_info(self, i: int) -> dict:
        """Env i's task's ``step_info()`` (the race's laps, lap times, progress), {} for a task without one."""
        step_info = getattr(self.envs[i].task, "step_info", None)
        return step_info() if step_info is not None else {}

    def close(self):
        for env in self.envs:
            env.close()


class BicycleEngine(EnvEngine):
    """N envs of a ``bicycle`` task whose physics are the N envs of one `pgmj.tasks.bicycle.BicyclePhysics`: each
    env's task sets its commands and reads its outcome, and one call steps the equations of all of them."""

    def __init__(self, envs, physics):
        super().__init__(envs)
        self.physics = physics

    def step(self, rows: np.ndarray, actions):
        envs, discrete = self.envs, not self.template.action_spec().shape
        listed = rows.tolist()
        for k, i in enumerate(listed):
            action = actions[k]
            envs[i].command(int(action) if discrete and isinstance(action, np.integer) else action)
        self.physics.step(self.template.n_sub_steps, rows)
        n = len(listed)
        observations, rewards = None, np.zeros(n)
        terminated, finished = np.zeros(n, bool), np.zeros(n, bool)
        for k, i in enumerate(listed):
            reward, discount, observation = envs[i].outcome()
            flat = flat_observation(observation)
            if observations is None:
                observations = np.empty((n, flat.size))
            observations[k], rewards[k] = flat, reward
            terminated[k], finished[k] = discount == 0.0, discount == 1.0
        return observations, rewards, terminated, finished


class EnvBatch:
    """N environments of ``domain/task``, stepped together (see the module doc).

    Args:
      domain, task: as `pgmj.tasks.load`.
      num_envs: N.
      max_episode_steps: the episode length in control steps (None: no time limit).
      threads: the batched engine's pool size (default: the CPUs this process may use); 1 steps in this thread.
      env_kwargs: N dicts of task keyword arguments, one an env, over `task_kwargs` (e.g. each env's ``track``);
        an env of its own kwargs is stepped by the per-env engine.
      **task_kwargs: the task's keyword arguments (its own time limit is replaced by `max_episode_steps`).
    """

    def __init__(self, domain: str, task: str, num_envs: int, max_episode_steps=None, threads=None,
                 env_kwargs=None, **task_kwargs):
        from pgmj.tasks import load

        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or
                                              not isinstance(max_episode_steps, (int, np.integer)) or
                                              max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        if env_kwargs is not None and len(env_kwargs) != num_envs:
            raise ValueError(f"env_kwargs must give {num_envs} envs' keyword arguments, got {len(env_kwargs)}")
        self.num_envs, self.max_episode_steps = int(num_envs), max_episode_steps
        self._step_limit = math.inf if max_episode_steps is None else int(max_episode_steps)
        task_kwargs = {**task_kwargs, "time_limit": math.inf}  # the limit is this batch's (`max_episode_steps`)
        template = load(domain, task, task_kwargs=task_kwargs)
        self.action_spec, self.observation_spec = template.action_spec(), template.observation_spec()
        self.control_timestep = template.control_timestep()
        kwargs = env_kwargs or [{}] * self.num_envs
        if (env_kwargs is None and template.task.batched and isinstance(template, Environment)
                and self.num_envs >= BATCHED_MIN_ENVS):
            threads = len(os.sched_getaffinity(0)) if threads is None else int(threads)
            self.engine = BatchedEngine(template, self.num_envs, threads)
        elif domain == "bicycle":
            from pgmj.tasks.bicycle import DEFAULT_MODEL, BicyclePhysics

            physics = BicyclePhysics(task_kwargs.get("model", DEFAULT_MODEL), self.num_envs)
            self.engine = BicycleEngine([load(domain, task, task_kwargs={**task_kwargs, **extra, "physics": physics.env(i)})
                                         for i, extra in enumerate(kwargs)], physics)
        else:
            self.engine = EnvEngine([template if not kwargs[0] else load(domain, task, task_kwargs={
                **task_kwargs, **kwargs[0]})] + [load(domain, task, task_kwargs={**task_kwargs, **extra})
                                                 for extra in kwargs[1:]])
        self.randoms = [np.random.RandomState() for _ in range(self.num_envs)]
        self.steps = np.zeros(self.num_envs, np.int64)
        self.observations = None  # each env's last observation (N, d), float64 (the batched engine's too)
        self.steps_taken = 0  # env steps since the batch was made (the benchmarks' count)

    @property
    def template(self):
        """An environment of the task (the batched engine's template, the per-env engine's first)."""
        return self.engine.template

    def reset_env(self, i: int, seed=None) -> np.ndarray:
        """Env i's next episode from its own RandomState (seeded with `seed` unless None); its first observation."""
        if seed is not None:
            self.randoms[i].seed(seed)
        observation = self.engine.reset_env(i, self.randoms[i])
        if self.observations is None:
            self.observations = np.zeros((self.num_envs, observation.size))
            self.engine.last_observations = self.observations
        self.observations[i] = observation
        self.steps[i] = 0
        return observation

    def step(self, rows, actions):
        """One control step of the envs `rows` (indices) by `actions` (one a row, as the action spec):
        (observations (n, d) float64, rewards (n,), terminated (n,), truncated (n,)). Raises ValueError for a bad
        action, before any env steps (the batched engine; the per-env one checks each env's before it steps)."""
        rows = np.asarray(rows, dtype=np.intp)
        observations, rewards, terminated, finished = self.engine.step(rows, actions)
        steps = self.steps[rows] + 1
        self.steps[rows] = steps
        self.steps_taken += len(rows)
        truncated = finished | at_time_limit(steps, self._step_limit)  # with a termination too, as TimeLimit
        self.observations[rows] = observations
        return observations, rewards, terminated, truncated

    def step_info(self, i: int) -> dict:
        """Env i's task's ``step_info()`` after its last step (the race's laps, lap times, progress); {} for a task
        without one."""
        step_info = getattr(self.engine, "step_info", None)
        return step_info(i) if step_info is not None else {}

    def close(self):
        self.engine.close()


class TaskVectorEnv(VectorEnv):
    """N environments of ``domain/task`` as one `gymnasium.vector.VectorEnv` over an `EnvBatch` (see the module doc).

    Args:
      domain, task: as `pgmj.tasks.load`.
      num_envs: N.
      max_episode_steps: the episode length (None: no time limit); the id passes its own.
      threads: the pool's size (default: the CPUs this process may use); 1 steps in the calling thread.
      tracks: N race tracks (names, seeds, CSV paths or `Track`s), env i's ``track`` (tasks that take one).
      **task_kwargs: the task's keyword arguments, as `TaskEnv`'s.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, domain: str, task: str, num_envs: int, max_episode_steps=None, threads=None, render_mode=None,
                 tracks=None, **task_kwargs):
        if render_mode is not None:
            raise ValueError("TaskVectorEnv does not render; make_vec(..., vectorization_mode='sync') renders each env")
        task_kwargs.pop("time_limit", None)
        env_kwargs = None
        if tracks is not None:
            if isinstance(tracks, (str, bytes)) or not hasattr(tracks, "__len__") or len(tracks) != num_envs:
                raise ValueError(f"tracks must be a list of {num_envs} tracks, one an env, got {tracks!r}")
            env_kwargs = [{"track": track} for track in tracks]
        self._batch = EnvBatch(domain, task, num_envs, max_episode_steps, threads, env_kwargs, **task_kwargs)
        self.num_envs, self.max_episode_steps = num_envs, max_episode_steps
        self.render_mode = None
        self.metadata = {**TaskVectorEnv.metadata, "render_fps": 1.0 / self._batch.control_timestep}
        spec = self._batch.observation_spec
        self._keys = list(spec) if len(spec) > 1 else None
        self.single_observation_space = space_of(spec if self._keys else next(iter(spec.values())))
        self.single_action_space = space_of(self._batch.action_spec)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        if self._keys:  # a Dict observation: each key's slice of the flat vector
            sizes = [int(np.prod(spec[key].shape)) for key in self._keys]
            ends = np.cumsum(sizes)
            self._slices = {key: (slice(end - size, end), spec[key].shape, spec[key].dtype)
                            for key, size, end in zip(self._keys, sizes, ends)}
        self._step_info = getattr(self._batch.engine, "step_info", None)
        if self._step_info is not None and not hasattr(self._batch.template.task, "step_info"):
            self._step_info = None
        self._autoreset = np.zeros(num_envs, bool)
        self._has_reset = False

    def _observation(self, flat):
        if self._keys is None:
            return flat.reshape((len(flat), *self.single_observation_space.shape)).astype(
                self.single_observation_space.dtype, copy=False)
        return {key: flat[:, where].reshape((len(flat), *shape)).astype(dtype, copy=False)
                for key, (where, shape, dtype) in self._slices.items()}

    def reset(self, *, seed=None, options=None):
        seeds = None
        if seed is not None:
            if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
                seeds = [int(seed) + i for i in range(self.num_envs)]
            else:
                seeds = list(seed)
                if len(seeds) != self.num_envs:
                    raise ValueError(f"seed must be an int or a list of {self.num_envs} ints, got {len(seeds)}")
        super().reset(seed=None if seeds is None else seeds[0])
        for i in range(self.num_envs):
            self._batch.reset_env(i, None if seeds is None else seeds[i])
        self._autoreset[:] = False
        self._has_reset = True
        return self._observation(self._batch.observations.copy()), self._infos()

    def _infos(self) -> dict:
        """Gymnasium's vector info of every env's ``step_info()`` (each key with its ``_key`` mask), or {}."""
        infos = {}
        if self._step_info is not None:
            for i in range(self.num_envs):
                infos = self._add_info(infos, self._step_info(i), i)
        return infos

    def step(self, actions):
        if not self._has_reset:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        batch = self._batch
        stepping = np.flatnonzero(~self._autoreset)
        if isinstance(actions, dict) or len(actions) != self.num_envs:
            raise ValueError(f"actions must hold {self.num_envs} actions, one an env")
        observations = np.empty_like(batch.observations)
        rewards = np.zeros(self.num_envs)
        terminated, truncated = np.zeros(self.num_envs, bool), np.zeros(self.num_envs, bool)
        if len(stepping):
            check_actions(actions, batch.action_spec, self.num_envs)  # every env's, before any env steps
            step_actions = np.asarray(actions)[stepping]
            stepped = batch.step(stepping, step_actions)
            observations[stepping], rewards[stepping], terminated[stepping], truncated[stepping] = stepped
        for i in np.flatnonzero(self._autoreset).tolist():
            observations[i] = batch.reset_env(i)
        self._autoreset = terminated | truncated
        return self._observation(observations), rewards, terminated, truncated, self._infos()

    def close_extras(self, **kwargs):
        self._batch.close()
