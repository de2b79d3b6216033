"""Transfer from cart-pole to car: the lane task seen through a cart-pole policy's eyes.

The mapping (`CartPoleView`), with one home for each part:

| cart-pole         | car (``f1tenth/lane``)       | scale (default: the termination limits) |
|-------------------|------------------------------|-----------------------------------------|
| x [m]             | e_y [m], left positive       | x_threshold / lane_half_width = 2.4/0.4 |
| ẋ [m/s]           | ė_y [m/s]                    | the same as e_y                         |
| θ [rad]           | e_ψ [rad], left positive     | theta_threshold / heading_limit = 0.2094/0.5 |
| θ̇ [rad/s]         | ė_ψ [rad/s]                  | the same as e_ψ                         |
| action 0, push −x | action 0, full left steer    | (`f1tenth.LANE_STEER_BY_ACTION`)         |
| action 1, push +x | action 1, full right steer   |                                         |
| force F in ±10 N  | φ = −F/10 · 0.4189 rad        | (`f1tenth.CARTPOLE_FORCE_SIGN_OF_STEER`) |

The signs are `f1tenth.CARTPOLE_STATE_SIGNS` (identity): the state that calls
for a push toward +x calls for a steer to the right. With ``scale="identity"``
the lane state is passed unscaled; ``scale="flipped"`` is the negative control, the
limits scaling with every sign reversed, under which a policy that reads the
view should fail.

The views and speeds are declared here before any run (`ZERO_SHOT`): both views at
2, 3 and 4 m/s, the negative control at 2 m/s; a seed keeps the lane when its mean
greedy return is at least `KEEP_LANE`.

Zero-shot: a policy trained on ``cartpole/balance`` acts on the view. Fine-tuning
trains from its weights on the view (``TrainConfig.init_from``); the scratch
baseline trains on the same view from random weights, so that both see the
same inputs and only the initial weights differ. Both run on the lane at
`pgmj.study.plan.TRANSFER_SPEED` through `pgmj.study.plan.TRANSFER_VIEW`
(4 m/s, identity: where scratch is slow enough for a head start to matter).
"""

import dm_env
import numpy as np
from dm_env import specs

from pgmj.tasks import cartpole, f1tenth
from pgmj.tasks.base import check_bounded_action
from pgmj.training.config import CRITERIA

SCALES = ("limits", "identity", "flipped")
VIEWS = ("limits", "identity")  # the two views reported side by side
NEGATIVE_CONTROL = "flipped"
ZERO_SHOT = ((2.0, VIEWS + (NEGATIVE_CONTROL,)), (3.0, VIEWS), (4.0, VIEWS))  # (lane speed m/s, views)
KEEP_LANE = CRITERIA["gym"][2]  # the gym criterion's 475 of 500: the lane kept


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


WRAPPERS = {"limits": "pgmj.study.transfer:as_cartpole", "identity": "pgmj.study.transfer:as_cartpole_unscaled"}


def evaluate(policy, task, episodes=10, seed=0, scale="limits", greedy=True, tyre=None, speed=None):
    """Returns of `policy` on ``task`` (e.g. "f1tenth/lane") seen through `CartPoleView`; a list.

    The episodes start from the task's generator seeded once with `seed`. `policy` acts by
    ``act(observation, greedy)`` (a `Policy`'s greedy action through its sampler, built once), on
    the flat float32 observation vector that training reads. `tyre` picks the car's tyre (None: the
    task's default, slip), `speed` the lane's (None: its default, 2 m/s)."""
    from pgmj.tasks import load, parse_task
    from pgmj.training.adapters import DmEnvironment
    from pgmj.training.evaluation import episode_return

    kwargs = {"random": seed, **({} if tyre is None else {"tyre": tyre}), **({} if speed is None else {"speed": speed})}
    env = DmEnvironment(CartPoleView(load(*parse_task(task), task_kwargs=kwargs), scale))

    def act(observation):
        return policy.act(observation, greedy=greedy)

    return [episode_return(env, act, None) for _ in range(episodes)]  # the task's generator, seeded once
