"""What every pgmj domain shares: a lean control loop, action checks, blow-up detection.

`Environment` is a `dm_control.rl.control.Environment` whose `step` does the
same work with less per-step overhead: no context managers, no spec building,
the physics stepped by `mujoco.mj_step` on the raw structs. It also differs in
two places where dm_control's loop is wrong for pgmj's tasks:

- A task that terminates on the last step of the time limit ends with
  discount 0 (Gymnasium: ``terminated``), not discount 1.
- A physics blow-up (a non-finite state, or a MuJoCo instability warning) ends
  the episode with discount 0, reward 0 and the last finite observation, and
  issues a `PhysicsBlowupWarning`. It never yields a NaN observation.

The step's bookkeeping is written once here, for the single env and every env of the batch
(`pgmj.tasks.vector`), and for the bicycle worlds (`pgmj.tasks.bicycle`) where it applies:

| part             | its one home                                                                                  |
|------------------|-----------------------------------------------------------------------------------------------|
| physics step     | `MjStep.advance`: the slip tyre's update (`pgmj.tasks.tyre`), ``mj_step`` × the substeps, MuJoCo's instability counters read; `MjStep.begin` takes their baseline at an episode's start |
| blow-up          | `blowup`: the `PhysicsBlowupWarning` (which env or envs, their time) and the outcome: reward 0, discount 0, the last finite observation |
| time limit       | `at_time_limit`: steps ≥ the limit; a termination on that step wins (discount 0)                |
"""

import math
import numbers
import warnings

from pgmj.rendering import backend as gl_backend

gl_backend.prefer_headless()  # before dm_control and mujoco read MUJOCO_GL (no probe)

import dm_env  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from dm_control.mujoco import engine  # noqa: E402
from dm_control.rl import control  # noqa: E402
from dm_env import specs  # noqa: E402

# The MuJoCo warnings that mean the state can no longer be trusted.
INSTABILITY_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                         mujoco.mjtWarning.mjWARN_BADQPOS)
# Their counters, adjacent in mjtWarning (BADQPOS, BADQVEL, BADQACC), as one slice of mjData.warning.number
# (tests/test_cartpole_tasks.py checks that the slice holds exactly these three).
INSTABILITY_SLICE = slice(min(map(int, INSTABILITY_WARNINGS)), max(map(int, INSTABILITY_WARNINGS)) + 1)


class Physics(engine.Physics):
    """dm_control's Physics, choosing the headless GL backend at its first render (not at import)."""

    def render(self, *args, **kwargs):
        gl_backend.ensure_gl_backend()
        return super().render(*args, **kwargs)


class PhysicsBlowupWarning(RuntimeWarning):
    """The simulation produced a non-finite or unstable state; the episode was ended."""


def blowup(last_observation, where: str, time, stacklevel: int = 1) -> tuple:
    """The blow-up rule, for every engine: warns a `PhysicsBlowupWarning` naming `where` (the task and its env or
    envs) and `time` (s: a number, or one an env), and returns the outcome (reward 0.0, discount 0.0,
    `last_observation`): the episode ends (Gymnasium: ``terminated``) on the last finite observation. `stacklevel`
    counts from the caller, as `warnings.warn`'s does."""
    times = f"{time:.3f}" if isinstance(time, numbers.Real) else "[" + ", ".join(f"{t:.3f}" for t in time) + "]"
    warnings.warn(f"physics blow-up of {where} at t={times} s: the state is not finite or MuJoCo reported an "
                  "instability; the episode ends", PhysicsBlowupWarning, stacklevel=stacklevel + 1)
    return 0.0, 0.0, last_observation


def at_time_limit(steps, limit):
    """The time limit's rule, for every engine: an episode of `steps` control steps (an int, or an array of one an
    env) reaches its limit of `limit` steps (math.inf: none) when steps ≥ limit. A termination on that step wins:
    discount 0 (`TransitionSteps._outcome`; the batch reports it ``terminated``, and ``truncated`` as Gymnasium's
    TimeLimit does)."""
    return steps >= limit


class MjStep:
    """One control step of a MuJoCo env's physics, for the single env and every env of the batch.

    `model`, `data`: the raw mujoco structs; `sub_steps`: physics steps a control step; `tyre`: the slip car's
    `pgmj.tasks.tyre.LoadFollowingTyre` of this model and data, or None. `begin` at an episode's start (after
    the reset's forward), then `advance` once a control step, after the task has written the controls (the
    tyre's update reads the last substep's loads and state, not the controls).
    """

    __slots__ = ("model", "data", "sub_steps", "tyre", "_counters", "_instabilities")

    def __init__(self, model, data, sub_steps: int, tyre=None):
        self.model, self.data, self.sub_steps, self.tyre = model, data, int(sub_steps), tyre
        self._counters = data.warning.number[INSTABILITY_SLICE]  # a view of MuJoCo's counters
        self.begin()

    def begin(self):
        """The counters' baseline: MuJoCo's instability counters only grow until the next reset, so one running
        total is enough."""
        self._instabilities = sum(self._counters.tolist())

    def advance(self) -> bool:
        """The tyre's update (if any), ``mj_step`` × `sub_steps`; True when MuJoCo's instability counters grew."""
        if self.tyre is not None:
            self.tyre.update()
        mujoco.mj_step(self.model, self.data, self.sub_steps)
        count = sum(self._counters.tolist())
        if count > self._instabilities:
            self._instabilities = count
            return True
        return False


def check_discrete_action(action, spec: specs.DiscreteArray) -> int:
    """Returns `action` as an int in [0, spec.num_values), or raises ValueError."""
    if type(action) is int and 0 <= action < spec.num_values:  # the common case, first
        return action
    if isinstance(action, numbers.Integral):
        value = int(action)
    else:
        array = np.asarray(action)
        if array.shape not in ((), (1,)) or not np.issubdtype(array.dtype, np.number):
            raise ValueError(f"action must be a single integer in [0, {spec.num_values - 1}], "
                             f"got {action!r} of shape {array.shape}")
        scalar = array.reshape(()).item()
        if not (isinstance(scalar, numbers.Integral) or
                (isinstance(scalar, float) and math.isfinite(scalar) and scalar.is_integer())):
            raise ValueError(f"action must be an integer in [0, {spec.num_values - 1}], got {scalar!r}")
        value = int(scalar)
    if not 0 <= value < spec.num_values:
        raise ValueError(f"action must be an integer in [0, {spec.num_values - 1}], got {value}")
    return value


def check_bounded_action(action, spec: specs.BoundedArray) -> np.ndarray:
    """Returns `action` as a float64 array of `spec.shape` within bounds, or raises ValueError.

    An action within one float32 ulp of a bound is taken as the bound: ``np.float32(9.51)`` is 9.510000228, above
    the float64 bound 9.51, and a float32 policy's ``tanh(x) * high`` lands there. Farther out is an error.
    """
    try:
        array = np.asarray(action, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"action must be a numeric array of shape {spec.shape}, got {action!r}") from None
    if array.shape != spec.shape:
        raise ValueError(f"action must have shape {spec.shape}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"action must be finite, got {array.tolist()}")
    clipped = within_float32_ulp(array, spec)
    if clipped is None:
        raise ValueError(f"action {array.tolist()} is outside the bounds "
                         f"[{np.asarray(spec.minimum).tolist()}, {np.asarray(spec.maximum).tolist()}]")
    return clipped


def within_float32_ulp(array: np.ndarray, spec: specs.BoundedArray) -> np.ndarray | None:
    """`array` (float64, any leading shape) with values within one float32 ulp of a bound taken as the bound (the
    spacing of the float32 bound's magnitude), or None where any value is farther out."""
    low, high = spec.minimum, spec.maximum
    if not (np.any(array < low) or np.any(array > high)):
        return array
    low_ulp = np.spacing(np.abs(np.asarray(low, dtype=np.float32))).astype(np.float64)
    high_ulp = np.spacing(np.abs(np.asarray(high, dtype=np.float32))).astype(np.float64)
    if np.any(array < low - low_ulp) or np.any(array > high + high_ulp):
        return None
    return np.clip(array, low, high)


def check_action(action, spec):
    """`check_discrete_action` or `check_bounded_action`, whichever `spec` calls for."""
    if isinstance(spec, specs.DiscreteArray):
        return check_discrete_action(action, spec)
    return check_bounded_action(action, spec)


class Task(control.Task):
    """A dm_control suite-style Task whose specs are fixed when it is made.

    Subclasses set ``_action_spec`` and ``_observation_spec`` in ``__init__``
    and read their actions through `checked_action`, so a bad action raises a
    ValueError before the physics is touched.

    It keeps `dm_control.suite.base.Task`'s contract (``random`` from a seed or a RandomState,
    ``initialize_episode`` delegated to after placing the system, actions to the actuators) on
    `dm_control.rl.control.Task` itself: importing `dm_control.suite` imports every suite domain,
    0.6–0.9 s of each command's start (measured), for a base class of a dozen lines.
    """

    def __init__(self, random=None):
        self._random = random if isinstance(random, np.random.RandomState) else np.random.RandomState(random)

    def initialize_episode(self, physics):
        """Subclasses place the system, then delegate here (as to the suite's Task)."""
        self.after_step(physics)

    def before_step(self, action, physics):
        physics.set_control(action)

    def after_step(self, physics):
        """Nothing after a step (the suite's Task colours its reward materials, which pgmj's models lack)."""

    def action_spec(self, physics):
        return self._action_spec

    def observation_spec(self, physics):
        return self._observation_spec

    def checked_action(self, action):
        return check_action(action, self._action_spec)

    @property
    def random(self) -> np.random.RandomState:
        """The RandomState the task draws its start states from."""
        return self._random

    @random.setter
    def random(self, value: np.random.RandomState):
        # pgmj.tasks.vector resets N environments through one task, each episode from its environment's own stream
        self._random = value

    # A task whose per-step rules are written over arrays with a leading batch axis also steps N environments
    # at once (`pgmj.tasks.vector`); its single-environment methods call the same rule functions.
    batched = False

    def episode_variables(self) -> list:
        """The variables the task keeps through an episode (e.g. the car's servo references), as a list, after
        `initialize_episode` and the first observation; `pgmj.tasks.vector` keeps one such list per env."""
        return []

    def batch_controls(self, actions, ctrl: np.ndarray, variables: list, physics) -> None:
        """Writes the controls that N actions set into ctrl (N, nu), each action checked as `checked_action` checks
        one, and updates each env's `episode_variables` in `variables` as ``before_step`` would. `physics`: one of
        the task's, for its named indices."""
        raise NotImplementedError(f"{type(self).__name__} has no batched rules")

    def batch_outcome(self, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray, variables: list) -> tuple:
        """(observations (N, ...), rewards (N,), terminated (N,)) of N environments after a control step, from
        their qpos (N, nq), qvel (N, nv), the controls (N, nu) that the step applied and their variables."""
        raise NotImplementedError(f"{type(self).__name__} has no batched rules")


def check_actions(actions, spec, num_envs: int) -> np.ndarray:
    """N actions as one array, each within `spec` (ints for a DiscreteArray, float64 otherwise), or ValueError."""
    if isinstance(spec, specs.DiscreteArray):
        array = np.asarray(actions)
        if array.dtype.kind in "iu" and array.shape == (num_envs,) and num_envs:  # the training loop's: two reductions
            if array.min() < 0 or array.max() >= spec.num_values:
                raise ValueError(f"actions must be integers in [0, {spec.num_values - 1}], got {array.tolist()}")
            return array
        if array.shape not in ((num_envs,), (num_envs, 1)) or not np.issubdtype(array.dtype, np.number):
            raise ValueError(f"actions must be {num_envs} integers in [0, {spec.num_values - 1}], got shape {array.shape}")
        array = array.reshape(num_envs)
        if not np.issubdtype(array.dtype, np.integer):
            if not (np.all(np.isfinite(array)) and np.all(array == np.round(array))):
                raise ValueError(f"actions must be integers in [0, {spec.num_values - 1}], got {array.tolist()}")
            array = array.astype(np.int64)
        if np.any(array < 0) or np.any(array >= spec.num_values):
            raise ValueError(f"actions must be integers in [0, {spec.num_values - 1}], got {array.tolist()}")
        return array
    try:
        array = np.asarray(actions, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"actions must be a numeric array of shape {(num_envs, *spec.shape)}") from None
    if array.shape != (num_envs, *spec.shape):
        raise ValueError(f"actions must have shape {(num_envs, *spec.shape)}, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError("actions must be finite")
    clipped = within_float32_ulp(array, spec)  # the single env's rule (`check_bounded_action`)
    if clipped is None:
        raise ValueError(f"actions are outside the bounds [{np.asarray(spec.minimum).tolist()}, "
                         f"{np.asarray(spec.maximum).tolist()}]")
    return clipped


class TransitionSteps:
    """dm_env's `step` made from a `transition` (reward, discount, observation), and the loop's state read-only.

    A dm_control ``control.Environment`` subclass that writes ``transition`` (the control step itself, the one
    every face of a task calls: `step` here and pgmj's `gymnasium.Env`, `pgmj.tasks.gym_env`) mixes this in
    before ``control.Environment``: `Environment` below (MuJoCo) and the bicycle domain's (the equations).
    """

    # Read-only views of the loop's state, for code that counts physics steps (pgmj.study.analogy) or steps
    # the model itself (pgmj.tasks.vector).
    @property
    def n_sub_steps(self) -> int:
        """Physics steps per control step (control_timestep / the model's timestep)."""
        return self._n_sub_steps

    @property
    def step_limit(self) -> float:
        """Control steps until the time limit ends the episode (inf: no time limit)."""
        return self._step_limit

    @property
    def step_count(self) -> int:
        """Control steps taken in this episode."""
        return self._step_count

    def _outcome(self, task, physics):
        """The end of `transition` once the physics stepped to a finite state: the task's after_step, reward,
        observation (kept as the last finite one) and termination, then the time limit's discount 1."""
        task.after_step(physics)
        reward = task.get_reward(physics)
        observation = task.get_observation(physics)
        if self._flat_observation:
            observation = control.flatten_observation(observation)
        self._last_observation = observation
        discount = task.get_termination(physics)
        if discount is None and at_time_limit(self._step_count, self._step_limit):
            discount = 1.0
        return reward, discount, observation

    def step(self, action):
        if self._reset_next_step:
            return self.reset()
        reward, discount, observation = self.transition(action)
        if discount is None:
            return dm_env.TimeStep(_MID, reward, 1.0, observation)
        self._reset_next_step = True
        return dm_env.TimeStep(_LAST, reward, discount, observation)


class Environment(TransitionSteps, control.Environment):
    """dm_control's Environment with a lean `step` and blow-up detection (see the module doc).

    `transition` reads MuJoCo's arrays through views bound once (`_bind_raw`) and builds no spec, context
    manager or wrapper per step.
    """

    def __init__(self, physics, task, **kwargs):
        kwargs.setdefault("legacy_step", False)  # plain mj_step: keeps RK4 exact
        super().__init__(physics, task, **kwargs)
        self._bind_raw()

    def _bind_raw(self):
        physics = self._physics
        data = physics.data.ptr
        self._model_ptr, self._data_ptr = physics.model.ptr, data
        self._qpos, self._qvel = data.qpos, data.qvel
        self._warning_numbers = data.warning.number  # a view of MuJoCo's counters
        self._mj_step = MjStep(self._model_ptr, data, self._n_sub_steps, getattr(physics, "tyre", None))
        self._last_observation = None

    def reset(self):
        """dm_control's reset, inline: mj_resetData, the task's ``initialize_episode``, mj_forward without
        actuation (dm_control's ``after_reset``; a new MuJoCo warning there raises dm_control's PhysicsError, as in
        dm_control). dm_control's ``Physics.reset`` also runs mj_forward before ``initialize_episode``; pgmj's
        tasks set their start states from qpos, qvel and ctrl alone, so that forward is skipped (the
        trajectories of tests/test_trajectories.py are dm_control's reset's, bit for bit)."""
        physics = self._physics
        if physics.data.ptr is not self._data_ptr:  # dm_control rebuilt the data (e.g. a reloaded model)
            self._bind_raw()
        self._reset_next_step = False
        self._step_count = 0
        mujoco.mj_resetData(self._model_ptr, self._data_ptr)
        self._task.initialize_episode(physics)
        warnings_before = sum(self._warning_numbers.tolist())  # counters only grow: a new warning raises the sum
        self._forward_without_actuation()
        if sum(self._warning_numbers.tolist()) > warnings_before:
            raise control.PhysicsError(f"the task's start state is not valid: MuJoCo warned "
                                       f"{self._warning_numbers.tolist()} at its mj_forward")
        observation = self._task.get_observation(physics)
        if self._flat_observation:
            observation = control.flatten_observation(observation)
        self._last_observation = observation
        self._mj_step.begin()
        return dm_env.TimeStep(_FIRST, None, None, observation)

    def _forward_without_actuation(self):
        opt = self._model_ptr.opt
        flags = opt.disableflags
        opt.disableflags = flags | _ACTUATION
        mujoco.mj_forward(self._model_ptr, self._data_ptr)
        opt.disableflags = flags

    def transition(self, action):
        """One control step from the state `reset` or the last step left: (reward, discount, observation), where
        discount is None while the episode goes on, 0.0 when it terminates (a physics blow-up included, with reward
        0 and the last finite observation) and 1.0 at the time limit. Raises ValueError for a bad action, before
        the physics is touched. It does not start a new episode: `step` does that after a last step."""
        task, physics = self._task, self._physics
        task.before_step(action, physics)
        unstable = self._mj_step.advance()
        self._step_count += 1
        # a sum is finite iff every term is
        if unstable or not math.isfinite(sum(self._qpos.tolist()) + sum(self._qvel.tolist())):
            return blowup(self._last_observation, type(task).__name__, self._data_ptr.time, stacklevel=3)
        return self._outcome(task, physics)


_FIRST, _MID, _LAST = dm_env.StepType.FIRST, dm_env.StepType.MID, dm_env.StepType.LAST
_ACTUATION = int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
