"""The car at its friction limit: the figures a rigid body on Coulomb tyres must reach (docs/REFERENCE.md,
"The car at the limit"), for `pgmj validate car`.

- Full-lock Coulomb limit (steady, sideslip neglected, rear drive, bicycle angle δ = steer_max):
  the front alone limits at a_y = μ·g·cos δ; the rear, which also carries the drive force
  balancing the front force's drag F_f·sin δ, at
  a_y = μ·g·(l_f/l_r)·cos δ / √((l_f/l_r)²·cos²δ + sin²δ). The car's limit is the lower.
- The same with the drive shared equally by the axles (`full_lock_coulomb_limit_four_wheel`): front
  μ·g·cos(δ/2), rear μ·g·r/√(r² + tan²(δ/2)), r = l_f/l_r: 0.978 and 0.975 at the F1TENTH's full lock.
- Static rollover threshold on flat ground: a_y/g = (t/2)/h; a car with μ below it slides first.
- Tilt table (gravity tilted about the long axis): slides at tan θ = μ, tips at tan θ = (t/2)/h.
- Load transfer of a rigid body: the outer wheels together carry m·g/2 + m·a_y·h/t; the rear
  axle its static m·g·l_f/L + m·a_x·h/L.
"""

import math

from pgmj.reference.vehicle import F1TENTH, VehicleParameters

G = 9.81  # m/s², f1tenth_gym's and MuJoCo's
# a_y/(μg) above which a measured acceleration is not the tyres' (the whole car's friction bounds it by μg; 2% for
# MuJoCo's soft contacts and the measures' averaging windows): `pgmj validate car`'s skid pad, the race's pure pursuit
FRICTION_CEILING = 1.02


def full_lock_coulomb_limit_four_wheel(p: VehicleParameters = F1TENTH) -> tuple[float, float]:
    """(front, rear) lateral-acceleration limits at full lock in units of μ·g when both axles carry the same drive
    force X (the MuJoCo car's drive shaft through open differentials, issue 29), steady, sideslip neglected.
    Balance along the car: X·(1 + cos δ) = F_yf·sin δ, so X = F_yf·tan(δ/2); the yaw balance then gives
    F_yr = (l_f/l_r)·F_yf and m·a_y = F_yf·L/l_r. The front saturates at √(F_yf² + X²) = μ·F_zf:
    a_y = μ·g·cos(δ/2); the rear at √(F_yr² + X²) = μ·F_zr: a_y = μ·g·r/√(r² + tan²(δ/2)), r = l_f/l_r."""
    half = p.steer_max / 2
    ratio = p.lf / p.lr
    return math.cos(half), ratio / math.sqrt(ratio ** 2 + math.tan(half) ** 2)


def full_lock_coulomb_limit(p: VehicleParameters = F1TENTH) -> tuple[float, float]:
    """(front, rear) lateral-acceleration limits at full lock, in units of μ·g."""
    delta = p.steer_max
    ratio = p.lf / p.lr
    front = math.cos(delta)
    rear = ratio * math.cos(delta) / math.sqrt((ratio * math.cos(delta)) ** 2 + math.sin(delta) ** 2)
    return front, rear


def rollover_threshold(p: VehicleParameters = F1TENTH) -> float:
    """a_y/g at which the car would tip on flat ground: (t/2)/h."""
    return p.track_width / 2 / p.h


def tilt_table_slide_angle(p: VehicleParameters = F1TENTH) -> float:
    """θ (rad) of gravity's tilt about the long axis at which the car slides: arctan μ."""
    return math.atan(p.mu)


def tilt_table_tip_angle(p: VehicleParameters = F1TENTH) -> float:
    """θ (rad) at which the car would tip: arctan((t/2)/h)."""
    return math.atan(rollover_threshold(p))


def outer_wheels_load(lateral_accel: float, p: VehicleParameters = F1TENTH, g: float = G) -> float:
    """N carried by the two outer wheels together in steady cornering at |a_y|: m·g/2 + m·|a_y|·h/t."""
    return p.mass * g / 2 + p.mass * abs(lateral_accel) * p.h / p.track_width


def rear_axle_load(longitudinal_accel: float, p: VehicleParameters = F1TENTH, g: float = G) -> float:
    """N on the rear axle under a_x (forward +): m·g·l_f/L + m·a_x·h/L."""
    return p.mass * g * p.lf / p.wheelbase + p.mass * longitudinal_accel * p.h / p.wheelbase
