"""The racing-line follower: what F1TENTH teams run, on the car's pose (their localisation; here the physics').

| part          | what                                                                                          |
|---------------|-----------------------------------------------------------------------------------------------|
| line          | minimum curvature (`pgmj.reference.racing_line`), the car's half-width and `margin` inside the edges, through the start |
| speed profile | forward–backward (`pgmj.reference.lap_time.speed_profile`) at `grip`·μ·g, the drive at `drive_grip`·μ·g, ≤ `speed_limit` |
| steering      | Stanley at the front axle (Thrun et al. 2006): φ = atan(L·κ) + K·v²κ/g + ψ_e + atan(k·e/(k_s + s)), plus a small integral of e |
| heading       | ψ_e against the heading the car holds on the line: the nose (v²κ/g)/(μ·C_Sr) inside, the rear axle's sideslip |
| start         | the start's offset from the line faded out (once) over `JOIN_LENGTH`                           |
| off the line  | no faster than rejoining it over s·`join_time` allows, from the offset and the angle the car moves at to it |
| speed loop    | a = a_profile + k_v·(v_target − s), the profile read `preview` s ahead: its acceleration fed forward, first order (no overshoot) |
| friction      | the throttle and brake within √((grip·μg)² − a_y²)                                            |

Tuned on the `TRAIN_TRACKS` only (`scripts/sweep_pure_pursuit.py --driver racing-line`: their five starts and four
stress starts 1.5x the held-out box): `TUNED`, on the issue-29 car (it brakes at μg, and is stable to its 12 m/s
`speed_cap`, the speed limit here; the old car's hinge held the driver to 10 m/s).
"""

import dataclasses
import functools
import math

import numpy as np

from pgmj.reference.bicycle import G
from pgmj.reference.vehicle import F1TENTH
from pgmj.tasks.track import RACING_LINE_MARGIN

MARGIN = RACING_LINE_MARGIN  # m between the car's side and an edge on the line (its home: the line's, which renders draw)
TUNED = {"grip": 0.9, "gain": 5.0, "softening": 1.0, "speed_gain": 10.0, "preview": 0.1, "join_time": 1.5,
         "integral_gain": 0.5, "speed_limit": F1TENTH.speed_cap, "margin": MARGIN, "drive_grip": 0.8}
JOIN_LENGTH = 3.0  # m of line over which the start's offset from it fades out
INTEGRAL_LIMIT = 0.1  # m·s: the integral of e held within this (0.05 rad of steering at the tuned gain)


def track_line(track, margin=MARGIN):
    """The racing line of a `pgmj.tasks.track.Track`, the car's half-width and `margin` inside, through the start
    (the race starts the car on the centreline's first point), computed once (`pgmj.tasks.track.racing_line`)."""
    from pgmj.tasks.track import racing_line

    return racing_line(track, margin)


@functools.lru_cache(maxsize=64)
def track_floor(track):
    """The lap-time floor (`pgmj.reference.lap_time.Floor`) of a Track, computed once a track."""
    from pgmj.reference.lap_time import floor

    return floor(track.points, track.widths)



def track_floors(names) -> dict:
    """{name: {"from_rest": s, "flying": s}}: the floors of the benchmark tracks `names`, as the study prints them
    beside each lap time."""
    from pgmj.tasks.race import race_track

    return {name: track_floor(race_track(name)).as_dict() for name in names}

class RacingLineFollower:
    """Pure pursuit on the minimum-curvature line with a friction-limited speed profile (the module doc).
    `env`: the dm_control race whose car it drives (its track, read at each `reset`, and the car's pose)."""

    def __init__(self, env, grip=TUNED["grip"], gain=TUNED["gain"], softening=TUNED["softening"],
                 speed_gain=TUNED["speed_gain"], preview=TUNED["preview"], join_time=TUNED["join_time"],
                 integral_gain=TUNED["integral_gain"], margin=TUNED["margin"], speed_limit=TUNED["speed_limit"],
                 drive_grip=TUNED["drive_grip"]):
        from pgmj.tasks.race import CAR

        if not (0 < grip <= 1.0 and gain > 0 and softening > 0 and speed_gain > 0 and preview >= 0):
            raise ValueError(f"grip must be in (0, 1], gain, softening and speed_gain positive, preview non-negative;"
                             f" got {grip!r}, {gain!r}, {softening!r}, {speed_gain!r}, {preview!r}")
        self.env, self.car = env, CAR
        self.grip, self.gain, self.softening = float(grip), float(gain), float(softening)
        self.speed_gain, self.preview, self.margin = float(speed_gain), float(preview), float(margin)
        self.join_time, self.integral_gain = float(join_time), float(integral_gain)
        self.sideslip = 1 / (CAR.mu * CAR.C_Sr)  # rad of rear-axle sideslip per g of lateral acceleration
        self.speed_limit = CAR.speed_max if speed_limit is None else float(speed_limit)
        self.drive_limit = min(CAR.accel_max, float(drive_grip) * CAR.mu * G)  # m/s²: the throttle's (and the profile's)
        self.understeer = 1 / (CAR.mu * CAR.C_Sf) - 1 / (CAR.mu * CAR.C_Sr)  # rad per g (docs/REFERENCE.md)
        self._track = None
        self.reset()

    def reset(self):
        from pgmj.reference.lap_time import speed_profile

        track = self.env.task.track
        if track is not self._track:
            self._track = track
            self.line = track_line(track, self.margin)
            car = dataclasses.replace(self.car, speed_max=min(self.car.speed_max, self.speed_limit),
                                      accel_max=self.drive_limit)
            self.speed = speed_profile(self.line.curvature, self.line.spacing, car, grip_factor=self.grip)
            following = np.roll(self.speed, -1)
            self.accel = (following ** 2 - self.speed ** 2) / (2 * self.line.spacing)  # the profile's a along it
            self._x, self._y = self.line.points[:, 0].copy(), self.line.points[:, 1].copy()
            segment = np.roll(self.line.points, -1, axis=0) - self.line.points
            self._heading = np.arctan2(segment[:, 1], segment[:, 0])
        self._index, self._integral = None, 0.0
        self._join = None  # the front axle's offset from the line at the start: set at the first act
        self._travelled = 0.0  # m of line covered since the start (not modulo the lap: the fade happens once)

    def _nearest(self, x, y) -> int:
        n = len(self._x)
        if self._index is None:
            self._index = int(np.argmin((self._x - x) ** 2 + (self._y - y) ** 2))
            return self._index
        window = (self._index + np.arange(-20, 80)) % n  # the car moves forward at most ~8 m/s·0.02 s a step
        self._index = int(window[np.argmin((self._x[window] - x) ** 2 + (self._y[window] - y) ** 2)])
        return self._index

    def act(self, observation=None, greedy=True):
        x, y, theta, vx, vy, _ = self.env.physics.planar_state()
        speed = vx * math.cos(theta) + vy * math.sin(theta)
        # Stanley (Thrun et al. 2006) at the front axle: φ = atan(L·κ) + ψ_e + atan(k·e / (k_s + s))
        fx, fy = x + self.car.wheelbase * math.cos(theta), y + self.car.wheelbase * math.sin(theta)
        previous = self._index
        j = self._nearest(fx, fy)
        n, ds = len(self._x), self.line.spacing
        if previous is not None:
            self._travelled += ((j - previous + n // 2) % n - n // 2) * ds
        heading = self._heading[j]
        e = -(fx - self._x[j]) * math.sin(heading) + (fy - self._y[j]) * math.cos(heading)  # the front left of it
        # joining the line from the start: the offset the car starts at, faded out over `JOIN_LENGTH` (a cosine), so
        # that it rejoins without the overshoot a full-lock dive at a line up to 0.8 m away would give
        if self._join is None:
            self._join = e
        slope = 0.0  # the faded path's angle to the line (rad)
        if self._travelled < JOIN_LENGTH:
            phase = math.pi * max(self._travelled, 0.0) / JOIN_LENGTH
            e -= self._join * 0.5 * (1 + math.cos(phase))
            slope = -self._join * 0.5 * math.pi / JOIN_LENGTH * math.sin(phase)
        # the heading the car holds on the line: its rear axle slips outward by β_r = (a_y/g)/(μ·C_Sr) (the linear
        # tyre, docs/REFERENCE.md), so the nose points that much inward of the line's heading
        kappa = self.line.curvature[j]
        psi_e = math.remainder(heading - theta, 2 * math.pi) + self.sideslip * speed * speed * kappa / G
        # the bend's curvature fed forward with the understeer it needs (K = 1/(μC_Sf) − 1/(μC_Sr) rad per g); what
        # the linear tyre leaves unexplained would hold the car off the line: a small integral of e takes it out
        dt = self.env.control_timestep()
        self._integral = min(max(self._integral + e * dt, -INTEGRAL_LIMIT), INTEGRAL_LIMIT)
        steer = (math.atan(self.car.wheelbase * kappa) + self.understeer * speed * speed * kappa / G + psi_e
                 - math.atan2(self.gain * e, self.softening + max(speed, 0.0)) - self.integral_gain * self._integral)
        i = (j - int(round(self.car.wheelbase / ds))) % n  # the rear axle's sample, for the speed profile
        k = (i + int(round(self.preview * max(speed, 0.0) / ds))) % n
        grip = self.grip * self.car.mu * G
        # off the line (joining it from the start, or after a slip), no faster than a bend of the curvature it takes
        # to rejoin over the look-ahead ℓ = s·`join_time` allows: from the offset e, the car's velocity at the angle
        # θ to the (faded) line, the path e + θx + κx²/2 is back on it at x = ℓ for κ_join = 2|e + θℓ|/ℓ²; within
        # the grip
        reach = max(speed, 1.0) * self.join_time
        drift = math.remainder(math.atan2(vy, vx) - heading, 2 * math.pi) - slope if speed > 1.0 else 0.0
        join = math.sqrt(grip / max(2 * abs(e + drift * reach) / reach ** 2 + abs(self.line.curvature[j]), 1e-6))
        target = min(self.speed[k], join)
        accel = (self.accel[k] if target == self.speed[k] else 0.0) + self.speed_gain * (target - speed)
        # what the friction circle leaves beside the bend's lateral acceleration
        lateral = speed * speed * abs(self.line.curvature[i])
        room = math.sqrt(max(grip * grip - lateral * lateral, 0.1 * grip * grip))
        accel = min(max(accel, -room), min(room, self.drive_limit))
        return np.array([float(np.clip(accel, -self.car.accel_max, self.car.accel_max)),
                         float(np.clip(steer, -self.car.steer_max, self.car.steer_max))])
