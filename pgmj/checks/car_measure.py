"""The runs behind `pgmj validate car`: the MJCF car driven open loop, beside the bicycle models.

Every function takes ``tyre`` ("slip" or "rigid", `pgmj.reference.vehicle.TYRES`) and ``xml`` (an MJCF
text to drive instead of the committed model: a deliberately broken copy, for the tests).
The car's controller always commands the table's car (`pgmj.tasks.f1tenth.CAR`).
"""

import dataclasses
import math
import warnings

import mujoco
import numpy as np

from pgmj.reference import bicycle, vehicle
from pgmj.tasks import base as pgmj_base
from pgmj.tasks import f1tenth
from pgmj.tasks.models import model_path

CAR = f1tenth.CAR
G = bicycle.G
DT = f1tenth.DRIVE_CONTROL_TIMESTEP
SMOOTHING = 0.2   # s: manoeuvre peaks and path radii are averaged over this window
PLATEAU = 1.0     # s: the skid pad's plateau is the highest a_y held over this window
TILT_LIMIT = 15.0  # °: on flat ground the chassis never tilts further (issue 21; it cannot roll: REFERENCE.md)


# --- running the car ------------------------------------------------------

def compiled(tyre="slip", xml=None):
    """The compiled committed model of `tyre`, or of the MJCF text `xml`."""
    return (mujoco.MjModel.from_xml_string(xml) if xml is not None
            else mujoco.MjModel.from_xml_path(str(model_path(vehicle.model_filename(tyre)))))


def model_friction(tyre="slip", xml=None) -> float:
    """μ of the tyres' contacts in the committed model of `tyre`, or in the MJCF text `xml`."""
    return float(compiled(tyre, xml).geom("tyre_rear_left").friction[0])


def drive_env(tyre, xml, time_limit, **task_kwargs):
    """The ``drive`` task on the committed model of `tyre`, or on the MJCF text `xml`."""
    if xml is None:
        return f1tenth.drive(time_limit=time_limit, tyre=tyre, **task_kwargs)
    physics = f1tenth.Physics.from_xml_string(xml)
    task = f1tenth.Drive(**task_kwargs)
    return pgmj_base.Environment(physics, task, time_limit=time_limit, control_timestep=task.control_timestep)


def tyre_geoms(physics) -> set:
    """The ids of the four tyres' collision geoms."""
    return {physics.model.name2id(f"tyre_{w}", "geom") for w in CAR.wheel_positions()}


def wheels_touching(physics, tyres) -> int:
    """How many of the contacts of the geoms `tyres` push with a normal force > 0 now."""
    force, down = np.zeros(6), 0
    for i in range(physics.data.ncon):
        contact = physics.data.contact[i]
        if contact.geom1 in tyres or contact.geom2 in tyres:
            mujoco.mj_contactForce(physics.model.ptr, physics.data.ptr, i, force)
            down += force[0] > 1e-9
    return down


def rear_sideslip(physics) -> float:
    """β_r: the angle from the chassis heading to the rear-axle centre's velocity (rad, left +), the heading
    taken at mid-step, θ − θ̇·dt/2. MuJoCo's semi-implicit step moves the car by dt·v_{k+1}, so v_{k+1} is the
    chord of the step and its direction that of the path at mid-step; against the end-of-step heading a car
    rolling without slip shows β_r = −θ̇·dt/2 (−0.088° at 2 m/s and φ = 0.2 with dt = 2.5 ms), and the
    constraint, set up at the step's start, adds as much again. (What REFERENCE.md called the rigid car's
    creep, 0.069° at 2 m/s and φ = 0.1 with dt = 2 ms, is this θ̇·dt.)"""
    theta = physics.heading() - 0.5 * physics.model.opt.timestep * physics.yaw_rate()
    vx, vy = physics.rear_axle_velocity()
    return math.atan2(-vx * math.sin(theta) + vy * math.cos(theta), vx * math.cos(theta) + vy * math.sin(theta))


def drive_rollout(accel, steer, initial_speed=0.0, initial_steer=0.0, control_timestep=DT, tyre="slip", xml=None):
    """Drives the MJCF car through input series (a_k, φ_k), one per control step.
    Returns arrays over the T + 1 instants: pose (x, y, θ), speed, steer (actual φ),
    yaw_rate, rear_sideslip, com (the car's centre of mass), wheels, friction_use, upright, wheels_down (tyres
    with a normal force > 0), time.
    A physics blow-up raises `pgmj.tasks.base.PhysicsBlowupWarning`."""
    accel, steer = np.asarray(accel, float), np.asarray(steer, float)
    steps = len(accel)
    env = drive_env(tyre, xml, (steps + 0.5) * control_timestep, initial_speed=initial_speed,
               initial_steer=initial_steer, control_timestep=control_timestep)
    physics = env.physics
    chassis = physics.model.name2id("chassis", "body")
    out = {k: [] for k in ("pose", "speed", "steer", "yaw_rate", "rear_sideslip", "com", "wheels",
                           "friction_use", "upright", "wheels_down")}
    force = np.zeros(6)
    tyres = tyre_geoms(physics)

    def record():
        out["pose"].append(physics.rear_axle_pose())
        out["speed"].append(physics.speed())
        out["steer"].append(physics.steer_angle())
        out["yaw_rate"].append(physics.yaw_rate())
        out["rear_sideslip"].append(rear_sideslip(physics))
        out["com"].append(physics.data.subtree_com[chassis].copy())
        out["wheels"].append(physics.wheel_angles())
        out["upright"].append(physics.data.xmat[chassis][8])  # cosine of the chassis tilt
        # the largest tangential / (μ · normal) force over the tyre contacts: ≤ 1 inside the cone
        use, down = 0.0, 0
        for i in range(physics.data.ncon):
            mujoco.mj_contactForce(physics.model.ptr, physics.data.ptr, i, force)
            if force[0] > 1e-9:
                use = max(use, math.hypot(force[1], force[2]) / (physics.data.contact[i].friction[0] * force[0]))
                contact = physics.data.contact[i]
                down += int(contact.geom1 in tyres or contact.geom2 in tyres)
        out["friction_use"].append(use)
        out["wheels_down"].append(down)

    env.reset()
    record()
    with warnings.catch_warnings():
        warnings.simplefilter("error", pgmj_base.PhysicsBlowupWarning)
        for k in range(steps):
            env.step((accel[k], steer[k]))
            record()
    result = {k: np.array(v) for k, v in out.items()}
    result["time"] = np.arange(steps + 1) * control_timestep
    return result


def _smooth(values, window):
    """Centred moving average over `window` samples; the ends average over what there is."""
    n = max(1, int(round(window)))
    if n == 1:
        return values
    kernel = np.ones(n)
    return np.convolve(values, kernel, mode="same") / np.convolve(np.ones(len(values)), kernel, mode="same")


def centre_of_mass_xy(physics) -> np.ndarray:
    """The car's centre of mass in the plane (m): MuJoCo's chassis subtree CoM, as the checks read it, or on a
    reference model's Physics (`pgmj.tasks.bicycle`, which has no MuJoCo data) the rear axle plus l_r along the
    heading."""
    data = getattr(physics, "data", None)
    if data is not None:
        return data.subtree_com[physics.model.name2id("chassis", "body")][:2].copy()
    x, y, theta = physics.rear_axle_pose()
    return np.array((x + CAR.lr * math.cos(theta), y + CAR.lr * math.sin(theta)))


def lateral_acceleration(positions, dt, window=SMOOTHING):
    """Lateral acceleration (v × a)_z / |v| of a planar path sampled every dt, averaged over window."""
    v = np.gradient(positions[:, :2], dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    speed = np.maximum(np.hypot(v[:, 0], v[:, 1]), 1e-9)
    return _smooth((v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0]) / speed, window / dt)


def path_radius(positions, dt, window=SMOOTHING):
    """Radius of curvature |v|³/|v × a| of a planar path, averaged over window."""
    v = np.gradient(positions[:, :2], dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    cross = np.abs(_smooth(v[:, 0] * a[:, 1] - v[:, 1] * a[:, 0], window / dt))
    return _smooth(np.hypot(v[:, 0], v[:, 1]), window / dt) ** 3 / np.maximum(cross, 1e-12)


def fit_circle(points):
    """(centre, radius) of the least-squares circle through points (N, 2) (Kåsa's fit)."""
    A = np.c_[2 * points, np.ones(len(points))]
    b = (points ** 2).sum(axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    return np.array((cx, cy)), float(math.sqrt(c + cx * cx + cy * cy))


# --- steady circles -------------------------------------------------------

@dataclasses.dataclass
class Circle:
    speed: float
    steer: float
    lateral_accel: float      # s² tan φ / L, the kinematic bicycle's
    radius: float             # fitted to the rear-axle path
    radius_bicycle: float     # L / tan φ
    yaw_rate: float
    yaw_rate_bicycle: float   # s tan φ / L
    yaw_rate_single_track: float       # the ST linear steady state, `bicycle.steady_state_yaw_rate`
    rear_sideslip: float               # β_r of the car (rad)
    rear_sideslip_single_track: float  # −sign(r)·`bicycle.steady_state_rear_sideslip`(s·r_ST)

    @property
    def radius_error(self):
        return self.radius / self.radius_bicycle - 1

    @property
    def yaw_rate_error(self):
        return self.yaw_rate / self.yaw_rate_bicycle - 1

    @property
    def single_track_lateral_accel(self):
        return self.speed * self.yaw_rate_single_track

    @property
    def yaw_rate_error_single_track(self):
        return self.yaw_rate / self.yaw_rate_single_track - 1

    @property
    def sideslip_allowance_used(self):
        """|β_r − β_r,ST| / max(10 % of |β_r,ST|, 0.1°): ≤ 1 meets the issue's goal."""
        allowance = max(0.1 * abs(self.rear_sideslip_single_track), math.radians(0.1))
        return abs(self.rear_sideslip - self.rear_sideslip_single_track) / allowance


def steady_circle(speed, steer, arc=1.5, settle=0.5, tyre="slip", xml=None):
    """Drives a steady circle from the rolling (kinematic) state and fits the path after `settle` s
    over an arc of `arc` rad of the bicycle's circle."""
    L = CAR.wheelbase
    rho, omega = L / math.tan(steer), speed * math.tan(steer) / L
    steps = int(round((settle + arc / abs(omega)) / DT))
    run = drive_rollout(np.zeros(steps), np.full(steps, steer), initial_speed=speed, initial_steer=steer,
                        tyre=tyre, xml=xml)
    keep = run["time"] >= settle
    _, radius = fit_circle(run["pose"][keep, :2])
    r_st = float(bicycle.steady_state_yaw_rate(speed, steer))
    beta_st = -math.copysign(float(bicycle.steady_state_rear_sideslip(speed * r_st)), r_st)
    return Circle(speed, steer, speed ** 2 / rho, radius, rho, float(np.mean(run["yaw_rate"][keep])), omega,
                  r_st, float(np.mean(run["rear_sideslip"][keep])), beta_st)


def circle_grid(speeds, steers, tyre="slip", xml=None, max_single_track_ay=math.inf):
    """Steady circles over speeds × steers, those whose ST steady-state a_y ≤ max_single_track_ay."""
    return [steady_circle(s, phi, tyre=tyre, xml=xml) for s in speeds for phi in steers
            if abs(s * bicycle.steady_state_yaw_rate(s, phi)) <= max_single_track_ay]


def understeer_sweep(speed=3.0, steers=tuple(np.linspace(0.02, 0.14, 7)), tyre="slip", xml=None):
    """A constant-speed steer sweep of steady circles. Returns (K, circles): K the slope of
    tan φ − L·r/s against a_y/g = s·r/g (rad per g), the measured understeer gradient."""
    circles = [steady_circle(speed, phi, tyre=tyre, xml=xml) for phi in steers]
    ay_g = np.array([c.speed * c.yaw_rate / G for c in circles])
    excess = np.array([math.tan(c.steer) - CAR.wheelbase * c.yaw_rate / c.speed for c in circles])
    slope, _ = np.polyfit(ay_g, excess, 1)
    return float(slope), circles


# --- skid pad ---------------------------------------------------------------

def tilt_degrees(upright):
    """The chassis tilt (°) from the cosine `drive_rollout` records as ``upright``."""
    return np.degrees(np.arccos(np.clip(upright, -1.0, 1.0)))


def plateau_index(held, dt) -> int:
    """The sample of the highest PLATEAU-window lateral acceleration `held` (sampled every dt) among the
    windows wholly inside the run: the skid pad's breakaway."""
    half = int(round(PLATEAU / dt / 2))
    return half + int(np.argmax(held[half:len(held) - half]))


def skid_pad(speed_from=0.5, speed_to=5.0, accel=0.25, tyre="slip", xml=None, dt=None):
    """Full lock, speed rising at `accel`, the controller at every physics step (dt, default the model's) so
    that every step's contacts are seen. Returns the run, the CoM lateral acceleration over
    SMOOTHING and over PLATEAU, the plateau (the highest PLATEAU-window a_y: breakaway) with its
    time, the sliding range after it, how far the path then leaves the full-lock circle, and the rear-axle path radius of the car and of the
    kinematic bicycle. (No ST column: full lock is outside its small-angle form.)"""
    dt = float(compiled(tyre, xml).opt.timestep) if dt is None else dt
    steps = int(round((speed_to - speed_from) / accel / dt))
    a, phi = np.full(steps, accel), np.full(steps, CAR.steer_max)
    run = drive_rollout(a, phi, initial_speed=speed_from, initial_steer=CAR.steer_max, control_timestep=dt,
                        tyre=tyre, xml=xml)
    kin = bicycle.simulate_kinematic(np.array((0.0, 0.0, 0.0, speed_from)), a, phi, dt)
    held = lateral_acceleration(run["com"], dt, PLATEAU)
    half = int(round(PLATEAU / dt / 2))
    i = plateau_index(held, dt)
    after = held[i + 2 * half: len(held) - half]
    radius = path_radius(run["pose"], dt)
    before = slice(1, i - half)  # below the limit: up to the start of the plateau's window (not the first step)
    return {"time": run["time"], "speed_ref": speed_from + accel * run["time"], "speed": run["speed"],
            "lateral_accel": lateral_acceleration(run["com"], dt), "lateral_accel_held": held,
            "wheels_down_before": float(np.mean(run["wheels_down"][before] == 4)),
            "max_tilt": float(tilt_degrees(run["upright"]).max()),
            "plateau": float(held[i]), "plateau_time": float(run["time"][i]),
            "sliding_range": (float(after.min()), float(after.max())) if len(after) else (math.nan, math.nan),
            "radius": radius, "radius_kinematic": path_radius(kin, dt),
            "final_radius_ratio": float(np.median(radius[-half:]) / (CAR.wheelbase / math.tan(CAR.steer_max))),
            # the slide: the median |R/ρ − 1| of the path radius R from 0.5 s after breakaway on, ρ = L/tan φ
            "slide_departure": float(np.median(np.abs(
                radius[run["time"] > run["time"][i] + 0.5] / (CAR.wheelbase / math.tan(CAR.steer_max)) - 1))),
            "run": run}


# --- open-loop manoeuvres ---------------------------------------------------

MANOEUVRES = ("step_steer", "sine_steer", "slalom", "accelerate_brake")


def manoeuvre_inputs(name, level, amplitude=None, dt=DT):
    """(initial speed, accel series, steer series) of a manoeuvre at severity `level`
    (a speed in m/s, or for accelerate_brake an acceleration in m/s²); `amplitude` overrides
    the steer amplitude (step 0.3, sine 0.25, slalom 0.2 rad)."""
    def t(duration):
        return np.arange(int(round(duration / dt))) * dt
    if name == "step_steer":
        time = t(3.5)
        return level, np.zeros_like(time), np.where(time >= 0.3, 0.3 if amplitude is None else amplitude, 0.0)
    if name == "sine_steer":
        time = t(4.0)
        return level, np.zeros_like(time), (0.25 if amplitude is None else amplitude) * np.sin(math.pi * time)
    if name == "slalom":
        time = t(4.8)
        a = 0.2 if amplitude is None else amplitude
        return level, np.zeros_like(time), np.where((time // 0.6) % 2 == 0, a, -a)
    if name == "accelerate_brake":
        time = t(3.5)
        accel = np.where(time < 1.5, level, np.where(time < 2.0, 0.0, -level))
        return 0.5, accel, np.full_like(time, 0.15)
    raise ValueError(f"unknown manoeuvre {name!r}; valid: {', '.join(MANOEUVRES)}")


@dataclasses.dataclass
class ManoeuvreError:
    name: str
    level: float
    distance: float             # m travelled by the car's rear axle
    peak_lateral_accel: float   # m/s², the car's CoM, sustained over SMOOTHING
    max_steer: float            # rad, the largest |φ| commanded
    kinematic_cm_per_m: float   # RMS position error / distance, in cm per m
    kinematic_heading_deg: float
    single_track_cm_per_m: float
    single_track_heading_deg: float
    rolled_over: bool = False   # the chassis tilted past 45° (a slide that tripped the car)
    yaw_rise_time: float = math.nan               # s, 10–90 % of the final yaw rate (step steer only)
    yaw_rise_time_single_track: float = math.nan

    def single_track_valid(self, max_ay, max_steer):
        """ST is a reference only below the friction limit and where its small-angle form holds."""
        return self.peak_lateral_accel <= max_ay and self.max_steer <= max_steer


def path_errors(pose, ref, distance):
    """(RMS distance between the rear-axle paths per metre travelled, in cm/m; the largest heading error, °)."""
    d = np.hypot(*(pose[:, :2] - ref[:, :2]).T)
    heading = np.abs(np.angle(np.exp(1j * (pose[:, 2] - ref[:, 2]))))
    return 100 * math.sqrt(np.mean(d ** 2)) / max(distance, 1e-9), math.degrees(heading.max())


def rise_time(time, yaw_rate, start, final_window=0.3):
    """10–90 % rise time (s) of a step response after `start`, its final value the mean of
    the last `final_window` s; the crossings interpolated between samples."""
    final = float(np.mean(yaw_rate[time >= time[-1] - final_window]))
    y, t = yaw_rate[time >= start] / final, time[time >= start]

    def crossing(level):
        k = int(np.argmax(y >= level))
        return t[k - 1] + (level - y[k - 1]) * (t[k] - t[k - 1]) / (y[k] - y[k - 1]) if k else t[0]
    return float(crossing(0.9) - crossing(0.1))


def manoeuvre(name, level, amplitude=None, dt=DT, tyre="slip", xml=None):
    speed, accel, steer = manoeuvre_inputs(name, level, amplitude, dt)
    run = drive_rollout(accel, steer, initial_speed=speed, initial_steer=steer[0], control_timestep=dt,
                        tyre=tyre, xml=xml)
    start = np.array((0.0, 0.0, 0.0, speed))
    kin = bicycle.simulate_kinematic(start, accel, steer, dt)
    st = bicycle.simulate_single_track(bicycle.single_track_from_rear_axle(start, steer[0]), accel, steer, dt)
    st_pose = bicycle.rear_axle_from_single_track(st)
    distance = float(np.sum(np.hypot(*np.diff(run["pose"][:, :2], axis=0).T)))
    peak = float(np.max(np.abs(lateral_acceleration(run["com"], dt))))
    rises = (math.nan, math.nan)
    if name == "step_steer":
        rises = (rise_time(run["time"], run["yaw_rate"], 0.3), rise_time(run["time"], st[:, 5], 0.3))
    return ManoeuvreError(name, level, distance, peak, float(np.abs(steer).max()),
                          *path_errors(run["pose"], kin, distance), *path_errors(run["pose"], st_pose, distance),
                          rolled_over=bool(run["upright"].min() < math.cos(math.pi / 4)),
                          yaw_rise_time=rises[0], yaw_rise_time_single_track=rises[1])


def manoeuvre_table(names=MANOEUVRES, levels=(0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0),
                    accel_levels=(0.5, 1.0, 2.0, 4.0, 8.0), tyre="slip", xml=None):
    return [manoeuvre(n, lv, tyre=tyre, xml=xml)
            for n in names for lv in (accel_levels if n == "accelerate_brake" else levels)]


# (name, speed m/s, steer amplitude rad): issue 13's transients against ST, at 1 ms control steps
TRANSIENTS = (("step_steer", 2.0, 0.1), ("step_steer", 3.0, 0.1), ("step_steer", 2.0, 0.2),
              ("sine_steer", 2.0, 0.15), ("sine_steer", 3.0, 0.1))


def transients(cases=TRANSIENTS, tyre="slip", xml=None):
    dt = float(compiled(tyre, xml).opt.timestep)  # control at every physics step
    return [manoeuvre(name, speed, amplitude, dt=dt, tyre=tyre, xml=xml) for name, speed, amplitude in cases]


# --- steering servo ---------------------------------------------------------

@dataclasses.dataclass
class ServoStep:
    steer_from: float
    steer_to: float
    rate_limit_time: float   # |Δφ| / 3.2 rad/s
    settle_time: float       # last time |φ − target| ≥ 1°, and each wheel off its Ackermann angle by ≥ 1°

    @property
    def excess(self):
        return self.settle_time - self.rate_limit_time


def servo_step(steer_from, steer_to, speed=2.0, duration=0.5, tolerance=math.radians(1.0), tyre="slip", xml=None):
    dt = float(compiled(tyre, xml).opt.timestep)
    steps = int(round(duration / dt))
    run = drive_rollout(np.zeros(steps), np.full(steps, steer_to), initial_speed=speed,
                        initial_steer=steer_from, control_timestep=dt, tyre=tyre, xml=xml)
    left, right = f1tenth.vehicle.ackermann_angles(steer_to, CAR)
    off = ((np.abs(run["steer"] - steer_to) >= tolerance) | (np.abs(run["wheels"][:, 0] - left) >= tolerance)
           | (np.abs(run["wheels"][:, 1] - right) >= tolerance))
    last_off = run["time"][np.nonzero(off)[0][-1] + 1] if off.any() else 0.0
    if off[-1]:
        last_off = math.inf
    return ServoStep(steer_from, steer_to, abs(steer_to - steer_from) / CAR.steer_rate_max, float(last_off))


SERVO_STEPS = ((0.0, 0.05), (0.0, 0.2), (0.0, CAR.steer_max), (-CAR.steer_max, CAR.steer_max),
               (CAR.steer_max, 0.0))


def print_table(header, rows) -> None:
    """Prints `rows` under `header` as a Markdown table, each column right-aligned to its widest cell."""
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(header)]
    line = lambda cells: "| " + " | ".join(str(c).rjust(w) for c, w in zip(cells, widths)) + " |"  # noqa: E731
    print(line(header))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print(line(r))
