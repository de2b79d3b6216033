"""Scripted controllers, the ``--policy scripted`` of ``pgmj video`` and the policies the checks film:
`CartPoleLQR` (LQR on Gym's linearised equations; bang-bang for the discrete push) for the balance
tasks, `CartPoleSwingup` (energy pumping, then the LQR) for swingup, `FigureEight` for f1tenth/drive,
`LaneKeeper` for the lane tasks and `PurePursuit` (with a curvature speed profile) for the race. Each has ``act(observation, greedy=True)`` like a trained policy.
"""

import math

import numpy as np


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


class LaneKeeper:
    """A linear state feedback on the lane state (e_y, ė_y, e_ψ, ė_ψ): steer right when it is positive.

    With `pgmj.tasks.f1tenth`'s conventions a positive lane state means left of
    the lane or turning left; discrete action 1 steers right, and the
    continuous φ is −gain·state, clipped to the steering limit.
    """

    def __init__(self, action_spec, gain=(2.0, 0.6, 2.5, 0.3)):
        from pgmj.tasks.f1tenth import CAR
        self.gain = np.asarray(gain)
        self.discrete = hasattr(action_spec, "num_values")
        self.steer_max = CAR.steer_max

    def act(self, observation, greedy=True):
        u = float(self.gain @ observation["state"])
        if self.discrete:
            return 1 if u > 0 else 0
        return np.array([np.clip(-u, -self.steer_max, self.steer_max)])


PURE_PURSUIT_STEP = 0.05  # m: the step that integrates the centreline ahead from its curvature samples
# The race baseline as tuned by `scripts/sweep_pure_pursuit.py` on the train tracks (the slip car): the factor c
# of the speed profile and the look-ahead (m) of its best mean lap time
PURE_PURSUIT_TUNED = {"c": 0.5, "lookahead": 3.0}


class PurePursuit:
    """Pure pursuit on the race's own observation, with the speed profile v = √(c·μ·g/|κ|).

    The centreline ahead is rebuilt from the observed curvatures κ(d) (`pgmj.tasks.race.CURVATURE_LOOKAHEAD`,
    linear between samples): heading Ψ(d) = ∫κ, position ∫(cos Ψ, sin Ψ), in the frame of the car's
    projection on it, where the rear axle sits at (0, e_y) heading e_ψ. The target is the point `lookahead`
    metres ahead; the rear axle steers onto the arc through it: φ = atan(2L·sin α / ℓ) (Coulter 1992), α its
    bearing, ℓ its distance. The speed target is the corner speed √(c·μ·g/|κ(d)|) of every sample ahead,
    less what braking at c·μ·g over d can shed (√(v² + 2·c·μ·g·d)), and a = `speed_gain`·(v_target − s),
    clipped to ±c·μ·g too (a tyre's friction spent on throttle is not there for the bend).
    """

    def __init__(self, action_spec=None, lookahead=1.0, c=0.8, speed_gain=4.0, speed_limit=None):
        from pgmj.reference.bicycle import G
        from pgmj.tasks.race import CAR, CURVATURE_LOOKAHEAD

        if not (lookahead > 0 and c > 0):
            raise ValueError(f"lookahead and c must be positive, got {lookahead!r} and {c!r}")
        self.lookahead, self.c, self.speed_gain = float(lookahead), float(c), float(speed_gain)
        self.grip = c * CAR.mu * G  # m/s²: the lateral (and braking) acceleration the profile allows
        self.distances = np.asarray(CURVATURE_LOOKAHEAD)
        if lookahead > self.distances[-1]:
            raise ValueError(f"lookahead must be within the observed {self.distances[-1]} m, got {lookahead!r}")
        self.car = CAR
        self.speed_limit = CAR.speed_max if speed_limit is None else float(speed_limit)
        self._along = np.arange(0.0, self.lookahead + 0.5 * PURE_PURSUIT_STEP, PURE_PURSUIT_STEP)

    def reset(self):
        pass

    def target_speed(self, curvatures) -> float:
        corner = np.sqrt(self.grip / np.maximum(np.abs(curvatures), 1e-6))
        return float(min(self.speed_limit, np.min(np.sqrt(corner ** 2 + 2 * self.grip * self.distances))))

    def steer(self, e_y, e_psi, curvatures) -> float:
        kappa = np.interp(self._along, self.distances, curvatures)
        heading = np.concatenate(([0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * PURE_PURSUIT_STEP)))
        x = np.sum(np.cos(0.5 * (heading[1:] + heading[:-1]))) * PURE_PURSUIT_STEP
        y = np.sum(np.sin(0.5 * (heading[1:] + heading[:-1]))) * PURE_PURSUIT_STEP
        dx, dy = x, y - e_y  # the target from the rear axle, in the centreline's frame
        ahead = dx * math.cos(e_psi) + dy * math.sin(e_psi)
        left = -dx * math.sin(e_psi) + dy * math.cos(e_psi)
        distance = math.hypot(ahead, left)
        phi = math.atan(2 * self.car.wheelbase * left / max(distance, 1e-6) ** 2)  # 2L·sin α / ℓ, sin α = left/ℓ
        return float(np.clip(phi, -self.car.steer_max, self.car.steer_max))

    def throttle(self, observation) -> float:
        """The speed loop alone: a = `speed_gain`·(v_target − s), within the friction the profile leaves."""
        state = np.asarray(observation["state"], dtype=np.float64)
        limit = min(self.grip, self.car.accel_max)  # the friction the profile leaves, spent either way
        return float(np.clip(self.speed_gain * (self.target_speed(state[8:]) - state[4]), -limit, limit))

    def act(self, observation, greedy=True):
        state = np.asarray(observation["state"], dtype=np.float64)
        return np.array([self.throttle(observation), self.steer(state[0], state[2], state[8:])])


def scripted_policy(domain: str, task: str, action_spec, control_timestep: float):
    if domain == "cartpole":
        return CartPoleSwingup(action_spec) if task == "swingup" else CartPoleLQR(action_spec)
    if task == "race":
        return PurePursuit(action_spec)
    if domain == "f1tenth" and task == "drive":
        return FigureEight(action_spec, control_timestep=control_timestep)
    if domain == "f1tenth":
        return LaneKeeper(action_spec)
    raise ValueError(f"there is no scripted policy for {domain}/{task}")
