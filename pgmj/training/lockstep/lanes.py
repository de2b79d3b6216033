"""The lanes' environments, stepped together: one `step(lane, action)` each, the MuJoCo tasks' without dm_control's layers.

`Lanes` steps each lane's `pgmj.training.adapters` adapter as the sequential loop
does. Two subclasses do the same physics with fewer Python layers per step, for
unwrapped tasks of pgmj's lean `pgmj.tasks.base.Environment`:

| class           | tasks                                   | per step                                              |
|-----------------|-----------------------------------------|-------------------------------------------------------|
| `CartPoleLanes` | ``cartpole/balance*``                    | the push written to ``ctrl``, `mujoco.mj_step`, the observation read from qpos/qvel and the termination tested inline, with the task's own thresholds |
| `CarLanes`      | ``f1tenth/lane*``, bare or through a view (below) | the task's own ``before_step``, `mujoco.mj_step`, its ``get_observation`` and ``get_termination``; no TimeStep, no observation dict |

Both keep the environment's step limit and its blow-up check (MuJoCo's
instability warnings, a non-finite state: the episode ends with discount 0 and
the last finite observation). Resets go through the task (once an episode), so
the start states are the task's. A *view* is a wrapper that changes only the
observation and the action, and says so: ``lane_env`` (the environment it wraps),
``view_state(state)`` and ``lane_action(action)`` (`pgmj.study.transfer.CartPoleView`).
`tests/test_lanes.py` holds every fast path to the adapter's results, step by step.
"""

import math
import warnings

import mujoco
import numpy as np

from pgmj.training.adapters import DmEnvironment
from pgmj.tasks.cartpole import GYM
from pgmj.tasks.base import INSTABILITY_WARNINGS, Environment, PhysicsBlowupWarning

_BADQACC, _BADQVEL, _BADQPOS = (int(w) for w in INSTABILITY_WARNINGS)  # the environment's blow-up test, inline
VIEW_ATTRIBUTES = ("lane_env", "view_state", "lane_action")  # a view's (see the module doc)


def step_limit(env):
    """The task's episode length in steps (through wrappers), or None when it has no finite one."""
    inner = getattr(env, "env", None)
    for _ in range(8):
        limit = getattr(inner, "_step_limit", None)
        if limit is None and getattr(getattr(inner, "spec", None), "max_episode_steps", None) is not None:
            limit = inner.spec.max_episode_steps
        if limit is not None:
            return int(limit) if np.isfinite(limit) else None
        inner = next((getattr(inner, n) for n in ("_env", "env", "_environment", "environment", "unwrapped")
                      if getattr(inner, n, inner) is not inner), None)
        if inner is None:
            return None
    return None


class Lanes:
    def __init__(self, envs):
        self.envs = list(envs)

    def select(self, keep):
        self.envs = [self.envs[k] for k in keep]

    def reset(self, lane: int, seed: int | None) -> np.ndarray:
        """The lane's first observation; `seed` reseeds its task (None: the task's generator goes on)."""
        return self.envs[lane].reset(seed)

    def step(self, lane: int, action):
        return self.envs[lane].step(action)


def _lean(env) -> bool:
    """pgmj's lean Environment itself (a subclass might step differently)."""
    return type(env) is Environment


def _view(env):
    """`env` when it is a view (it has every one of `VIEW_ATTRIBUTES`), else None."""
    return env if all(hasattr(env, name) for name in VIEW_ATTRIBUTES) else None


def _instabilities(numbers) -> int:
    return int(numbers[_BADQACC]) + int(numbers[_BADQVEL]) + int(numbers[_BADQPOS])


class _RawLanes(Lanes):
    """What the fast paths share: each lane's step count, last observation and instability count, and the
    environment's blow-up test. Subclasses give `_raw(adapter)`, the per-step tuple of a lane."""

    def __init__(self, envs):
        super().__init__(envs)
        self.raw = [self._raw(env) for env in self.envs]
        self.counts = [0] * len(self.envs)
        self.last = [None] * len(self.envs)
        self.instabilities = [0] * len(self.envs)

    def select(self, keep):
        super().select(keep)
        self.raw, self.counts, self.last, self.instabilities = (
            [values[k] for k in keep] for values in (self.raw, self.counts, self.last, self.instabilities))

    def _begun(self, lane: int, observation, data) -> np.ndarray:
        self.counts[lane] = 0
        self.last[lane] = observation
        self.instabilities[lane] = _instabilities(data.warning.number)
        return observation

    def _blown_up(self, lane: int, numbers, finite: bool, data) -> bool:
        """`pgmj.tasks.base.Environment`'s test after a step: a new instability warning or a non-finite state."""
        instabilities = _instabilities(numbers)
        if instabilities > self.instabilities[lane] or not finite:
            self.instabilities[lane] = instabilities
            warnings.warn(f"physics blow-up at t={data.time:.3f} s: the state is not finite or MuJoCo reported an "
                          "instability; the episode ends", PhysicsBlowupWarning, stacklevel=3)
            return True
        return False


class CartPoleLanes(_RawLanes):
    """`Lanes` for `pgmj.tasks.cartpole.Balance` tasks: the same step in one short function."""

    @staticmethod
    def fits(envs) -> bool:
        from pgmj.tasks.cartpole import Balance

        return all(isinstance(e, DmEnvironment) and _lean(e.env) and type(e.env.task) is Balance for e in envs)

    @staticmethod
    def _raw(wrapper):
        env = wrapper.env
        task = env.task
        data = env.data_ptr  # its arrays are views of MuJoCo's memory, read once here
        return (env, env.model_ptr, data, env.n_sub_steps, env.step_limit,
                task.continuous, task.force_mag, task.theta_threshold, task.x_threshold,
                data.ctrl, data.qpos, data.qvel, data.warning.number)

    def reset(self, lane: int, seed: int | None) -> np.ndarray:
        """dm_control's reset (mj_resetData, the task's start state, mj_forward without actuation), inline."""
        env, model, data = self.raw[lane][:3]
        if env.physics.data.ptr is not data:
            observation = self.envs[lane].reset(seed)
            self.raw[lane] = self._raw(self.envs[lane])
        else:
            task = env.task
            if seed is not None:
                task.random.seed(seed)
            x, x_dot, theta, theta_dot = task.random.uniform(-GYM.start_range, GYM.start_range, size=4)
            mujoco.mj_resetData(model, data)  # Balance.initialize_episode: set_gym_state
            data.qpos[:] = (x, theta)
            data.qvel[:] = (x_dot, theta_dot)
            model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION  # Physics.after_reset
            mujoco.mj_forward(model, data)
            model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
            observation = np.array((data.qpos[0], data.qvel[0], data.qpos[1], data.qvel[1]), np.float32)
        return self._begun(lane, observation, self.raw[lane][2])

    def step(self, lane: int, action):
        (env, model, data, sub_steps, limit, continuous, force_mag, theta_max, x_max,
         ctrl, qpos, qvel, numbers) = self.raw[lane]
        if continuous:
            force = float(env.task.checked_action(action)[0])
        else:
            force = force_mag if action == 1 else -force_mag
        ctrl[0] = force
        mujoco.mj_step(model, data, sub_steps)
        self.counts[lane] += 1
        x, theta = qpos.tolist()
        x_dot, theta_dot = qvel.tolist()
        if self._blown_up(lane, numbers, math.isfinite(x + theta + x_dot + theta_dot), data):
            return self.last[lane], 0.0, 0.0, True
        observation = self.last[lane] = np.array((x, x_dot, theta, theta_dot), np.float32)
        if abs(theta) > theta_max or abs(x) > x_max:
            return observation, 1.0, 0.0, True
        return observation, 1.0, 1.0, self.counts[lane] >= limit


class CarLanes(_RawLanes):
    """`Lanes` for `pgmj.tasks.f1tenth.Lane` tasks, bare or through a view: the environment's step
    without its TimeStep and the adapter's observation dict, every rule still the task's own."""

    @staticmethod
    def fits(envs) -> bool:
        from pgmj.tasks.f1tenth import Lane

        def lane_env(adapter):
            return adapter.env if _view(adapter.env) is None else adapter.env.lane_env

        return all(isinstance(e, DmEnvironment) and _lean(lane_env(e)) and type(lane_env(e).task) is Lane
                   for e in envs)

    @staticmethod
    def _raw(adapter):
        view = _view(adapter.env)
        env = adapter.env if view is None else view.lane_env
        data = env.data_ptr  # its arrays are views of MuJoCo's memory, read once here
        return (env, env.task, env.physics, env.model_ptr, data, env.n_sub_steps, env.step_limit, view,
                data.qpos, data.qvel, data.warning.number)

    def reset(self, lane: int, seed: int | None) -> np.ndarray:
        """The adapter's reset: the task's own start state (once an episode)."""
        observation = self.envs[lane].reset(seed)
        self.raw[lane] = self._raw(self.envs[lane])  # dm_control may have rebuilt the physics' data
        return self._begun(lane, observation, self.raw[lane][4])

    def step(self, lane: int, action):
        env, task, physics, model, data, sub_steps, limit, view, qpos, qvel, numbers = self.raw[lane]
        task.before_step(action if view is None else view.lane_action(action), physics)
        mujoco.mj_step(model, data, sub_steps)
        self.counts[lane] += 1
        if self._blown_up(lane, numbers, math.isfinite(sum(qpos.tolist()) + sum(qvel.tolist())), data):
            return self.last[lane], 0.0, 0.0, True
        task.after_step(physics)
        reward = float(task.get_reward(physics))
        state = task.get_observation(physics)["state"]
        observation = self.last[lane] = np.array(state if view is None else view.view_state(state), np.float32)
        discount = task.get_termination(physics)
        if discount is not None:
            return observation, reward, float(discount), True
        return observation, reward, 1.0, self.counts[lane] >= limit


def make_lanes(envs) -> Lanes:
    """The fastest `Lanes` that fits every one of `envs` (adapters of one task)."""
    for lanes in (CartPoleLanes, CarLanes):
        if lanes.fits(envs):
            return lanes(envs)
    return Lanes(envs)
