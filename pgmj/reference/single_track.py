"""The single-track model past its linear range: saturating tyres, load transfer and the car's drive.

f1tenth_gym's ST (`pgmj.reference.bicycle`) has linear tyres without a friction cap, so it is
a reference only below about 0.4·μ·g. This model keeps ST's axles and cornering stiffness
C_α = μ·C_S·F_z but lets each axle's force saturate (docs/REFERENCE.md, "Single track past the
linear range"). State (x, y, ψ, v_x, v_y, r, s_ref): the CoG's position, the heading, the body-frame
velocity of the CoG, the yaw rate, and the drive's reference speed. Inputs per step: the bicycle
acceleration a and steering angle δ (through the car's rate limit, `bicycle.limit_steer_rate`).

    m·(v̇_x − v_y·r) = F_xr + F_xf·cos δ − F_yf·sin δ
    m·(v̇_y + v_x·r) = F_yr + F_xf·sin δ + F_yf·cos δ
    I·ṙ            = l_f·(F_yf·cos δ + F_xf·sin δ) − l_r·F_yr
    α_f = δ − atan2(v_y + l_f·r, v_x),   α_r = −atan2(v_y − l_r·r, v_x)
    F_zf = m·(g·l_r − a_x·h)/L,   F_zr = m·(g·l_f + a_x·h)/L,   a_x = v̇_x − v_y·r (previous step's)

The drive is the car's (`pgmj.tasks.f1tenth`): a feed-forward m·a shared equally by the axles
(the four-wheel tendon's equal torques) and the rear speed servo k_v·(s_ref − v_x), ṡ_ref = a.
Each axle's lateral force has the friction ellipse's room left by its drive force,
F_y,max = √((μ·F_z)² − F_x²), and follows one of `TYRE_LAWS`:

- ``"linear"``: F_y = C_α·α clipped to ±F_y,max, the slip car's hinge spring and Coulomb contact;
- ``"fiala"``: Fiala's brush tyre (E. Fiala, 1954; Pacejka, *Tire and Vehicle Dynamics*, the brush model
  with a parabolic contact pressure), with z = tan α:
  F_y = C_α·z − (C_α·z)²/(3·F_max)·sgn z + (C_α·z)³/(27·F_max²) for |z| < 3·F_max/C_α, else F_max·sgn z.
  The same C_α at α → 0, but it rounds off from the start: at α = 1/C_S it gives 0.70·F_max where the
  linear law gives F_max. The slip car's hinge is the linear law, so ``"linear"`` is its reference; Fiala's
  is there to show how much the tyre law matters.

The model is one function jitted by numba (`rates`, over states (N, 7), as `pgmj.reference.bicycle`'s), called on any
batch shape by `derivative`; RK4 at the given dt (`pgmj.reference.rk4.rk4_step`). `rates` with the ``"linear"``
law is also the ``stl`` training world's (`pgmj.tasks.bicycle`), over its envs.
"""

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from pgmj.reference.bicycle import G, limit_steer_rate, over_rows
from pgmj.reference.rk4 import rk4_step
from pgmj.reference.vehicle import F1TENTH, VehicleParameters

TYRE_LAWS = ("linear", "fiala")


@njit(cache=True)
def clipped(value, low, high):
    """np.clip's value for one number (NaN stays NaN: a blow-up is not hidden)."""
    return low if value < low else (high if value > high else value)


@njit(cache=True)
def axle_force(alpha, stiffness, limit, fiala):
    """F_y of an axle at slip angle α (rad) with cornering stiffness C_α (N/rad) and friction room F_max (N): the
    linear law clipped at ±F_max, or (`fiala`) Fiala's brush tyre."""
    if not fiala:
        return clipped(stiffness * alpha, -limit, limit)
    z = math.tan(alpha)
    limit = 1e-9 if limit < 1e-9 else limit
    u = clipped(stiffness * abs(z) / (3 * limit), 0.0, 1.0)  # 1 at full sliding
    sign = 1.0 if z > 0 else (-1.0 if z < 0 else z)  # np.sign's (0 and NaN as they are)
    return sign * limit * (1 - (1 - u) ** 3)


def checked_law(law: str) -> bool:
    """True for Fiala's law, False for the linear one; one sentence for any other."""
    if law not in TYRE_LAWS:
        raise ValueError(f"law must be one of {', '.join(TYRE_LAWS)}, got {law!r}")
    return law == "fiala"


def lateral_force(alpha: ArrayLike, stiffness: ArrayLike, limit: ArrayLike, law: str = "linear") -> np.ndarray:
    """`axle_force` of arrays (broadcast together), under the law named `law`."""
    fiala = checked_law(law)
    alpha, stiffness, limit = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (alpha, stiffness, limit)))
    return np.array([axle_force(a, c, f, fiala) for a, c, f in zip(alpha.ravel().tolist(), stiffness.ravel().tolist(),
                                                                   limit.ravel().tolist())]).reshape(alpha.shape)


@njit(cache=True)
def rates(state, accel, steer, accel_x, fiala, m, I, lf, lr, h, mu, C_Sf, C_Sr, speed_kv):
    """d/dt of states (N, 7) = (x, y, ψ, v_x, v_y, r, s_ref) under accel, steer (N,) (a, δ); accel_x (N,) the
    longitudinal acceleration that sets the load transfer (the previous step's)."""
    out = np.empty((state.shape[0], 7))
    L = lf + lr
    for i in range(state.shape[0]):
        psi, vx, vy, r, s_ref = state[i, 2], state[i, 3], state[i, 4], state[i, 5], state[i, 6]
        a, steer_angle, ax = accel[i], steer[i], accel_x[i]
        vxs = 1e-3 if abs(vx) < 1e-3 else vx
        alpha_f = steer_angle - math.atan2(vy + lf * r, vxs)
        alpha_r = -math.atan2(vy - lr * r, vxs)
        load_f = m * (G * lr - ax * h) / L
        load_r = m * (G * lf + ax * h) / L
        load_f, load_r = (0.0 if load_f < 0 else load_f), (0.0 if load_r < 0 else load_r)
        fx_f = clipped(0.5 * m * a, -mu * load_f, mu * load_f)
        fx_r = clipped(0.5 * m * a + speed_kv * (s_ref - vx), -mu * load_r, mu * load_r)
        fy_f = axle_force(alpha_f, mu * C_Sf * load_f, math.sqrt((mu * load_f) ** 2 - fx_f ** 2), fiala)
        fy_r = axle_force(alpha_r, mu * C_Sr * load_r, math.sqrt((mu * load_r) ** 2 - fx_r ** 2), fiala)
        c, s = math.cos(steer_angle), math.sin(steer_angle)
        cp, sp = math.cos(psi), math.sin(psi)
        out[i, 0], out[i, 1], out[i, 2] = vx * cp - vy * sp, vx * sp + vy * cp, r
        out[i, 3] = (fx_r + fx_f * c - fy_f * s) / m + vy * r
        out[i, 4] = (fy_r + fx_f * s + fy_f * c) / m - vx * r
        out[i, 5] = (lf * (fy_f * c + fx_f * s) - lr * fy_r) / I
        out[i, 6] = a
    return out


def constants(p: VehicleParameters = F1TENTH) -> tuple:
    """`rates`'s parameters of the car `p`, after the law."""
    return (p.mass, p.yaw_inertia, p.lf, p.lr, p.h, p.mu, p.C_Sf, p.C_Sr, p.speed_kv)


def derivative(state: np.ndarray, accel: ArrayLike, steer: ArrayLike, p: VehicleParameters = F1TENTH, law: str = "linear",
               accel_x: ArrayLike = 0.0) -> np.ndarray:
    """`rates` of states (..., 7) under (a, δ) and the load transfer's accel_x, with the tyre law named `law`."""
    return over_rows(rates, state, (accel, steer, accel_x), (checked_law(law), *constants(p)))


def from_rear_axle(pose_speed: ArrayLike, steer: ArrayLike = 0.0, p: VehicleParameters = F1TENTH) -> np.ndarray:
    """State for a car at rear-axle (x, y, θ) and speed s rolling on the kinematic circle of `steer`."""
    x, y, theta, speed = np.moveaxis(np.asarray(pose_speed, float), -1, 0)
    r = speed * np.tan(steer) / p.wheelbase
    return np.stack([x + p.lr * np.cos(theta), y + p.lr * np.sin(theta), theta, speed,
                     p.lr * r, r, speed], axis=-1)


def rear_axle(state: np.ndarray, p: VehicleParameters = F1TENTH) -> np.ndarray:
    """Rear-axle (x, y, θ) of states (..., 7)."""
    x, y, psi = state[..., 0], state[..., 1], state[..., 2]
    return np.stack([x - p.lr * np.cos(psi), y - p.lr * np.sin(psi), psi], axis=-1)


def rear_sideslip(state: np.ndarray, p: VehicleParameters = F1TENTH) -> np.ndarray:
    """β_r: the angle from the heading to the rear axle's velocity (rad), as `pgmj.checks.car_measure`'s."""
    return np.arctan2(state[..., 4] - p.lr * state[..., 5], state[..., 3])


def simulate(state0: ArrayLike, accel: ArrayLike, steer: ArrayLike, dt: float, p: VehicleParameters = F1TENTH,
             law: str = "linear") -> np.ndarray:
    """Rolls states (..., 7) through input series (T,) with the car's steering-rate limit; RK4 at dt.
    Returns (T + 1, ..., 7)."""
    checked_law(law)
    state = np.array(state0, dtype=float)
    accel, steer = np.asarray(accel, float), np.asarray(steer, float)
    steer_ref = limit_steer_rate(steer, dt, steer[0], p)
    out = np.empty((len(accel) + 1,) + state.shape)
    out[0] = state
    accel_x = np.zeros(state.shape[:-1])
    for k in range(len(accel)):
        def f(q, a=accel[k], d=steer_ref[k]):
            return derivative(q, a, d, p, law, accel_x)
        d = f(state)
        new = rk4_step(lambda q: f(q), state, dt, k1=d)
        accel_x = d[..., 3] - state[..., 4] * state[..., 5]
        state = new
        out[k + 1] = state
    return out


def full_lock_breakaway_speed(p: VehicleParameters = F1TENTH, law: str = "linear", accel: float = 0.25,
                              speed_from: float = 0.5, speed_to: float = 5.0,
                              dt: float = 0.002) -> tuple[float, np.ndarray]:
    """The skid pad (full lock, speed ramp `accel`) of this model: (the speed where the rear axle's sideslip
    first passes 1/C_Sr, or inf, and the run). A rough closed form for comparison:
    √(limit·μ·g·L/tan δ) with `pgmj.reference.limit.full_lock_coulomb_limit`."""
    steps = int(round((speed_to - speed_from) / accel / dt))
    start = from_rear_axle(np.array((0.0, 0.0, 0.0, speed_from)), p.steer_max, p)
    run = simulate(start, np.full(steps, accel), np.full(steps, p.steer_max), dt, p, law)
    beta = np.abs(rear_sideslip(run, p))
    past = np.nonzero(beta > 1 / p.C_Sr)[0]
    return (float(run[past[0], 3]) if len(past) else math.inf), run
