"""Reference models of the car: the seed's kinematic bicycle and the dynamic single-track model.

Each model's equations are one function, jitted by numba (`kinematic_rates`, `single_track_rates`: a loop over
the rows of states (N, size), compiled once and cached on disk, as f1tenth_gym's ``@njit(cache=True)``
``vehicle_dynamics_ks``/``_st``), so that one state (N = 1, the training worlds of `pgmj.tasks.bicycle`) costs about
a microsecond rather than numpy's per-call overhead; `kinematic_derivative` and `single_track_derivative` call them on
any batch shape (..., size). They are integrated with the one RK4 (`pgmj.reference.rk4.rk4_step`) at a chosen dt from a time series of
inputs (a, φ), and see the car's input limits (`limit_accel`, `limit_steer_rate`, |φ| ≤ steer_max) through the
same functions the MJCF task uses.

numba's cache is the ``__pycache__`` beside this file, or, where that is read-only (an installed wheel), numba's
user-wide cache folder; compiling costs about a second once per machine and Python, loading it a few ms.

Kinematic bicycle (seed, rear-axle origin), state (x, y, θ, s):
    ẋ = s·cos θ,  ẏ = s·sin θ,  θ̇ = s·tan φ / L,  ṡ = a.

Single-track "ST" model (CommonRoad vehicle models; f1tenth_gym's
``vehicle_dynamics_st``), state (x, y, δ, v, ψ, ψ̇, β) with (x, y) the CoG, β
the slip angle at the CoG, linear tyres with normalised cornering stiffness
C_Sf, C_Sr scaled by μ and the axle loads (with load transfer by a·h). Below
|v| = 0.5 m/s it switches to the kinematic model, as f1tenth_gym does (β̇ = 0
there). Its steering-rate input is the car's rate-limited servo toward φ.
"""

import math
from collections.abc import Callable

import numpy as np
from numba import njit, vectorize
from numpy.typing import ArrayLike

from pgmj.reference.rk4 import rk4_step
from pgmj.reference.vehicle import F1TENTH, VehicleParameters

G = 9.81               # f1tenth_gym's g (MuJoCo's default gravity too)
KINEMATIC_SWITCH = 0.5  # m/s: the ST model is kinematic below this speed (f1tenth_gym)


def applied_accel(speed: float, accel: float, accel_max: float, v_switch: float, speed_max: float,
                  speed_min: float) -> float:
    """`limit_accel`'s rule, one number at a time (NaN stays NaN); compiled by numba for numbers
    (`ACCEL_OF_NUMBERS`) and as a ufunc over arrays (`ACCEL_OF_ARRAYS`)."""
    upper = accel_max * v_switch / speed if speed > v_switch else accel_max
    a = -accel_max if accel < -accel_max else (upper if accel > upper else accel)
    if (speed >= speed_max and a > 0) or (speed <= speed_min and a < 0):
        return 0.0
    return a


def stepped_toward(current: float, target: float, step: float) -> float:
    """`steer_rate_step`'s rule, one number at a time: current + clip(target − current, −step, step); compiled as
    `applied_accel` is."""
    change = target - current
    return current + (-step if change < -step else (step if change > step else change))


# One rule each, two compilations: a call on numbers (the car's per-step servo, 0.2 µs) and a ufunc on arrays (the
# bicycle worlds' batch, the lap-time profile), whose call on numbers costs ten times as much. Both are lazy: numba
# compiles (or loads from its cache) at the first call.
# The ufuncs call the jitted rule through an element function of their own: numba names a cache entry by the
# function's name and line, so njit and vectorize of one function would share one entry, each overwriting the
# other's, and a process that loaded one after the other compiled crashed (a segmentation fault).
ACCEL_OF_NUMBERS, STEER_OF_NUMBERS = njit(cache=True)(applied_accel), njit(cache=True)(stepped_toward)


@vectorize(cache=True)
def ACCEL_OF_ARRAYS(speed, accel, accel_max, v_switch, speed_max, speed_min):  # noqa: N802 (a ufunc)
    return ACCEL_OF_NUMBERS(speed, accel, accel_max, v_switch, speed_max, speed_min)


@vectorize(cache=True)
def STEER_OF_ARRAYS(current, target, step):  # noqa: N802 (a ufunc)
    return STEER_OF_NUMBERS(current, target, step)


def numbers_or_arrays(of_numbers: Callable, of_arrays: Callable, *args: ArrayLike) -> float | np.ndarray:
    """`of_numbers`(*args) (a float) when the first two are floats, else the ufunc `of_arrays`(*args) (an array, or a
    float for 0-d arguments)."""
    if isinstance(args[0], float) and isinstance(args[1], float):
        return of_numbers(*args)
    value = of_arrays(*args)
    return value if isinstance(value, np.ndarray) else float(value)


def limit_accel(speed: ArrayLike, accel: ArrayLike, p: VehicleParameters = F1TENTH) -> float | np.ndarray:
    """The acceleration the car applies: |a| ≤ a_max, a_max·v_switch/v above v_switch
    (CommonRoad's power limit), and none beyond the speed limits (`applied_accel`)."""
    return numbers_or_arrays(ACCEL_OF_NUMBERS, ACCEL_OF_ARRAYS, speed, accel, p.accel_max, p.v_switch, p.speed_max,
                             p.speed_min)


def steer_rate_step(current: ArrayLike, steer: ArrayLike, dt: float,
                    p: VehicleParameters = F1TENTH) -> float | np.ndarray:
    """The steering-rate rule, its one home: the reference one control step on, toward ``steer`` by at most
    steer_rate_max·dt (the car's servo reference, `pgmj.tasks.f1tenth`, and `limit_steer_rate`)."""
    return numbers_or_arrays(STEER_OF_NUMBERS, STEER_OF_ARRAYS, current, steer, p.steer_rate_max * dt)


def limit_steer_rate(steer: ArrayLike, dt: float, steer0: ArrayLike = 0.0,
                     p: VehicleParameters = F1TENTH) -> np.ndarray:
    """The steering reference the car follows for a commanded series ``steer`` (T, ...):
    clipped to ±steer_max and moving at most steer_rate_max·dt a step, from steer0."""
    steer = np.clip(np.asarray(steer, float), -p.steer_max, p.steer_max)
    out = np.empty_like(steer)
    current = np.broadcast_to(np.asarray(steer0, float), steer.shape[1:]).copy()
    for k in range(steer.shape[0]):
        current = steer_rate_step(current, steer[k], dt, p)
        out[k] = current
    return out


@njit(cache=True)
def kinematic_rates(state, accel, steer, wheelbase):
    """Seed eq.: (ẋ, ẏ, θ̇, ṡ) = (s cos θ, s sin θ, s tan φ / L, a) of states (N, 4) under accel, steer (N,)."""
    out = np.empty((state.shape[0], 4))
    for i in range(state.shape[0]):
        theta, s = state[i, 2], state[i, 3]
        out[i, 0] = s * math.cos(theta)
        out[i, 1] = s * math.sin(theta)
        out[i, 2] = s * math.tan(steer[i]) / wheelbase
        out[i, 3] = accel[i]
    return out


@njit(cache=True)
def single_track_rates(state, steer_rate, accel, lf, lr, h, m, I, mu, C_Sf, C_Sr):
    """f1tenth_gym's ``vehicle_dynamics_st`` of states (N, 7) = (x, y, δ, v, ψ, ψ̇, β) under steer_rate, accel (N,)."""
    out = np.empty((state.shape[0], 7))
    L = lf + lr
    for i in range(state.shape[0]):
        delta, v, psi, r, beta = state[i, 2], state[i, 3], state[i, 4], state[i, 5], state[i, 6]
        sv, a = steer_rate[i], accel[i]
        out[i, 2], out[i, 3] = sv, a
        if abs(v) < KINEMATIC_SWITCH:
            # kinematic branch (f1tenth_gym): (x, y) move along ψ, ψ̇ follows d/dt(v tan δ / L), β̇ = 0
            out[i, 0], out[i, 1] = v * math.cos(psi), v * math.sin(psi)
            out[i, 4] = v * math.tan(delta) / L
            out[i, 5] = a / L * math.tan(delta) + v / (L * math.cos(delta) ** 2) * sv
            out[i, 6] = 0.0
        else:
            load_f = G * lr - a * h
            load_r = G * lf + a * h
            out[i, 0], out[i, 1] = v * math.cos(psi + beta), v * math.sin(psi + beta)
            out[i, 4] = r
            out[i, 5] = (-mu * m / (v * I * L) * (lf ** 2 * C_Sf * load_f + lr ** 2 * C_Sr * load_r) * r
                         + mu * m / (I * L) * (lr * C_Sr * load_r - lf * C_Sf * load_f) * beta
                         + mu * m / (I * L) * lf * C_Sf * load_f * delta)
            out[i, 6] = ((mu / (v ** 2 * L) * (C_Sr * load_r * lr - C_Sf * load_f * lf) - 1) * r
                         - mu / (v * L) * (C_Sr * load_r + C_Sf * load_f) * beta
                         + mu / (v * L) * C_Sf * load_f * delta)
    return out


def over_rows(rates: Callable, state: ArrayLike, inputs: tuple, constants: tuple) -> np.ndarray:
    """`rates` (a jitted model over states (N, size) and inputs (N,)) on states (..., size), the inputs broadcast to
    the batch's shape."""
    state = np.asarray(state, dtype=float)
    batch = state.shape[:-1]
    rows = [np.ascontiguousarray(np.broadcast_to(np.asarray(u, dtype=float), batch)).reshape(-1) for u in inputs]
    return rates(state.reshape(-1, state.shape[-1]), *rows, *constants).reshape(state.shape)


def kinematic_derivative(state: np.ndarray, accel: ArrayLike, steer: ArrayLike,
                         p: VehicleParameters = F1TENTH) -> np.ndarray:
    """Seed eq. (`kinematic_rates`); state (..., 4)."""
    return over_rows(kinematic_rates, state, (accel, steer), (p.wheelbase,))


def single_track_constants(p: VehicleParameters = F1TENTH) -> tuple:
    """`single_track_rates`'s parameters of the car `p`."""
    return (p.lf, p.lr, p.h, p.mass, p.yaw_inertia, p.mu, p.C_Sf, p.C_Sr)


def single_track_derivative(state: np.ndarray, steer_rate: ArrayLike, accel: ArrayLike,
                            p: VehicleParameters = F1TENTH) -> np.ndarray:
    """f1tenth_gym's ``vehicle_dynamics_st`` (`single_track_rates`); state (..., 7) = (x, y, δ, v, ψ, ψ̇, β)."""
    return over_rows(single_track_rates, state, (steer_rate, accel), single_track_constants(p))


def steady_state_yaw_rate(speed: ArrayLike, steer: ArrayLike, p: VehicleParameters = F1TENTH) -> float | np.ndarray:
    """The ST model's linear steady state with the car's exact steering geometry:
    r = v·tan φ / (L + K·v²/g), K = `VehicleParameters.understeer_gradient` (rad/g).
    (ST's own small-angle form has φ for tan φ.) Works on arrays."""
    speed = np.asarray(speed, float)
    return speed * np.tan(steer) / (p.wheelbase + p.understeer_gradient() * speed ** 2 / G)


def steady_state_rear_sideslip(lateral_accel: ArrayLike, p: VehicleParameters = F1TENTH) -> np.ndarray:
    """|β_r| = (|a_y|/g)/(μ·C_Sr): the rear axle's slip angle in the linear range (rad); its
    velocity points outward of its heading (β_r has the sign opposite to the yaw rate's)."""
    return np.abs(np.asarray(lateral_accel, float)) / G / (p.mu * p.C_Sr)


def linear_single_track(speed: float, p: VehicleParameters = F1TENTH) -> tuple[np.ndarray, np.ndarray]:
    """The ST model linearised about straight driving at `speed` (> 0), in lane coordinates of the
    rear axle: state (e_y, e_ψ, v_y, r) with v_y the rear axle's lateral velocity in the body frame
    (v_y/v = β_r) and r the yaw rate; input φ. Continuous (A, B). Linear tyres at static load:
    F_f = C_αf·(φ − (v_y + L·r)/v), F_r = −C_αr·v_y/v (`VehicleParameters.cornering_stiffness`);
    m·(v̇_y + lr·ṙ + v·r) = F_f + F_r, I·ṙ = lf·F_f − lr·F_r, ė_y = v·e_ψ + v_y, ė_ψ = r."""
    v, m, I, lf, lr, L = speed, p.mass, p.yaw_inertia, p.lf, p.lr, p.wheelbase
    cf, cr = p.cornering_stiffness()
    # forces as rows over (v_y, r) and φ
    f_f, f_r = np.array([-cf / v, -cf * L / v]), np.array([-cr / v, 0.0])
    r_dot = (lf * f_f - lr * f_r) / I
    vy_dot = (f_f + f_r) / m - np.array([0.0, v]) - lr * r_dot
    b_r, b_vy = lf * cf / I, cf / m - lr * lf * cf / I
    a = np.array([[0.0, v, 1.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, *vy_dot],
                  [0.0, 0.0, *r_dot]])
    return a, np.array([[0.0], [0.0], [b_vy], [b_r]])


def _series(values, batch_shape):
    """An input series (T,) or (T, ...batch) broadcast to (T, ...batch)."""
    values = np.asarray(values, float)
    if values.ndim == 0:
        raise ValueError("an input series needs a time axis: pass an array of shape (T,) or (T, ...batch)")
    if values.ndim == 1:
        values = values.reshape(values.shape + (1,) * len(batch_shape))
    return np.broadcast_to(values, (values.shape[0],) + tuple(batch_shape))


def simulate_kinematic(state0: ArrayLike, accel: ArrayLike, steer: ArrayLike, dt: float, p: VehicleParameters = F1TENTH,
                       steer0: ArrayLike | None = None) -> np.ndarray:
    """Rolls the kinematic bicycle from state0 (..., 4) = (x, y, θ, s) through the input
    series accel, steer of shape (T,) or (T, ...batch). φ passes through the car's
    rate limit from steer0 (default: the first command, i.e. no initial transient).
    Returns the states (T + 1, ...batch, 4)."""
    state = np.array(state0, dtype=float)
    accel, steer = _series(accel, state.shape[:-1]), _series(steer, state.shape[:-1])
    steps = accel.shape[0]
    steer_ref = limit_steer_rate(steer, dt, steer[0] if steer0 is None else steer0, p)
    out = np.empty((steps + 1,) + state.shape)
    out[0] = state
    for k in range(steps):
        a = limit_accel(state[..., 3], accel[k], p)
        state = rk4_step(kinematic_derivative, state, dt, a, steer_ref[k], p)
        out[k + 1] = state
    return out


def single_track_from_rear_axle(pose_speed: ArrayLike, steer: ArrayLike = 0.0,
                                p: VehicleParameters = F1TENTH) -> np.ndarray:
    """ST state for a car at rear-axle (x, y, θ) and speed s, rolling without slip."""
    pose_speed = np.asarray(pose_speed, float)
    x, y, theta, s = np.moveaxis(pose_speed, -1, 0)
    steer = np.broadcast_to(steer, s.shape)
    beta = np.arctan(p.lr * np.tan(steer) / p.wheelbase)
    return np.stack([x + p.lr * np.cos(theta), y + p.lr * np.sin(theta), steer, s, theta,
                     s * np.tan(steer) / p.wheelbase, beta], axis=-1)


def rear_axle_from_single_track(state: np.ndarray, p: VehicleParameters = F1TENTH) -> np.ndarray:
    """Rear-axle (x, y, θ) of ST states (..., 7): the CoG less lr along the heading ψ."""
    x, y, psi = state[..., 0], state[..., 1], state[..., 4]
    return np.stack([x - p.lr * np.cos(psi), y - p.lr * np.sin(psi), psi], axis=-1)


def simulate_single_track(state0: ArrayLike, accel: ArrayLike, steer: ArrayLike, dt: float,
                          p: VehicleParameters = F1TENTH) -> np.ndarray:
    """Rolls the ST model from ST state0 (..., 7) through (accel, steer) series (T, ...).
    The steering rate is the car's servo: toward φ at up to steer_rate_max, reaching it
    within a step when it can. Returns the states (T + 1, ...batch, 7)."""
    state = np.array(state0, dtype=float)
    accel = _series(accel, state.shape[:-1])
    steer = np.clip(_series(steer, state.shape[:-1]), -p.steer_max, p.steer_max)
    steps = accel.shape[0]
    out = np.empty((steps + 1,) + state.shape)
    out[0] = state
    for k in range(steps):
        rate = np.clip((steer[k] - state[..., 2]) / dt, -p.steer_rate_max, p.steer_rate_max)
        a = limit_accel(state[..., 3], accel[k], p)
        state = rk4_step(lambda q, sv, acc: single_track_derivative(q, sv, acc, p), state, dt, rate, a)
        out[k + 1] = state
    return out
