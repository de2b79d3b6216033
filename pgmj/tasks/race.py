"""The race: laps of a closed track as fast as the car can, registered as ``f1tenth/race``.

The benchmark tracks are generated from seeds (`pgmj.tasks.track.generated_centreline`) and named here
(`RACE_TRACKS`), split into `TRAIN_TRACKS` and the held-out `HELD_OUT_TRACKS` (the first four of which are
`TEST_TRACKS`) so that a policy is judged on tracks it never drove. ``track`` may also be a seed, a `Track`, or the path of an f1tenth_racetracks centreline
CSV (`Track.from_csv`).

The task drives any physics that gives the car's named readings and commands (``planar_state``,
``speed``, ``steer_angle``, ``place``, ``command``): the MuJoCo car (`pgmj.tasks.f1tenth`) and the
reference models (`pgmj.tasks.bicycle`) run this one class.
"""

import functools
import math

import numpy as np
from dm_env import specs

from pgmj.tasks import base as pgmj_base
from pgmj.tasks import f1tenth
from pgmj.tasks.track import RACE_HALF_WIDTH, Track, generated_centreline

CAR = f1tenth.CAR
RACE_TRACKS = {"alder": 101, "birch": 102, "cedar": 103, "dogwood": 104, "elm": 105, "fir": 106,
               "ginkgo": 107, "hazel": 108, "ivy": 109, "juniper": 110, "kapok": 111, "larch": 112, "maple": 113,
               "nutmeg": 114, "oak": 115, "pine": 116, "quince": 117, "rowan": 118}  # name -> generator seed
TRAIN_TRACKS = ("alder", "birch", "cedar", "dogwood", "elm", "fir")
TEST_TRACKS = ("ginkgo", "hazel", "ivy", "juniper")  # the race transfer's held-out tracks (and `pgmj race --track test`)
# the study's race policies are judged on these (issue 31: >= 10 held-out tracks): the test tracks and 8 more, none
# a train track (tests/test_race.py)
HELD_OUT_TRACKS = TEST_TRACKS + ("kapok", "larch", "maple", "nutmeg", "oak", "pine", "quince", "rowan")
DEFAULT_TRACK = "alder"
CURVATURE_LOOKAHEAD = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0)  # m ahead along the centreline
RACE_TIME_LIMIT = 60.0  # s: the shortest time limit; a longer track's (or more laps') is what it needs at...
RACE_TIME_LIMIT_SPEED = 2.0  # m/s: ...this mean speed (the lane's): a real map's two laps of 554 m get 554 s
LIDAR_MOUNT = (0.275, 0.0, 0.1)  # m in the chassis frame (rear-axle origin): the scanner sits over the front axle
LIDAR_FIELD = math.radians(270.0)  # a Hokuyo UST-10LX's field of view, centred ahead
LIDAR_RANGE = 10.0  # m: its range; a ray that hits nothing reads this
RACE_LAPS = 2  # the episode ends when this many laps are done
# (e_y m, e_ψ rad) of the held-out evaluation's starts: the corners and the middle of ±0.3 m × ±0.1 rad, so that
# they really differ (reset seeds 0-2 draw e_y within ±0.05 m of ±0.3 from numpy's RandomState)
EVALUATION_STARTS = ((0.0, 0.0), (0.3, -0.1), (-0.3, 0.1), (0.3, 0.1), (-0.3, -0.1))


TRAIN = "train"  # ``track="train"``: a train track drawn at each reset


def race_track(track) -> Track:
    """A benchmark name, a generator seed, a CSV path or a Track, as a Track."""
    if isinstance(track, Track):
        return track
    if isinstance(track, str) and track in RACE_TRACKS:
        return _generated_track(RACE_TRACKS[track])
    if isinstance(track, (int, np.integer)) and not isinstance(track, bool):
        return _generated_track(int(track))
    if isinstance(track, str) and track.endswith(".csv"):
        return Track.from_csv(track)
    raise ValueError(f"track must be one of {', '.join(RACE_TRACKS)}, {TRAIN!r}, a seed, a .csv path or a Track,"
                     f" got {track!r}")


@functools.lru_cache(maxsize=32)
def _generated_track(seed: int) -> Track:
    return Track(generated_centreline(seed), RACE_HALF_WIDTH)


def footprint_corners() -> dict:
    """The car's footprint, the body's box (`CAR.body_length` × `CAR.body_width`) centred between the axles: its
    corners (x forward, y left; m) in the rear-axle frame, by name. The race judges the track by these."""
    front, rear = CAR.wheelbase / 2 + CAR.body_length / 2, CAR.wheelbase / 2 - CAR.body_length / 2
    half = CAR.body_width / 2
    return {"front left": (front, half), "front right": (front, -half), "rear left": (rear, half),
            "rear right": (rear, -half)}


FOOTPRINT = footprint_corners()


def off_track_corner(track: Track, x, y, theta, hint=None):
    """The first corner of the footprint at rear-axle pose (x, y, θ) beyond an edge, as (corner name, "left" or
    "right", its arc length along the centreline m); None when all four are on the track."""
    cos_t, sin_t = math.cos(theta), math.sin(theta)
    for name, (cx, cy) in FOOTPRINT.items():
        point = (x + cx * cos_t - cy * sin_t, y + cx * sin_t + cy * cos_t)
        e_y, i, arc = track.lateral_offset(point, hint)
        right, left = track.widths[i]
        if e_y > left or e_y < -right:
            return name, "left" if e_y > left else "right", arc
    return None


def time_limit_for(track: Track, laps: int) -> float:
    """The time limit (s) `laps` laps of `track` need: `RACE_TIME_LIMIT`, or the laps at `RACE_TIME_LIMIT_SPEED`
    where that takes longer."""
    return max(RACE_TIME_LIMIT, laps * track.length / RACE_TIME_LIMIT_SPEED)


class Race(f1tenth.CarTask):
    """Lap a closed track: throttle and steering, rewarded by progress along the centreline.

    | Observation ``state`` | index | unit  | meaning                                                    |
    |-----------------------|-------|-------|------------------------------------------------------------|
    | e_y                   | 0     | m     | rear-axle offset from the centreline, left positive        |
    | ė_y                   | 1     | m/s   | its rate                                                   |
    | e_ψ                   | 2     | rad   | heading minus the centreline's heading, in (−π, π]         |
    | ė_ψ                   | 3     | rad/s | yaw rate minus curvature × speed along the centreline      |
    | s                     | 4     | m/s   | speed along the heading                                    |
    | φ                     | 5     | rad   | steering angle, from the actual wheels                     |
    | room left, right      | 6, 7  | m     | distance to the left and right edges                       |
    | κ(d)                  | 8–15  | 1/m   | centreline curvature `CURVATURE_LOOKAHEAD` (0–8 m) ahead   |

    | Observation ``lidar`` (``lidar=N`` > 0, the MuJoCo car only) | (N,) m: ranges to the track's walls from N MuJoCo rangefinders at `LIDAR_MOUNT`, evenly over `LIDAR_FIELD` from right to left, `LIDAR_RANGE` where nothing is hit; each ray starts at the sensor's own site (not the car's reference point: f1tenth_gym PR #144) |

    | Action | shape | bounds                                     | meaning                                   |
    |--------|-------|--------------------------------------------|-------------------------------------------|
    | (a, φ) | (2,)  | [−9.51, 9.51] m/s², [−0.4189, 0.4189] rad  | acceleration and steering target (left +), through the car's limits and 3.2 rad/s servo |

    | Reward      | metres of progress along the centreline this step (negative backwards)        |
    | Start       | at arc 0, e_y ~ U(±``start_range``) m and e_ψ ~ U(±``start_heading``) rad (both 0.05 by default), or ``start`` = (e_y, e_ψ) given, at ``start_speed`` (default 0) |
    | Termination | discount 0 when any corner of the car's footprint (`FOOTPRINT`) crosses an edge, and discount 0 too after ``laps`` laps: the race is over (``is_success`` tells the two apart) |
    | Truncation  | discount 1 at ``time_limit`` (`time_limit_for`: 60 s, or the laps at 2 m/s where longer); control at 50 Hz, as the lane |

    ``track="train"`` draws one of `TRAIN_TRACKS` at each reset from the task's random state (the car's paint
    is left out then, being one track's, and a frame draws the episode's edges instead; no ``lidar``, whose walls
    are one track's too).

    `step_info()` gives the laps completed, each lap's time (s, interpolated to the step), the progress, whether
    the car is off the track and where it left (``left_corner``, ``left_edge``, ``left_arc``; the task's
    `left_track` has the time too), and ``is_success`` (every lap finished), Gymnasium's key.
    """

    control_timestep = f1tenth.LANE_CONTROL_TIMESTEP

    def __init__(self, track=DEFAULT_TRACK, laps=RACE_LAPS, start_speed=0.0, start_range=0.05, lidar=0, random=None,
                 start_heading=None, start=None):
        self.draws_train_tracks = isinstance(track, str) and track == TRAIN
        self.track = race_track(TRAIN_TRACKS[0] if self.draws_train_tracks else track)
        if isinstance(lidar, bool) or not isinstance(lidar, (int, np.integer)) or lidar < 0:
            raise ValueError(f"lidar must be a non-negative integer (rays), got {lidar!r}")
        if lidar and self.draws_train_tracks:
            raise ValueError("lidar needs one track (its walls are built into the model), not track='train'")
        self.lidar = int(lidar)
        if isinstance(laps, bool) or not isinstance(laps, (int, np.integer)) or laps < 1:
            raise ValueError(f"laps must be a positive integer, got {laps!r}")
        if not (math.isfinite(start_speed) and 0 <= start_speed <= CAR.speed_cap):
            raise ValueError(f"start_speed must be in [0, {CAR.speed_cap}] m/s, got {start_speed!r}")
        self.laps, self.start_speed, self.start_range = int(laps), float(start_speed), float(start_range)
        self.start_heading = self.start_range if start_heading is None else float(start_heading)
        if not (math.isfinite(self.start_range) and math.isfinite(self.start_heading) and self.start_range >= 0
                and self.start_heading >= 0):
            raise ValueError(f"start_range and start_heading must be non-negative, got {start_range!r}, {start_heading!r}")
        self.start = None if start is None else tuple(float(v) for v in start)
        if self.start is not None and (len(self.start) != 2 or not all(map(math.isfinite, self.start))):
            raise ValueError(f"start must be (e_y m, e_ψ rad), two finite numbers, got {start!r}")
        self._action_spec = specs.BoundedArray((2,), np.float64, [-CAR.accel_max, -CAR.steer_max],
                                               [CAR.accel_max, CAR.steer_max], name="accel_steer")
        self._observation_spec = {"state": specs.Array((8 + len(CURVATURE_LOOKAHEAD),), np.float64, name="state")}
        if self.lidar:
            self._observation_spec["lidar"] = specs.Array((self.lidar,), np.float64, name="lidar")
        super().__init__(random=random)

    @property
    def time_limit(self) -> float:
        """The time limit these laps need (s): `time_limit_for` on the longest track this task may drive."""
        tracks = [race_track(name) for name in TRAIN_TRACKS] if self.draws_train_tracks else [self.track]
        return max(time_limit_for(track, self.laps) for track in tracks)

    def initialize_episode(self, physics):
        if self.draws_train_tracks:
            self.track = race_track(TRAIN_TRACKS[int(self.random.randint(len(TRAIN_TRACKS)))])
        x, y, heading, kappa = self.track.pose_at(0.0)
        bounds = np.array((self.start_range, self.start_heading))
        e_y, e_psi = self.random.uniform(-bounds, bounds) if self.start is None else self.start
        steer = float(np.clip(math.atan(CAR.wheelbase * kappa), -CAR.steer_max, CAR.steer_max))
        physics.place(x - e_y * math.sin(heading), y + e_y * math.cos(heading), heading + e_psi,
                      self.start_speed, steer)
        self._reset_references(self.start_speed, steer)
        self._nearest, self._time, self._progress, self._lap_times = None, 0.0, 0.0, []
        self._arc = self._seen = None
        self._left_track = None
        super().initialize_episode(physics)

    def before_step(self, action, physics):
        accel, steer = self.checked_action(action)
        self._apply(physics, accel, steer)

    def _update(self, physics):
        """The Frenet state, the progress since the last physics time seen and the laps it completes; done once
        a step, by whichever of get_reward, get_observation and get_termination the environment calls first."""
        now = physics.time()
        if now == self._seen:
            return
        self._seen, dt, self._time = now, now - self._time, now
        x, y, theta, vx, vy, yaw_rate = physics.planar_state()
        self._nearest = self.track.nearest((x, y), self._nearest)
        errors, arc, _ = self.track.frenet((x, y), (vx, vy), yaw_rate, theta, nearest=self._nearest)
        step = 0.0 if self._arc is None else math.remainder(arc - self._arc, self.track.length)
        before = self._progress
        self._arc, self._progress, self._step_progress = arc, before + step, step
        lap = len(self._lap_times) + 1
        if step > 0 and self._progress >= lap * self.track.length:  # a lap line crossed this step
            fraction = (lap * self.track.length - before) / step
            self._lap_times.append(now - dt * (1 - fraction))
        right, left = self.track.widths[self._nearest]
        e_y = float(errors[0])
        corner = off_track_corner(self.track, x, y, theta, self._nearest)
        self._off_track = corner is not None
        if corner is not None and self._left_track is None:
            self._left_track = {"corner": corner[0], "edge": corner[1], "arc": corner[2], "time": now}
        kappa = self.track.curvature_ahead(arc, CURVATURE_LOOKAHEAD)
        self._state = np.concatenate((errors, (physics.speed(), physics.steer_angle(), left - e_y, right + e_y),
                                      kappa))

    def get_observation(self, physics):
        self._update(physics)
        if self.lidar:
            return {"state": self._state.copy(), "lidar": physics.lidar_ranges()}
        return {"state": self._state.copy()}

    def get_reward(self, physics):
        self._update(physics)
        return self._step_progress

    def get_termination(self, physics):
        self._update(physics)
        if self._off_track or len(self._lap_times) >= self.laps:
            return 0.0  # off the track, or the race finished: either way nothing follows
        return None

    def step_info(self) -> dict:
        """Laps completed, each lap's time (s, from the start for the first), progress (m), time (s), whether the
        car is off the track, `is_success`, and where it left it (its corner, edge and arc m; "", "" and −1 while on it)."""
        times = np.diff([0.0] + self._lap_times).tolist()
        left = self._left_track
        return {"laps": len(self._lap_times), "lap_times": times, "progress": self._progress, "time": self._time,
                "off_track": bool(self._off_track), "is_success": len(self._lap_times) >= self.laps and not self._off_track,
                # where the car left (flat, so that Gymnasium's vector envs can stack them): "", "" and -1 while on it
                # (not nan: nan equals nothing, so two identical infos would compare unequal)
                "left_corner": left["corner"] if left else "", "left_edge": left["edge"] if left else "",
                "left_arc": left["arc"] if left else -1.0}

    @property
    def left_track(self) -> dict | None:
        """Where the car left the track this episode: its corner, the edge, the arc (m) and the time (s); None."""
        return self._left_track

    def scene_decoration(self):
        """``decorate(scene)`` drawing this episode's track's racing line into a frame (its edges too on train
        tracks, which the model has no paint of): `pgmj.tasks.paint.track_decoration`; render-only."""
        from pgmj.tasks.paint import track_decoration

        return track_decoration(self.track, painted=not self.draws_train_tracks)


def lidar_xml(xml: str, track: Track, rays: int) -> str:
    """The car's MJCF with the track's walls and `rays` rangefinders at `LIDAR_MOUNT`, right to left."""
    from pgmj.tasks.paint import wall_meshes

    assets, geoms = wall_meshes(track)
    angles = np.linspace(-LIDAR_FIELD / 2, LIDAR_FIELD / 2, rays) if rays > 1 else np.zeros(1)
    x, y, z = LIDAR_MOUNT
    sites = "\n".join(f'      <site name="lidar_{k}" pos="{x} {y} {z}" zaxis="{math.cos(a):.6f} {math.sin(a):.6f} 0"'
                      f' size="0.005" group="4"/>' for k, a in enumerate(angles))
    sensors = "\n".join(f'    <rangefinder name="lidar_{k}" site="lidar_{k}" cutoff="{LIDAR_RANGE}"/>'
                        for k in range(rays))
    xml = xml.replace("  </asset>", assets + "\n  </asset>", 1)
    xml = xml.replace('    <body name="chassis"', geoms + '\n    <body name="chassis"', 1)
    xml = xml.replace('      <site name="rear_axle"', sites + '\n      <site name="rear_axle"', 1)
    return xml.replace("</mujoco>", f"  <sensor>\n{sensors}\n  </sensor>\n</mujoco>", 1)


class LidarPhysics(f1tenth.Physics):
    """The car with its rangefinders: `lidar_ranges` reads them."""

    def _reload_from_data(self, data):
        super()._reload_from_data(data)
        model = self.model.ptr  # the rays' readings, by name: the car has sensors of its own (the tyre's loads)
        rays = [i for i in range(model.nsensor) if model.sensor(i).name.startswith("lidar_")]
        self._lidar = [int(model.sensor_adr[i]) for i in rays]

    def lidar_ranges(self) -> np.ndarray:
        """Each ray's range (m), `LIDAR_RANGE` where it hit nothing (MuJoCo reads −1 there)."""
        ranges = np.array(self.data.sensordata[self._lidar], dtype=np.float64)
        return np.where(ranges < 0, LIDAR_RANGE, ranges)


@f1tenth.SUITE.add("race")
def race(time_limit=None, random=None, environment_kwargs=None, tyre=f1tenth.DEFAULT_TYRE, **task_kwargs):
    """Lap a generated track (``track``: a name of `RACE_TRACKS`, ``"train"``, a seed or a CSV path) by (a, φ);
    ``lidar=N`` adds N rangefinder rays and the walls they see. `time_limit` (s): None, what the laps need
    (`Race.time_limit`)."""
    from pgmj.reference import vehicle

    vehicle.model_filename(tyre)
    task = Race(random=random, **task_kwargs)
    if task.lidar:
        physics = LidarPhysics.from_xml_string(lidar_xml(f1tenth.car_xml(task.track, tyre), task.track, task.lidar))
    else:
        # train tracks: the follow camera and floor of the first, no paint (`Race.scene_decoration` draws each one)
        physics = f1tenth.car_physics(task.track, tyre, paint=not task.draws_train_tracks)
    return pgmj_base.Environment(physics, task, time_limit=task.time_limit if time_limit is None else time_limit,
                                 control_timestep=task.control_timestep, **(environment_kwargs or {}))
