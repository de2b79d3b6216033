"""Scripted controllers, the ``--policy scripted`` of ``pgmj video`` and the policies the checks film:
`CartPoleLQR` (LQR on Gym's linearised equations; bang-bang for the discrete push) for the balance
tasks, `CartPoleSwingup` (energy pumping, then the LQR) for swingup, `FigureEight` for f1tenth/drive,
`pgmj.drivers.lane.LaneKeeper` for the lane tasks and the best classical racer (`pgmj.drivers.BASELINE`) for the race. Each has ``act(observation, greedy=True)`` like a trained policy.
"""

import math

import numpy as np

from pgmj.drivers.centreline import PURE_PURSUIT_TUNED, CentrelinePurePursuit
from pgmj.drivers.lane import LaneKeeper

__all__ = ["CartPoleLQR", "CartPoleSwingup", "FigureEight", "LaneKeeper", "CentrelinePurePursuit", "PURE_PURSUIT_TUNED",
           "scripted_policy"]


class CartPoleLQR:
    """Discrete-time LQR on Gym's equations linearised about the upright, (x, ẋ, θ, θ̇).

    Linearised by `pgmj.reference.gym_cartpole.gym_linearisation`, held over the control period.
    A discrete push (two actions) takes the sign of the LQR force, a
    continuous one its value clipped to ±force_mag.
    """

    def __init__(self, action_spec, q=(1.0, 1.0, 10.0, 1.0), r=0.1):
        import scipy.linalg
        from pgmj.reference.gym_cartpole import GYM, gym_linearisation, zero_order_hold
        ad, bd = zero_order_hold(*gym_linearisation(GYM), GYM.tau)
        p = scipy.linalg.solve_discrete_are(ad, bd, np.diag(q), np.array([[r]]))
        self.gain = np.linalg.solve(bd.T @ p @ bd + r, bd.T @ p @ ad).ravel()
        self.force_mag = GYM.force_mag
        self.discrete = hasattr(action_spec, "num_values")

    def force(self, state) -> float:
        return float(-self.gain @ np.asarray(state, dtype=np.float64))

    def act(self, observation, greedy=True):
        force = self.force(observation["state"])
        if self.discrete:
            return 1 if force > 0 else 0
        return np.array([np.clip(force, -self.force_mag, self.force_mag)])


class CartPoleSwingup:
    """Energy pumping (Åström & Furuta) until the pole is near the top, then `CartPoleLQR`.

    The pole's energy relative to the upright, E = m_p g l (cos θ − 1) + ½ J θ̇²
    (J = 4/3 m_p l², the rod about its end), is driven to 0 by pushing the cart
    along −sign(θ̇ cos θ)(E − 0); a spring on x keeps the cart on the track.
    """

    def __init__(self, action_spec, pump_gain=30.0, capture_angle=0.35):
        from pgmj.tasks.cartpole import GYM
        self.lqr = CartPoleLQR(action_spec)
        self.gym, self.pump_gain, self.capture_angle = GYM, pump_gain, capture_angle

    def act(self, observation, greedy=True):
        x, x_dot, theta, theta_dot = observation["state"]
        theta = math.remainder(theta, 2 * math.pi)
        gym = self.gym
        if abs(theta) < self.capture_angle:
            force = self.lqr.force((x, x_dot, theta, theta_dot))
        else:
            energy = (gym.masspole * gym.gravity * gym.length * (math.cos(theta) - 1)
                      + 0.5 * (4.0 / 3.0) * gym.masspole * gym.length ** 2 * theta_dot ** 2)
            force = (self.pump_gain * energy * np.sign(theta_dot * math.cos(theta))
                     - 2.0 * x - 1.0 * x_dot)
        return np.array([np.clip(force, -gym.force_mag, gym.force_mag)])


class FigureEight:
    """A figure of eight for f1tenth/drive: a left circle, then a right circle, of radius R.

    Steering is open loop by time, φ = ±atan(L / R) (seed eq.: ρ = L / tan φ);
    the acceleration holds the speed, a = k (v − s), so a car starting at rest
    first accelerates straight for `run_up` seconds. The lateral acceleration
    on the circles is v² / R (1.5 m/s² by default, inside the kinematic regime).
    """

    def __init__(self, action_spec, radius=1.5, speed=1.5, run_up=1.0, control_timestep=0.01, speed_gain=4.0):
        from pgmj.tasks.f1tenth import CAR
        self.steer = math.atan(CAR.wheelbase / radius)
        if self.steer > CAR.steer_max:
            raise ValueError(f"a radius of {radius} m needs more than the car's {CAR.steer_max} rad of steering")
        self.speed, self.run_up, self.dt, self.speed_gain = speed, run_up, control_timestep, speed_gain
        self.circle_time = 2 * math.pi * radius / speed
        self.accel_max = CAR.accel_max
        self.step = 0

    def reset(self):
        self.step = 0

    def steer_at(self, t: float) -> float:
        if t < self.run_up:
            return 0.0
        phase = ((t - self.run_up) // self.circle_time) % 2
        return self.steer if phase == 0 else -self.steer

    def act(self, observation, greedy=True):
        t = self.step * self.dt
        self.step += 1
        speed = float(np.asarray(observation["speed"]).ravel()[0])
        accel = float(np.clip(self.speed_gain * (self.speed - speed), -self.accel_max, self.accel_max))
        return np.array([accel, self.steer_at(t)])


def scripted_policy(domain: str, task: str, action_spec, control_timestep: float, env=None):
    """The scripted policy of a task; the race's is the best classical driver (`pgmj.drivers.BASELINE`), which
    drives `env` (its track and the car's pose)."""
    if domain == "cartpole":
        return CartPoleSwingup(action_spec) if task == "swingup" else CartPoleLQR(action_spec)
    if task == "race":
        if env is None:
            raise ValueError("the race's scripted driver needs the env it drives (its track and the car's pose)")
        from pgmj.drivers import make_driver

        return make_driver("baseline", env)
    if domain == "f1tenth" and task == "drive":
        return FigureEight(action_spec, control_timestep=control_timestep)
    if domain == "f1tenth":
        return LaneKeeper(action_spec)
    raise ValueError(f"there is no scripted policy for {domain}/{task}")
