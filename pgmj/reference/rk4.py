"""The one RK4: the classical Runge-Kutta step every reference model and check integrates with (the car's bicycle
and single-track models, `pgmj.reference.bicycle` and `pgmj.reference.single_track`, the bicycle worlds of
`pgmj.tasks.bicycle`, and Gym's cart-pole equations in `pgmj.checks.cartpole`)."""

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike


def rk4_step(derivative: Callable[..., np.ndarray], state: np.ndarray, dt: float, *inputs: ArrayLike,
             k1: np.ndarray | None = None) -> np.ndarray:
    """One classical Runge-Kutta step with the inputs held over the step; `k1`: the rates at the step's start, if
    the caller has them already (the saturating single track reads them for its load transfer)."""
    if k1 is None:
        k1 = derivative(state, *inputs)
    k2 = derivative(state + 0.5 * dt * k1, *inputs)
    k3 = derivative(state + 0.5 * dt * k2, *inputs)
    k4 = derivative(state + dt * k3, *inputs)
    return state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
