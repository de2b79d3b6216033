"""A native Gymnasium vector env: N copies of a pgmj task, their physics stepped together, their rules batched.

    envs = gymnasium.make_vec("pgmj/CartPole-v1", num_envs=64, vectorization_mode="vector_entry_point")

Each control step is one call for all N environments:

| part                | how                                                                                  |
|---------------------|--------------------------------------------------------------------------------------|
| actions -> controls | the task's `batch_controls`, over arrays (N, ...)                                    |
| physics             | N MjData of one MjModel (of N copies where the model's parameters follow the state: the slip tyre's springs), each `mujoco.mj_step` (the task's substeps) released from the GIL, split over a persistent thread pool |
| observation, reward, termination | the task's `batch_outcome` over qpos (N, nq) and qvel (N, nv): the same rule functions as the single env's |
| resets              | the task's own reset (`pgmj.tasks.base.Environment.reset`) on a template environment, copied into the env's MjData (`mj_copyData`) |
| time limit          | ``max_episode_steps`` (the id's): ``truncated`` when an episode reaches it, as Gymnasium's TimeLimit |
| autoreset           | Gymnasium 1.x's next-step mode (``metadata["autoreset_mode"]``): the step after an episode ends resets that env, with reward 0 |
| seeds               | ``reset(seed=s)`` seeds env i's task stream with s + i, as SyncVectorEnv seeds its envs |

So each env's trajectory is that of `pgmj.tasks.gym_env.TaskEnv` under Gymnasium's SyncVectorEnv, bit for bit
(tests/test_vector.py). Why not `mujoco.rollout`: it returns the state but not the solver's warm start, so a
model with contacts (the car) would not step as the single env does; and per env, the Python call of mj_step
costs under a microsecond against 10-150 µs of physics (scripts/bench_vector.py measures both).

Tasks with batched rules (``task.batched``) on MuJoCo: cartpole's ``balance``, ``balance_v0``,
``balance_continuous``, ``swingup``, and f1tenth's ``lane`` and ``lane_continuous`` (`pgmj.tasks.gym_ids.VECTOR_IDS`).
Any other task raises ValueError; Gymnasium's ``"sync"`` mode steps it.
"""

import copy
import math
import os
import warnings
from concurrent.futures import ThreadPoolExecutor

import gymnasium
import mujoco
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pgmj.tasks.base import INSTABILITY_SLICE, PhysicsBlowupWarning
from pgmj.tasks.gym_env import space_of
from pgmj.tasks.tyre import LoadFollowingTyre

_CTRL = int(mujoco.mjtState.mjSTATE_CTRL)
_QPOS_QVEL = int(mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL)
# Below this many environments a step runs in the calling thread: a pool's hand-off costs more than it saves.
POOL_MIN_ENVS = 8


class TaskVectorEnv(VectorEnv):
    """N environments of ``domain/task`` as one `gymnasium.vector.VectorEnv` (see the module doc).

    Args:
      domain, task: as `pgmj.tasks.load`.
      num_envs: N.
      max_episode_steps: the episode length (None: no time limit); the id passes its own.
      threads: the pool's size (default: the CPUs this process may use); 1 steps in the calling thread.
      **task_kwargs: the task's keyword arguments, as `TaskEnv`'s.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, domain: str, task: str, num_envs: int, max_episode_steps=None, threads=None, render_mode=None,
                 **task_kwargs):
        from pgmj.tasks import load

        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if max_episode_steps is not None and not (isinstance(max_episode_steps, int) and max_episode_steps >= 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        if render_mode is not None:
            raise ValueError("TaskVectorEnv does not render; make_vec(..., vectorization_mode='sync') renders each env")
        task_kwargs.setdefault("time_limit", math.inf)
        self._template = template = load(domain, task, task_kwargs=task_kwargs)
        if not template.task.batched:
            raise ValueError(f"{domain}/{task} has no batched rules; use vectorization_mode='sync'")
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self.metadata = {**TaskVectorEnv.metadata, "render_fps": 1.0 / template.control_timestep()}
        observation_spec = template.observation_spec()
        if len(observation_spec) != 1:
            raise ValueError(f"{domain}/{task} has several observations; TaskVectorEnv batches one array")
        (self._key,) = observation_spec
        self.single_observation_space = space_of(observation_spec[self._key])
        self.single_action_space = space_of(template.action_spec())
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)

        physics = template.physics
        self._model, self._template_data = physics.model.ptr, physics.data.ptr
        self._sub_steps = template.n_sub_steps
        # A model whose parameters follow its state (the slip tyre's springs, `pgmj.tasks.tyre`) is one per env,
        # each with its own tyre updated before each step as the single env's `Physics.command` does.
        has_tyre = getattr(physics, "tyre", None) is not None
        self._models = [copy.copy(self._model) if has_tyre else self._model for _ in range(num_envs)]
        self._datas = [mujoco.MjData(model) for model in self._models]
        self._tyres = [LoadFollowingTyre(m, d) for m, d in zip(self._models, self._datas)] if has_tyre else None
        self._randoms = [np.random.RandomState() for _ in range(num_envs)]
        self._variables = [[] for _ in range(num_envs)]  # each env's task.episode_variables()
        model = self._model
        # qpos and qvel of every env, side by side: one mj_getState a step writes an env's row
        self._state = np.zeros((num_envs, model.nq + model.nv))
        self._qpos, self._qvel = self._state[:, :model.nq], self._state[:, model.nq:]
        self._ctrl = np.zeros((num_envs, model.nu))
        # each env's MuJoCo instability counters (views) and their total at its episode's start
        self._counters = [data.warning.number[INSTABILITY_SLICE] for data in self._datas]
        self._instabilities = [0] * num_envs
        self._unstable = np.zeros(num_envs, bool)
        self._observations = np.zeros((num_envs, *self.single_observation_space.shape))
        self._steps = np.zeros(num_envs, np.int64)
        self._autoreset = np.zeros(num_envs, bool)
        threads = len(os.sched_getaffinity(0)) if threads is None else int(threads)
        use_pool = threads > 1 and num_envs >= POOL_MIN_ENVS
        self._chunks = [range(k, num_envs, threads) for k in range(threads)] if use_pool else [range(num_envs)]
        self._pool = ThreadPoolExecutor(threads, thread_name_prefix="pgmj-vector") if use_pool else None
        self._has_reset = False

    def _reset_env(self, i: int) -> None:
        """Env i's next episode, started by the task's own reset from env i's stream."""
        template = self._template
        template.task.random = self._randoms[i]
        observation = template.reset().observation[self._key]
        mujoco.mj_copyData(self._datas[i], self._model, self._template_data)
        if self._tyres is not None:
            self._tyres[i].reset()  # the springs at the static load, as the template's reset left its own
        self._observations[i] = observation
        self._variables[i] = template.task.episode_variables()
        mujoco.mj_getState(self._model, self._datas[i], self._state[i], _QPOS_QVEL)
        self._instabilities[i] = sum(self._counters[i].tolist())
        self._steps[i] = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or {self.num_envs} ints, got {len(seeds)}")
            for random, value in zip(self._randoms, seeds):
                random.seed(value)
        for i in range(self.num_envs):
            self._reset_env(i)
        self._autoreset[:] = False
        self._has_reset = True
        return self._observations.copy(), {}

    def _step_chunk(self, chunk, stepping):
        """Steps the envs of `chunk` that are `stepping`: controls in, the task's substeps, qpos and qvel out, and
        the single env's instability test (a MuJoCo instability warning since the episode began)."""
        models, sub_steps, datas, ctrl, state = self._models, self._sub_steps, self._datas, self._ctrl, self._state
        counters, instabilities, unstable, tyres = self._counters, self._instabilities, self._unstable, self._tyres
        set_state, get_state, step = mujoco.mj_setState, mujoco.mj_getState, mujoco.mj_step
        for i in chunk:
            if stepping[i]:
                model, data = models[i], datas[i]
                if tyres is not None:
                    tyres[i].update()
                set_state(model, data, ctrl[i], _CTRL)
                step(model, data, sub_steps)
                get_state(model, data, state[i], _QPOS_QVEL)
                count = sum(counters[i].tolist())
                if count > instabilities[i]:
                    instabilities[i], unstable[i] = count, True

    def step(self, actions):
        if not self._has_reset:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        task = self._template.task
        stepping = ~self._autoreset
        # every env's row: an env about to reset has its controls and variables set again by its reset
        task.batch_controls(actions, self._ctrl, self._variables, self._template.physics)
        if self._pool is None:
            self._step_chunk(self._chunks[0], stepping)
        else:
            for future in [self._pool.submit(self._step_chunk, chunk, stepping) for chunk in self._chunks]:
                future.result()
        observations, rewards, terminated = task.batch_outcome(self._qpos, self._qvel, self._ctrl, self._variables)
        rewards = np.where(stepping, rewards, 0.0)
        terminated = terminated & stepping
        blown = self._blown_up(stepping)
        if blown.any():
            observations[blown] = self._observations[blown]
            rewards[blown], terminated[blown] = 0.0, True
        self._steps += stepping
        limit = self.max_episode_steps
        truncated = (self._steps >= limit) & stepping if limit is not None else np.zeros(self.num_envs, bool)
        for i in np.flatnonzero(self._autoreset):
            self._reset_env(i)
            observations[i] = self._observations[i]
        self._observations[stepping] = observations[stepping]
        self._autoreset = terminated | truncated
        return observations, rewards, terminated, truncated, {}

    def _blown_up(self, stepping) -> np.ndarray:
        """The single env's test on each stepped env: a new instability warning or a non-finite state."""
        blown = (self._unstable | ~np.isfinite(self._state).all(axis=1)) & stepping
        self._unstable[:] = False
        if blown.any():
            warnings.warn(f"physics blow-up in envs {np.flatnonzero(blown).tolist()}: the state is not finite or "
                          "MuJoCo reported an instability; those episodes end", PhysicsBlowupWarning, stacklevel=3)
        return blown

    def close_extras(self, **kwargs):
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
