"""The lap-time floor: a quasi-steady-state lap of a point mass on the minimum-curvature line.

On the racing line (`pgmj.reference.racing_line`) sampled every ~0.1 m, each sample's speed is capped by the
friction circle in the bend, v ≤ √(μ·g/|κ|), and by the top speed. A forward pass accelerates,
v_{i+1}² = v_i² + 2·a·ds with a ≤ min(drive(v), √((μg)² − (v²κ)²)), and a backward pass brakes at
b ≤ min(brake, √((μg)² − (v²κ)²)); the profile is the lowest of the three. A flying lap repeats itself
(the passes run twice round, from the slowest bend); a lap from rest starts the forward pass at v = 0 on the
start line (arc 0), capped by the flying profile. A point mass with a whole friction circle is optimistic,
so this is a floor, not a prediction.

| limit        | value                                             | where it comes from                              |
|--------------|---------------------------------------------------|--------------------------------------------------|
| grip         | μ·g (the friction circle, lateral and longitudinal) | `vehicle.F1TENTH.mu`, `bicycle.G`              |
| drive        | a_max, and a_max·v_switch/v above v_switch         | `bicycle.limit_accel` (CommonRoad's power limit) |
| brake        | min(a_max, μ·g)                                    | the car's |a| limit `F1TENTH.accel_max`; μg once braking reaches every wheel's grip |
| top speed    | min(v_max, the MuJoCo car's cap)                   | `F1TENTH.speed_max` (20), `F1TENTH.speed_cap` (12) |
| line         | the edges less the car's half-width and `FLOOR_MARGIN` | `F1TENTH.body_width` / 2                    |
"""

import dataclasses
import math

import numpy as np

from pgmj.reference.bicycle import G, limit_accel
from pgmj.reference.racing_line import RacingLine, minimum_curvature_line
from pgmj.reference.vehicle import F1TENTH, VehicleParameters

FLOOR_MARGIN = 0.05  # m kept between the car's side and an edge by the floor's line


@dataclasses.dataclass(frozen=True)
class Floor:
    """A track's floor (s): a lap from rest (from v = 0 on the start line) and a flying lap; the line and its
    flying speed profile (m/s at each of the line's samples)."""

    from_rest: float
    flying: float
    line: RacingLine
    speed: np.ndarray

    def as_dict(self) -> dict:
        return {"from_rest": self.from_rest, "flying": self.flying}


def brake_limit(p: VehicleParameters = F1TENTH, g: float = G) -> float:
    """The deceleration the floor allows (m/s²): the car's |a| limit, and no more than μ·g."""
    return min(abs(p.accel_max), p.mu * g)


def _grip_left(speed, kappa, grip):
    """√((μg)² − (v²κ)²): the longitudinal acceleration the friction circle leaves in a bend."""
    lateral = speed * speed * abs(kappa)
    return math.sqrt(max(grip * grip - lateral * lateral, 0.0))


def _forward(cap, kappa, ds, v0, grip, p):
    """The forward pass from v0 at sample 0 over len(cap) samples: each speed the lowest of the cap and what
    the drive and the grip left over the last step give."""
    out = np.empty(len(cap))
    v = min(v0, cap[0])
    out[0] = v
    for i in range(1, len(cap)):
        a = min(float(limit_accel(float(v), float(p.accel_max), p)), _grip_left(v, kappa[i - 1], grip))
        v = min(math.sqrt(v * v + 2.0 * a * ds), cap[i])
        out[i] = v
    return out


def _backward(cap, kappa, ds, grip, brake):
    """The backward pass, from the last sample at its cap: braking at most `brake`, within the grip."""
    out = np.empty(len(cap))
    v = cap[-1]
    out[-1] = v
    for i in range(len(cap) - 2, -1, -1):
        b = min(brake, _grip_left(v, kappa[i + 1], grip))
        v = min(math.sqrt(v * v + 2.0 * b * ds), cap[i])
        out[i] = v
    return out


def top_speed(p: VehicleParameters = F1TENTH) -> float:
    """The floor's top speed (m/s): CommonRoad's v_max or the MuJoCo car's stable cap, whichever is lower."""
    return min(p.speed_max, p.speed_cap)


def speed_profile(kappa, ds, p: VehicleParameters = F1TENTH, g: float = G, grip_factor: float = 1.0) -> np.ndarray:
    """The flying lap's speed (m/s) at each sample of a closed line of curvature `kappa` (N,) every `ds` m, with
    the friction circle scaled by `grip_factor` (1: the whole μ·g; a driver's profile may keep a reserve)."""
    kappa = np.asarray(kappa, float)
    grip = grip_factor * p.mu * g
    brake = min(brake_limit(p, g), grip)
    cap = np.minimum(np.sqrt(grip / np.maximum(np.abs(kappa), 1e-9)), top_speed(p))
    start = int(np.argmin(cap))  # the slowest bend: its speed is its cap, whatever came before
    order = np.r_[start:len(cap), 0:start]
    twice = np.concatenate((order, order))
    forward = _forward(cap[twice], kappa[twice], ds, cap[start], grip, p)[len(cap):]
    backward = _backward(cap[twice], kappa[twice], ds, grip, brake)[:len(cap)]
    speed = np.empty(len(cap))
    speed[order] = np.minimum(forward, backward)
    return speed


def lap_time(speed, ds) -> float:
    """The time (s) to cover a closed line at `speed` (N,) every `ds` m, the acceleration constant on each step."""
    speed = np.asarray(speed, float)
    following = np.roll(speed, -1)
    return float(np.sum(2.0 * ds / (speed + following)))


def floor_of_line(line: RacingLine, p: VehicleParameters = F1TENTH, g: float = G, start: int = 0) -> Floor:
    """The floor on `line`, the lap starting (and, from rest, standing) at sample `start`."""
    flying = speed_profile(line.curvature, line.spacing, p, g)
    order = np.r_[start:len(flying), 0:start, start]  # round to the start line again
    rest = _forward(flying[order], line.curvature[order], line.spacing, 0.0, p.mu * g, p)
    steps = 2.0 * line.spacing / (rest[:-1] + rest[1:])
    return Floor(from_rest=float(np.sum(steps)), flying=lap_time(flying, line.spacing), line=line, speed=flying)


def floor(centreline, widths, p: VehicleParameters = F1TENTH, g: float = G, margin: float = FLOOR_MARGIN) -> Floor:
    """The floor of a closed track: its minimum-curvature line (the car's half-width and `margin` inside the
    `widths` (N, 2) (right, left) of the `centreline` (N, 2)), the lap starting at the centreline's first point."""
    line = minimum_curvature_line(centreline, widths, p.body_width / 2 + margin)
    start = int(np.argmin(np.hypot(*(line.points - np.asarray(centreline, float)[0]).T)))
    return floor_of_line(line, p, g, start)
