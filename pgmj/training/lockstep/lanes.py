"""The lanes' environments, stepped together: one `step(lane, action)` each, the cart-pole's without dm_control's layers.

`Lanes` steps each lane's `pgmj.training.adapters` adapter as the sequential loop
does. `CartPoleLanes` (every lane a `cartpole/balance*` task, no wrapper) does
the same physics with fewer Python layers per step: the push written to
``ctrl``, `mujoco.mj_step` on the raw structs, the observation read from
qpos/qvel and the termination tested inline, with the task's own thresholds
and the environment's own blow-up check. Resets go through the task (once an
episode), so the start states are the task's.
"""

import math
import warnings

import mujoco
import numpy as np

from pgmj.training.adapters import DmEnvironment
from pgmj.tasks.cartpole import GYM
from pgmj.tasks.base import INSTABILITY_WARNINGS, PhysicsBlowupWarning

_BADQACC, _BADQVEL, _BADQPOS = (int(w) for w in INSTABILITY_WARNINGS)  # the environment's blow-up test, inline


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

    def reset(self, lane: int, seed: int) -> np.ndarray:
        return self.envs[lane].reset(seed)

    def step(self, lane: int, action):
        return self.envs[lane].step(action)


class CartPoleLanes(Lanes):
    """`Lanes` for `pgmj.tasks.cartpole.Balance` tasks: the same step in one short function."""

    @staticmethod
    def fits(envs) -> bool:
        from pgmj.tasks.cartpole import Balance

        return all(isinstance(e, DmEnvironment) and type(getattr(e.env, "_task", None)) is Balance
                   and type(e.env).__name__ == "Environment" for e in envs)

    def __init__(self, envs):
        super().__init__(envs)
        self._bind()

    def select(self, keep):
        super().select(keep)
        counts, last = [self.counts[k] for k in keep], [self.last[k] for k in keep]
        instabilities = [self.instabilities[k] for k in keep]
        self._bind(counts, last)
        self.instabilities = instabilities

    def _bind(self, counts=None, last=None):
        self.raw = []
        for wrapper in self.envs:
            env = wrapper.env
            task = env.task
            data = env.data_ptr  # its arrays are views of MuJoCo's memory, read once here
            self.raw.append((env, env.model_ptr, data, env.n_sub_steps, env.step_limit,
                             task.continuous, task.force_mag, task.theta_threshold, task.x_threshold,
                             data.ctrl, data.qpos, data.qvel, data.warning.number))
        self.counts = counts if counts is not None else [0] * len(self.envs)
        self.last = last if last is not None else [None] * len(self.envs)
        self.instabilities = [0] * len(self.envs)

    def reset(self, lane: int, seed: int) -> np.ndarray:
        """dm_control's reset (mj_resetData, the task's start state, mj_forward without actuation), inline."""
        env, model, data = self.raw[lane][:3]
        if env.physics.data.ptr is not data:
            observation = self.envs[lane].reset(seed)
            self._bind(self.counts, self.last)
        else:
            task = env.task
            task.random.seed(seed)
            x, x_dot, theta, theta_dot = task.random.uniform(-GYM.start_range, GYM.start_range, size=4)
            mujoco.mj_resetData(model, data)  # Balance.initialize_episode: set_gym_state
            data.qpos[:] = (x, theta)
            data.qvel[:] = (x_dot, theta_dot)
            model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_ACTUATION  # Physics.after_reset
            mujoco.mj_forward(model, data)
            model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
            observation = np.array((data.qpos[0], data.qvel[0], data.qpos[1], data.qvel[1]), np.float32)
        self.counts[lane] = 0
        self.last[lane] = observation
        numbers = self.raw[lane][2].warning.number
        self.instabilities[lane] = int(numbers[_BADQACC] + numbers[_BADQVEL] + numbers[_BADQPOS])
        return observation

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
        instabilities = int(numbers[_BADQACC]) + int(numbers[_BADQVEL]) + int(numbers[_BADQPOS])
        x, theta = qpos.tolist()
        x_dot, theta_dot = qvel.tolist()
        if instabilities > self.instabilities[lane] or not math.isfinite(x + theta + x_dot + theta_dot):
            self.instabilities[lane] = instabilities
            warnings.warn(f"physics blow-up at t={data.time:.3f} s: the state is not finite or MuJoCo reported an "
                          "instability; the episode ends", PhysicsBlowupWarning, stacklevel=2)
            return self.last[lane], 0.0, 0.0, True
        observation = self.last[lane] = np.array((x, x_dot, theta, theta_dot), np.float32)
        if abs(theta) > theta_max or abs(x) > x_max:
            return observation, 1.0, 0.0, True
        return observation, 1.0, 1.0, self.counts[lane] >= limit


def make_lanes(envs) -> Lanes:
    return CartPoleLanes(envs) if CartPoleLanes.fits(envs) else Lanes(envs)
