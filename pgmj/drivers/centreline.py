"""The race's drivers that see only the race's own observation (no map, no pose): the centreline's pure pursuit
and the linear rule.

| driver                   | steering                                          | throttle                                  |
|--------------------------|---------------------------------------------------|-------------------------------------------|
| `CentrelinePurePursuit`  | pure pursuit of the centreline rebuilt from κ(d)  | towards √(c·μ·g/|κ|) ahead, less braking  |
| `LinearRule`             | φ = atan(L·κ) − 0.5·e_y − e_ψ                     | towards √(0.8·μ·g/κ_max), κ_max the largest |κ(d)| observed |
"""

import math

import numpy as np

PURE_PURSUIT_STEP = 0.05  # m: the step that integrates the centreline ahead from its curvature samples
# The centreline pure pursuit as tuned by `scripts/sweep_pure_pursuit.py` on the train tracks (the slip car): the factor c
# of the speed profile and the look-ahead (m) of its best mean lap time
PURE_PURSUIT_TUNED = {"c": 0.5, "lookahead": 3.0}


class CentrelinePurePursuit:
    """Pure pursuit of the centreline (not a racing line) on the race's own observation, with the speed profile
    v = √(c·μ·g/|κ|) of the centreline's curvature ahead: the race's first baseline, kept as a control.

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




LINEAR_RULE_GRIP = 0.8  # the linear rule's corner speed √(0.8·μ·g/κ_max)
LINEAR_RULE_GAINS = (0.5, 1.0)  # rad per m of e_y, rad per rad of e_ψ


class LinearRule:
    """φ = atan(L·κ) − 0.5·e_y − e_ψ (κ the centreline's here), and a = k·(√(0.8·μ·g/κ_max) − s) with κ_max the
    largest |κ(d)| the race shows ahead (0–8 m): a control, linear in the lane state, beside the racing drivers."""

    def __init__(self, action_spec=None, speed_gain=4.0):
        from pgmj.reference.bicycle import G
        from pgmj.tasks.race import CAR

        self.car, self.speed_gain = CAR, float(speed_gain)
        self.grip = LINEAR_RULE_GRIP * CAR.mu * G

    def reset(self):
        pass

    def act(self, observation, greedy=True):
        state = np.asarray(observation["state"], dtype=np.float64)
        e_y, e_psi, speed, kappa = state[0], state[2], state[4], state[8:]
        target = math.sqrt(self.grip / max(float(np.abs(kappa).max()), 1e-6))
        accel = float(np.clip(self.speed_gain * (min(target, self.car.speed_max) - speed), -self.car.accel_max,
                              self.car.accel_max))
        steer = math.atan(self.car.wheelbase * kappa[0]) - LINEAR_RULE_GAINS[0] * e_y - LINEAR_RULE_GAINS[1] * e_psi
        return np.array([accel, float(np.clip(steer, -self.car.steer_max, self.car.steer_max))])


def race_view(env, scale="limits", continuous=False):
    """The dm_control race `env` through cart-pole's eyes (`pgmj.tasks.views.RaceView`), this module's tuned
    centreline pure pursuit's speed loop on the throttle: the race transfer's view."""
    from pgmj.tasks.views import RaceView

    return RaceView(env, CentrelinePurePursuit(**PURE_PURSUIT_TUNED).throttle, scale, continuous)


def race_as_cartpole(env):
    """`TrainConfig.env_wrapper` entry point: `race_view` unscaled (the lane transfer's ``identity`` view), to train
    or fine-tune a cart-pole policy's steering on the race."""
    return race_view(env, "identity")

