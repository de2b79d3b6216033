"""Cart-pole's eyes on the car: the lane and the race seen with cart-pole's observation and action, as wrappers of
the tasks (dm_env.Environment over a task's environment; `pgmj.training` loads them by name, `WRAPPERS`).

| cart-pole         | car (``f1tenth/lane``, ``f1tenth/race``) | scale (default: the termination limits) |
|-------------------|------------------------------|-----------------------------------------|
| x [m]             | e_y [m], left positive       | x_threshold / lane_half_width (2.4/0.4 on the lane, 2.4/1.1 on the race) |
| ẋ [m/s]           | ė_y [m/s]                    | the same as e_y                         |
| θ [rad]           | e_ψ [rad], left positive     | theta_threshold / heading_limit = 0.2094/0.5 |
| θ̇ [rad/s]         | ė_ψ [rad/s]                  | the same as e_ψ                         |
| action 0, push −x | action 0, full left steer    | (`f1tenth.LANE_STEER_BY_ACTION`)         |
| action 1, push +x | action 1, full right steer   |                                         |
| force F in ±10 N  | φ = −F/10 · 0.4189 rad        | (`f1tenth.CARTPOLE_FORCE_SIGN_OF_STEER`) |
| —                 | the race's a: a throttle given to `RaceView` (the study's: a classical driver's speed loop) | |

The signs are `f1tenth.CARTPOLE_STATE_SIGNS` (identity): the state that calls for a push toward +x calls for a
steer to the right. With ``scale="identity"`` the lane state is passed unscaled; ``scale="flipped"`` is the
negative control, the limits scaling with every sign reversed, under which a policy that reads the view should
fail.
"""

import dm_env
import numpy as np
from dm_env import specs

from pgmj.tasks import cartpole, f1tenth
from pgmj.tasks.base import check_bounded_action

SCALES = ("limits", "identity", "flipped")
NEGATIVE_CONTROL = "flipped"


def state_scale(task, scale="limits") -> np.ndarray:
    """The factors on (e_y, ė_y, e_ψ, ė_ψ) that make them read as (x, ẋ, θ, θ̇), signs included.

    ``limits``: x_threshold / lane_half_width on the offsets, theta_threshold /
    heading_limit on the angles, so that both tasks end at the same reading.
    ``identity``: the lane state unscaled. ``flipped``: ``limits`` with every sign reversed (the negative control).
    """
    return limits_scale(task.track.half_width, task.heading_limit, scale)


def limits_scale(half_width, heading_limit, scale="limits") -> np.ndarray:
    """`state_scale` for a track of `half_width` (m) and a heading limit (rad)."""
    if scale not in SCALES:
        raise ValueError(f"unknown transfer scale {scale!r}; valid: {', '.join(SCALES)}")
    if scale == "identity":
        factors = np.ones(4)
    else:
        offset = cartpole.GYM.x_threshold / half_width
        angle = cartpole.GYM.theta_threshold / heading_limit
        factors = np.array((offset, offset, angle, angle)) * (-1.0 if scale == NEGATIVE_CONTROL else 1.0)
    return factors * f1tenth.CARTPOLE_STATE_SIGNS


class CartPoleView(dm_env.Environment):
    """A lane environment whose observations and actions are cart-pole's (see the module doc)."""

    def __init__(self, env, scale="limits"):
        self._env = env
        self._scale = state_scale(env.task, scale)
        lane_spec = env.action_spec()
        self._continuous = not isinstance(lane_spec, specs.DiscreteArray)
        if self._continuous:
            force = cartpole.GYM.force_mag
            self._action_spec = specs.BoundedArray((1,), np.float64, -force, force, name="force")
            self._steer_per_newton = f1tenth.CARTPOLE_FORCE_SIGN_OF_STEER * f1tenth.CAR.steer_max / force
        else:
            self._action_spec = lane_spec

    @property
    def task(self):
        return self._env.task

    @property
    def physics(self):
        return self._env.physics

    def control_timestep(self):
        return self._env.control_timestep()

    @property
    def lane_env(self):
        """The lane environment seen through this view."""
        return self._env

    @property
    def step_limit(self) -> float:
        """The lane's episode length in control steps (the view keeps it)."""
        return self._env.step_limit

    def view_state(self, state) -> np.ndarray:
        """The lane state (e_y, ė_y, e_ψ, ė_ψ) as cart-pole's (x, ẋ, θ, θ̇): scaled by `state_scale`."""
        return state * self._scale

    def lane_action(self, action):
        """The lane task's action for cart-pole's: the same index, or the force F as φ = −F/10 · steer_max."""
        if not self._continuous:
            return action
        force = check_bounded_action(action, self._action_spec)
        return np.clip(force * self._steer_per_newton, -f1tenth.CAR.steer_max, f1tenth.CAR.steer_max)

    def view_observation(self, observation) -> dict:
        """The wrapped task's observation as cart-pole's."""
        return {"state": self.view_state(observation["state"])}

    def _view(self, timestep):
        return timestep._replace(observation=self.view_observation(timestep.observation))

    def reset(self):
        return self._view(self._env.reset())

    def step(self, action):
        return self._view(self._env.step(self.lane_action(action)))

    def action_spec(self):
        return self._action_spec

    def observation_spec(self):
        return self._env.observation_spec()


def as_cartpole(env):
    """`TrainConfig.env_wrapper` entry point: the default (limits-scaled) view."""
    return CartPoleView(env, "limits")


def as_cartpole_unscaled(env):
    return CartPoleView(env, "identity")


WRAPPERS = {"limits": "pgmj.tasks.views:as_cartpole", "identity": "pgmj.tasks.views:as_cartpole_unscaled"}


class RaceView(CartPoleView):
    """``f1tenth/race`` with cart-pole's observation and action; the acceleration is ``throttle(race observation)``."""

    def __init__(self, env, throttle, scale="limits", continuous=False):
        self._env = env
        self._scale = limits_scale(env.task.track.half_width, f1tenth.LANE_HEADING_LIMIT, scale)
        self._continuous = bool(continuous)
        self._throttle = throttle
        self._observation = None
        if self._continuous:
            force = cartpole.GYM.force_mag
            self._action_spec = specs.BoundedArray((1,), np.float64, -force, force, name="force")
            self._steer_per_newton = f1tenth.CARTPOLE_FORCE_SIGN_OF_STEER * f1tenth.CAR.steer_max / force
        else:
            self._action_spec = specs.DiscreteArray(2, name="steer")

    def lane_action(self, action):
        """The race's (a, φ): the steering from cart-pole's action, the acceleration from the throttle."""
        steer = f1tenth.LANE_STEER_BY_ACTION[int(action)] if not self._continuous else super().lane_action(action)[0]
        return np.array([self._throttle(self._observation), steer])

    def view_observation(self, observation) -> dict:
        self._observation = observation  # the throttle reads the whole race observation
        return {"state": self.view_state(observation["state"][:4])}

    def observation_spec(self):
        return {"state": specs.Array((4,), np.float64, name="state")}
