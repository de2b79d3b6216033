"""Gym's CartPole, the system the MJCF cart-pole is checked against (docs/REFERENCE.md): its constants
(`GYM`), its equations of motion, their linearisation about the upright, and Gym's own Euler step.

This module imports nothing else of pgmj (`pgmj.tasks.cartpole` takes `GYM` from here).
"""

import dataclasses
import math

import numpy as np
from numpy.typing import ArrayLike


@dataclasses.dataclass(frozen=True)
class GymCartPole:
    """Constants of Gymnasium 1.4's classic_control/cartpole.py (docs/REFERENCE.md)."""

    gravity: float = 9.8  # m/s^2
    masscart: float = 1.0  # kg
    masspole: float = 0.1  # kg
    length: float = 0.5  # m, the pole's half-length
    force_mag: float = 10.0  # N
    tau: float = 0.02  # s, the control period
    theta_threshold: float = 12 * 2 * math.pi / 360  # rad, 0.2095
    x_threshold: float = 2.4  # m
    start_range: float = 0.05  # every state uniform in +-start_range


GYM = GymCartPole()


def gym_state_derivative(state: np.ndarray, force: ArrayLike, c: GymCartPole = GYM) -> np.ndarray:
    """d/dt (x, ẋ, θ, θ̇) by Gym's equations, for a batch of states (..., 4) and forces (...)."""
    _, x_dot, theta, theta_dot = np.moveaxis(state, -1, 0)
    total_mass = c.masscart + c.masspole
    polemass_length = c.masspole * c.length
    sin, cos = np.sin(theta), np.cos(theta)
    temp = (force + polemass_length * theta_dot**2 * sin) / total_mass
    theta_acc = (c.gravity * sin - cos * temp) / (c.length * (4.0 / 3.0 - c.masspole * cos**2 / total_mass))
    x_acc = temp - polemass_length * theta_acc * cos / total_mass
    return np.stack((x_dot, x_acc, theta_dot, theta_acc), axis=-1)


def gym_linearisation(c: GymCartPole = GYM) -> tuple[np.ndarray, np.ndarray]:
    """Continuous A, B of Gym's equations about upright at rest: state (x, ẋ, θ, θ̇), input F in N.

    With M = m_c + m_p and D = l (4/3 − m_p/M): θ̈ = (g θ − F/M) / D, ẍ = F/M − m_p l θ̈ / M.
    """
    total = c.masscart + c.masspole
    d = c.length * (4.0 / 3.0 - c.masspole / total)
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    a[3, 2] = c.gravity / d
    a[1, 2] = -c.masspole * c.length * c.gravity / (total * d)
    b = np.array([[0.0], [1 / total + c.masspole * c.length / (total**2 * d)], [0.0], [-1 / (total * d)]])
    return a, b


def zero_order_hold(a: np.ndarray, b: np.ndarray, tau: float = GYM.tau) -> tuple[np.ndarray, np.ndarray]:
    """The discrete map of ẋ = A x + B u with u held over tau: (A_d, B_d)."""
    import scipy.linalg

    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = a, b
    e = scipy.linalg.expm(block * tau)
    return e[:n, :n], e[:n, n:]


def gym_euler_rollout(start: ArrayLike, forces: ArrayLike, tau: float = GYM.tau) -> np.ndarray:
    """Gym's own integrator: explicit Euler at tau, positions updated with the old velocities."""
    state = np.array(start, dtype=np.float64)
    states = [state]
    for k in range(np.shape(forces)[-1]):
        state = state + tau * gym_state_derivative(state, np.asarray(forces)[..., k])
        states.append(state)
    return np.stack(states, axis=-2)
