"""Domain ``cartpole``: Gym's CartPole system as an MJCF model (``models/cartpole.xml``).

The physical constants live in the XML; `GYM` (from `pgmj.reference.gym_cartpole`)
holds the task constants that Gym's ``cartpole.py`` defines (thresholds, push
force, start range) and the physical constants of Gym's equations, which
`pgmj.checks.cartpole` integrates, with a test tying the two homes together.

Tasks: ``balance`` (Gym CartPole-v1), ``balance_v0`` (CartPole-v0, 200 steps),
``balance_continuous`` (a force in [-10, 10] N), ``swingup``.
"""

import math

from pgmj.tasks import base as pgmj_base  # first: it prepares the headless GL backend before dm_control is imported

import numpy as np  # noqa: E402
from dm_control.utils import containers, rewards  # noqa: E402
from dm_env import specs  # noqa: E402

from pgmj.reference.gym_cartpole import GYM, GymCartPole  # noqa: E402,F401  (GymCartPole: the type of GYM)
from pgmj.tasks.models import model_path  # noqa: E402

SUITE = containers.TaggedTasks()
CONTROL_TIMESTEP = GYM.tau
BALANCE_V1_STEPS = 500
BALANCE_V0_STEPS = 200
SWINGUP_STEPS = 1000  # 20 s: several swings are needed with a 10 N push


class Physics(pgmj_base.Physics):
    """Named readings of the cart-pole. θ > 0 when the pole leans toward +x."""

    def _reload_from_data(self, data):
        super()._reload_from_data(data)
        self._qpos = self.data.ptr.qpos
        self._qvel = self.data.ptr.qvel
        self._ctrl = self.data.ptr.ctrl

    def cart_position(self) -> float:
        return float(self._qpos[0])

    def cart_velocity(self) -> float:
        return float(self._qvel[0])

    def pole_angle(self) -> float:
        return float(self._qpos[1])

    def pole_angular_velocity(self) -> float:
        return float(self._qvel[1])

    def cart_position_and_pole_angle(self) -> list:
        """[x, θ] as Python floats, in one read of qpos."""
        return self._qpos.tolist()

    def pole_angle_cosine(self) -> float:
        return math.cos(self._qpos[1])

    def gym_state(self) -> np.ndarray:
        """(x, ẋ, θ, θ̇) in Gym's order and signs, float64."""
        return gym_state(self._qpos, self._qvel)

    def set_gym_state(self, state):
        """Sets (x, ẋ, θ, θ̇), Gym's order. `set_state` takes MuJoCo's (x, θ, ẋ, θ̇)."""
        # the model has no actuator state: qpos and qvel are dm_control's state (scalar writes: a tuple's
        # conversion to an array costs more than the reset's mj_forward)
        qpos, qvel = self._qpos, self._qvel
        qpos[0], qvel[0], qpos[1], qvel[1] = state

    def push(self, force: float):
        """The horizontal force on the cart, in newtons."""
        self._ctrl[0] = force


# The balance task's rules, written once over MuJoCo's arrays: a single environment's qpos (2,) and qvel (2,), or
# a batch's (N, 2) (`pgmj.tasks.vector`), with plain operators so that Python floats work too.

def gym_state(qpos, qvel) -> np.ndarray:
    """(x, ẋ, θ, θ̇) from MuJoCo's qpos (x, θ) and qvel (ẋ, θ̇), on the last axis."""
    if qpos.ndim == 1:  # one environment: four floats (numpy's scalar indexing costs more than the rest)
        (x, theta), (x_dot, theta_dot) = qpos.tolist(), qvel.tolist()
        return np.array((x, x_dot, theta, theta_dot))
    state = np.empty((len(qpos), 4))  # x, θ from qpos into columns 0, 2; ẋ, θ̇ from qvel into 1, 3
    state[:, 0::2], state[:, 1::2] = qpos, qvel
    return state


def push_force(push, force_mag):
    """Gym's push: action 1 is +force_mag (toward +x), action 0 is −force_mag."""
    return force_mag * (2 * push - 1)


def fallen(x, theta, x_threshold, theta_threshold):
    """Gym's termination: abs(θ) > θ_threshold or abs(x) > x_threshold."""
    return (abs(theta) > theta_threshold) | (abs(x) > x_threshold)


def _physics() -> Physics:
    return Physics.from_xml_path(str(model_path("cartpole.xml")))


class Balance(pgmj_base.Task):
    """Keep the pole upright: Gym CartPole's semantics.

    | Observation ``state`` | index | min    | max   | unit  |
    |-----------------------|-------|--------|-------|-------|
    | cart position x       | 0     | -inf   | inf   | m     |
    | cart velocity ẋ       | 1     | -inf   | inf   | m/s   |
    | pole angle θ          | 2     | -inf   | inf   | rad   |
    | pole angular vel. θ̇   | 3     | -inf   | inf   | rad/s |

    | Action (discrete)     | DiscreteArray(2): 0 pushes the cart left (−x) with 10 N, 1 right (+x) |
    | Action (continuous)   | BoundedArray (1,), the force in [−10, 10] N, +x positive             |

    | Reward      | +1 every step, the terminating step included                              |
    | Start       | x, ẋ, θ, θ̇ each uniform in [−0.05, 0.05]                                   |
    | Termination | discount 0 when abs(θ) > theta_threshold (12°) or abs(x) > x_threshold (2.4 m) |
    | Truncation  | discount 1 at the time limit: 500 steps (balance), 200 (balance_v0)       |

    The paper's text says 15°: pass ``theta_threshold=math.radians(15)``.
    """

    def __init__(self, continuous=False, theta_threshold=GYM.theta_threshold,
                 x_threshold=GYM.x_threshold, force_mag=GYM.force_mag, random=None):
        for name, value in (("theta_threshold", theta_threshold), ("x_threshold", x_threshold),
                            ("force_mag", force_mag)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        self._continuous = continuous
        self.theta_threshold = float(theta_threshold)
        self.x_threshold = float(x_threshold)
        self.force_mag = float(force_mag)
        if continuous:
            self._action_spec = specs.BoundedArray((1,), np.float64, -self.force_mag, self.force_mag,
                                                   name="force")
        else:
            self._action_spec = specs.DiscreteArray(2, name="push")
        self._observation_spec = {"state": specs.Array((4,), np.float64, name="state")}
        super().__init__(random=random)

    @property
    def continuous(self) -> bool:
        """True: the action is a BoundedArray (Gaussian policies); False: a DiscreteArray."""
        return self._continuous

    def initialize_episode(self, physics):
        physics.set_gym_state(self.random.uniform(-GYM.start_range, GYM.start_range, size=4))
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        if self._continuous:
            physics.push(self.checked_action(action)[0])
        else:
            physics.push(push_force(self.checked_action(action), self.force_mag))

    def get_observation(self, physics):
        return {"state": physics.gym_state()}

    def get_reward(self, physics):
        return 1.0

    def get_termination(self, physics):
        x, theta = physics.cart_position_and_pole_angle()
        return 0.0 if fallen(x, theta, self.x_threshold, self.theta_threshold) else None

    batched = True

    def batch_controls(self, actions, ctrl, variables, physics):
        actions = pgmj_base.check_actions(actions, self._action_spec, len(ctrl))
        ctrl[:, 0] = actions[:, 0] if self._continuous else push_force(actions, self.force_mag)

    def batch_outcome(self, qpos, qvel, ctrl, variables):
        terminated = fallen(qpos[:, 0], qpos[:, 1], self.x_threshold, self.theta_threshold)
        return gym_state(qpos, qvel), np.ones(len(qpos)), terminated


class Swingup(pgmj_base.Task):
    """Swing the pole up from hanging down and hold it, dm_control-suite style.

    | Observation ``state`` | (x, ẋ, θ, θ̇) as in `Balance`; θ = ±π is hanging down        |
    | Action                | BoundedArray (1,), the force in [−10, 10] N                  |
    | Reward                | in [0, 1]: upright · centred · small control · small velocity |
    | Start                 | θ = π + U(−0.05, 0.05); x, ẋ, θ̇ each U(−0.05, 0.05)          |
    | Termination           | none                                                         |
    | Truncation            | discount 1 after 1000 steps (20 s)                            |

    The reward's factors, each in [0, 1]: upright = (cos θ + 1)/2; centred =
    (1 + tolerance(x, margin 2 m))/2; small control = (4 + tolerance(F/10,
    margin 1, quadratic))/5; small velocity = (1 + tolerance(θ̇, margin 5))/2.
    """

    def __init__(self, random=None):
        self._action_spec = specs.BoundedArray((1,), np.float64, -GYM.force_mag, GYM.force_mag, name="force")
        self._observation_spec = {"state": specs.Array((4,), np.float64, name="state")}
        super().__init__(random=random)

    def initialize_episode(self, physics):
        state = self.random.uniform(-GYM.start_range, GYM.start_range, size=4)
        state[2] += math.pi
        physics.set_gym_state(state)
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        physics.push(self.checked_action(action)[0])

    def get_observation(self, physics):
        return {"state": physics.gym_state()}

    def get_reward(self, physics):
        return float(swingup_reward(physics.cart_position(), physics.pole_angle_cosine(), physics.control()[0],
                                    physics.pole_angular_velocity()))

    batched = True

    def batch_controls(self, actions, ctrl, variables, physics):
        ctrl[:] = pgmj_base.check_actions(actions, self._action_spec, len(ctrl))

    def batch_outcome(self, qpos, qvel, ctrl, variables):
        cosine = np.array([math.cos(theta) for theta in qpos[:, 1].tolist()])  # math.cos, as the single env's
        reward = swingup_reward(qpos[:, 0], cosine, ctrl[:, 0], qvel[:, 1])
        return gym_state(qpos, qvel), reward, np.zeros(len(qpos), bool)


def swingup_reward(x, cos_theta, force, theta_dot):
    """Swingup's reward (floats or arrays): upright · centred · small control · small velocity (see `Swingup`)."""
    upright = (cos_theta + 1) / 2
    centred = (1 + rewards.tolerance(x, margin=2)) / 2
    small_control = (4 + rewards.tolerance(force / GYM.force_mag, margin=1, value_at_margin=0,
                                           sigmoid="quadratic")) / 5
    small_velocity = (1 + rewards.tolerance(theta_dot, margin=5)) / 2
    return upright * centred * small_control * small_velocity


def _environment(task, time_limit, environment_kwargs):
    """The task's Environment; a finite time limit is rounded to whole control steps, inf is none."""
    if math.isfinite(time_limit):
        time_limit = round(time_limit / CONTROL_TIMESTEP) * CONTROL_TIMESTEP
    return pgmj_base.Environment(_physics(), task, time_limit=time_limit, control_timestep=CONTROL_TIMESTEP,
                                 **(environment_kwargs or {}))


@SUITE.add("gym")
def balance(time_limit=BALANCE_V1_STEPS * CONTROL_TIMESTEP, random=None, environment_kwargs=None, **task_kwargs):
    """Gym CartPole-v1: discrete push, 500 steps."""
    return _environment(Balance(random=random, **task_kwargs), time_limit, environment_kwargs)


@SUITE.add("gym", "paper")
def balance_v0(time_limit=BALANCE_V0_STEPS * CONTROL_TIMESTEP, random=None, environment_kwargs=None,
               **task_kwargs):
    """Gym CartPole-v0: discrete push, 200 steps (the paper's actor-critic setting)."""
    return _environment(Balance(random=random, **task_kwargs), time_limit, environment_kwargs)


@SUITE.add("gym")
def balance_continuous(time_limit=BALANCE_V1_STEPS * CONTROL_TIMESTEP, random=None, environment_kwargs=None,
                       **task_kwargs):
    """CartPole-v1 with a continuous force in [-10, 10] N, for Gaussian policies."""
    return _environment(Balance(continuous=True, random=random, **task_kwargs),
                        time_limit, environment_kwargs)


@SUITE.add()
def swingup(time_limit=SWINGUP_STEPS * CONTROL_TIMESTEP, random=None, environment_kwargs=None):
    """Swing up from hanging down; shaped reward in [0, 1]; 1000 steps."""
    return _environment(Swingup(random=random), time_limit, environment_kwargs)
