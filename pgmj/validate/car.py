"""The MJCF F1TENTH car against the kinematic bicycle and the dynamic single-track model.

    pgmj validate car [--out reports/car] [--quick] [--fuzz-steps 100000] [--seed 0]

Prints the tables and writes PNGs:

- steady circles over a grid of (s, φ): fitted rear-axle radius vs L/tan φ and
  yaw rate vs s·tan φ/L (issue goal: ≤ 0.2 % wherever a_y ≤ 2 m/s²);
- a skid pad (full lock, rising speed): the sustained lateral acceleration
  against μ·g, and the path radius against both references;
- open-loop manoeuvres (step steer, sine steer, accelerate-brake, slalom) at
  rising severity: the rear-axle path error of each reference against the
  peak lateral acceleration (goal in the kinematic regime: ≤ 0.5 cm RMS per
  metre travelled and ≤ 0.5° heading);
- the steering servo's settling time beyond the rate limit's (goal ≤ 50 ms);
- a fuzz of random actions, reverse at full lock included (goal: no non-finite state).

Every figure comes from a run here; the same functions back tests/test_car_*.py.
"""

import dataclasses
import math
import pathlib
import warnings

import mujoco
import numpy as np

from pgmj import bicycle
from pgmj.tasks import base as pgmj_base
from pgmj.tasks import f1tenth

CAR = f1tenth.CAR
G = bicycle.G
DT = f1tenth.DRIVE_CONTROL_TIMESTEP
KINEMATIC_REGIME_AY = 2.0                      # m/s²: the "kinematic regime"
CONSISTENCY_LIMIT_AY = 0.5 * CAR.mu * G        # Polack et al.: ≈ 5.1 m/s²
SMOOTHING = 0.2                                # s: "sustained" means averaged over this window

GRID_SPEEDS = (0.5, 1.0, 2.0, 3.0, 4.0, 6.0)
GRID_STEERS = (0.02, 0.05, 0.1, 0.2, 0.3, CAR.steer_max)
MANOEUVRE_LEVELS = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0)


# --- running the car ------------------------------------------------------

def drive_rollout(accel, steer, initial_speed=0.0, initial_steer=0.0, control_timestep=DT):
    """Drives the MJCF car through input series (a_k, φ_k), one per control step.
    Returns arrays over the T + 1 instants: pose (x, y, θ), speed, steer (actual φ),
    yaw_rate, com (the car's centre of mass), time."""
    accel, steer = np.asarray(accel, float), np.asarray(steer, float)
    steps = len(accel)
    env = f1tenth.drive(time_limit=(steps + 0.5) * control_timestep, initial_speed=initial_speed,
                        initial_steer=initial_steer, control_timestep=control_timestep)
    physics = env.physics
    chassis = physics.model.name2id("chassis", "body")
    out = {k: [] for k in ("pose", "speed", "steer", "yaw_rate", "com", "wheels", "friction_use", "upright")}
    force = np.zeros(6)

    def record():
        out["pose"].append(physics.rear_axle_pose())
        out["speed"].append(physics.speed())
        out["steer"].append(physics.steer_angle())
        out["yaw_rate"].append(physics.yaw_rate())
        out["com"].append(physics.data.subtree_com[chassis].copy())
        out["wheels"].append(physics.wheel_angles())
        out["upright"].append(physics.data.xmat[chassis][8])  # cosine of the chassis tilt
        # the largest tangential / (μ · normal) force over the tyre contacts: ≤ 1 inside the cone
        use = 0.0
        for i in range(physics.data.ncon):
            mujoco.mj_contactForce(physics.model.ptr, physics.data.ptr, i, force)
            if force[0] > 1e-9:
                use = max(use, math.hypot(force[1], force[2]) / (physics.data.contact[i].friction[0] * force[0]))
        out["friction_use"].append(use)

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
    lateral_accel: float      # s² tan φ / L, the bicycle's
    radius: float             # fitted to the rear-axle path
    radius_bicycle: float     # L / tan φ
    yaw_rate: float
    yaw_rate_bicycle: float   # s tan φ / L

    @property
    def radius_error(self):
        return self.radius / self.radius_bicycle - 1

    @property
    def yaw_rate_error(self):
        return self.yaw_rate / self.yaw_rate_bicycle - 1


def steady_circle(speed, steer, arc=1.5, settle=0.5):
    """Drives a steady circle from the rolling steady state and fits the path after `settle` s
    over an arc of `arc` rad of the bicycle's circle."""
    L = CAR.wheelbase
    rho, omega = L / math.tan(steer), speed * math.tan(steer) / L
    steps = int(round((settle + arc / abs(omega)) / DT))
    run = drive_rollout(np.zeros(steps), np.full(steps, steer), initial_speed=speed, initial_steer=steer)
    keep = run["time"] >= settle
    _, radius = fit_circle(run["pose"][keep, :2])
    return Circle(speed, steer, speed ** 2 / rho, radius, rho, float(np.mean(run["yaw_rate"][keep])), omega)


def circle_grid(speeds=GRID_SPEEDS, steers=GRID_STEERS):
    return [steady_circle(s, phi) for s in speeds for phi in steers]


# --- skid pad ---------------------------------------------------------------

def skid_pad(speed_from=0.5, speed_to=5.0, accel=0.25):
    """Full lock, speed rising at `accel`. Returns the car's run, its CoM lateral
    acceleration, the rear-axle path radius of the car and of both references."""
    steps = int(round((speed_to - speed_from) / accel / DT))
    a, phi = np.full(steps, accel), np.full(steps, CAR.steer_max)
    run = drive_rollout(a, phi, initial_speed=speed_from, initial_steer=CAR.steer_max)
    start = np.array((0.0, 0.0, 0.0, speed_from))
    kin = bicycle.simulate_kinematic(start, a, phi, DT)
    st = bicycle.simulate_single_track(bicycle.single_track_from_rear_axle(start, CAR.steer_max), a, phi, DT)
    st_pose = bicycle.rear_axle_from_single_track(st)
    return {"time": run["time"], "speed_ref": speed_from + accel * run["time"], "speed": run["speed"],
            "lateral_accel": lateral_acceleration(run["com"], DT),
            "radius": path_radius(run["pose"], DT), "radius_kinematic": path_radius(kin, DT),
            "radius_single_track": path_radius(st_pose, DT), "run": run}


# --- open-loop manoeuvres ---------------------------------------------------

def manoeuvre_inputs(name, level):
    """(initial speed, accel series, steer series) of a manoeuvre at severity `level`
    (a speed in m/s, or for accelerate_brake an acceleration in m/s²)."""
    def t(duration):
        return np.arange(int(round(duration / DT))) * DT
    if name == "step_steer":
        time = t(3.5)
        return level, np.zeros_like(time), np.where(time >= 0.3, 0.3, 0.0)
    if name == "sine_steer":
        time = t(4.0)
        return level, np.zeros_like(time), 0.25 * np.sin(2 * math.pi * 0.5 * time)
    if name == "slalom":
        time = t(4.8)
        return level, np.zeros_like(time), np.where((time // 0.6) % 2 == 0, 0.2, -0.2)
    if name == "accelerate_brake":
        time = t(3.5)
        accel = np.where(time < 1.5, level, np.where(time < 2.0, 0.0, -level))
        return 0.5, accel, np.full_like(time, 0.15)
    raise ValueError(f"unknown manoeuvre {name!r}; valid: step_steer, sine_steer, slalom, accelerate_brake")


MANOEUVRES = ("step_steer", "sine_steer", "slalom", "accelerate_brake")


@dataclasses.dataclass
class ManoeuvreError:
    name: str
    level: float
    distance: float             # m travelled by the car's rear axle
    peak_lateral_accel: float   # m/s², the car's CoM, sustained over SMOOTHING
    kinematic_cm_per_m: float   # RMS position error / distance, in cm per m
    kinematic_heading_deg: float
    single_track_cm_per_m: float
    single_track_heading_deg: float
    rolled_over: bool = False   # the chassis tilted past 45° (a slide that tripped the car)


def _errors(pose, ref, distance):
    d = np.hypot(*(pose[:, :2] - ref[:, :2]).T)
    heading = np.abs(np.angle(np.exp(1j * (pose[:, 2] - ref[:, 2]))))
    return 100 * math.sqrt(np.mean(d ** 2)) / max(distance, 1e-9), math.degrees(heading.max())


def manoeuvre(name, level):
    speed, accel, steer = manoeuvre_inputs(name, level)
    run = drive_rollout(accel, steer, initial_speed=speed, initial_steer=steer[0])
    start = np.array((0.0, 0.0, 0.0, speed))
    kin = bicycle.simulate_kinematic(start, accel, steer, DT)
    st = bicycle.simulate_single_track(bicycle.single_track_from_rear_axle(start, steer[0]), accel, steer, DT)
    st_pose = bicycle.rear_axle_from_single_track(st)
    distance = float(np.sum(np.hypot(*np.diff(run["pose"][:, :2], axis=0).T)))
    peak = float(np.max(np.abs(lateral_acceleration(run["com"], DT))))
    return ManoeuvreError(name, level, distance, peak, *_errors(run["pose"], kin, distance),
                          *_errors(run["pose"], st_pose, distance),
                          rolled_over=bool(run["upright"].min() < math.cos(math.pi / 4)))


def manoeuvre_table(names=MANOEUVRES, levels=MANOEUVRE_LEVELS, accel_levels=(0.5, 1.0, 2.0, 4.0, 8.0)):
    return [manoeuvre(n, lv) for n in names for lv in (accel_levels if n == "accelerate_brake" else levels)]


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


def servo_step(steer_from, steer_to, speed=2.0, duration=0.5, tolerance=math.radians(1.0)):
    dt = CAR.timestep
    steps = int(round(duration / dt))
    run = drive_rollout(np.zeros(steps), np.full(steps, steer_to), initial_speed=speed,
                        initial_steer=steer_from, control_timestep=dt)
    left, right = f1tenth.vehicle.ackermann_angles(steer_to, CAR)
    off = ((np.abs(run["steer"] - steer_to) >= tolerance) | (np.abs(run["wheels"][:, 0] - left) >= tolerance)
           | (np.abs(run["wheels"][:, 1] - right) >= tolerance))
    last_off = run["time"][np.nonzero(off)[0][-1] + 1] if off.any() else 0.0
    if off[-1]:
        last_off = math.inf
    return ServoStep(steer_from, steer_to, abs(steer_to - steer_from) / CAR.steer_rate_max, float(last_off))


SERVO_STEPS = ((0.0, 0.05), (0.0, 0.2), (0.0, CAR.steer_max), (-CAR.steer_max, CAR.steer_max),
               (CAR.steer_max, 0.0))


# --- fuzz -------------------------------------------------------------------

def fuzz(steps=100_000, seed=0, episode_steps=2000):
    """Random actions held for random spells (1–100 steps), a quarter of the spells reverse at
    full lock. Returns counts of non-finite observations and blow-ups, and the extremes seen."""
    rng = np.random.default_rng(seed)
    env = f1tenth.drive(time_limit=episode_steps * DT)
    spec = env.action_spec()
    non_finite = blowups = done = 0
    max_speed = max_yaw_rate = 0.0
    while done < steps:
        env.reset()
        for _ in range(min(episode_steps, steps - done)):
            if done % 50 == 0 or rng.random() < 0.02:
                if rng.random() < 0.25:
                    action = np.array((-CAR.accel_max, rng.choice((-1, 1)) * CAR.steer_max))
                else:
                    action = rng.uniform(spec.minimum, spec.maximum)
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", pgmj_base.PhysicsBlowupWarning)
                ts = env.step(action)
            done += 1
            blowups += sum(issubclass(w.category, pgmj_base.PhysicsBlowupWarning) for w in caught)
            obs = np.concatenate([np.ravel(v) for v in ts.observation.values()])
            state = np.concatenate((env.physics.data.qpos, env.physics.data.qvel))
            if not (np.isfinite(obs).all() and np.isfinite(state).all()):
                non_finite += 1
            max_speed = max(max_speed, abs(float(ts.observation["speed"][0])))
            max_yaw_rate = max(max_yaw_rate, abs(env.physics.yaw_rate()))
            if ts.last():
                break
    return {"steps": done, "non_finite": non_finite, "blowups": blowups, "max_speed": max_speed,
            "max_yaw_rate": max_yaw_rate}


# --- command line -----------------------------------------------------------

def add_arguments(parser):
    parser.add_argument("--out", default="reports/car", help="folder for the PNGs (default reports/car)")
    parser.add_argument("--quick", action="store_true", help="a smaller grid and fewer manoeuvre levels")
    parser.add_argument("--fuzz-steps", type=int, default=100_000, help="fuzzed control steps (default 1e5)")
    parser.add_argument("--seed", type=int, default=0)


def run(args) -> int:
    if args.fuzz_steps < 0:
        raise ValueError(f"--fuzz-steps must be >= 0, got {args.fuzz_steps}")
    return report(pathlib.Path(args.out), quick=args.quick, fuzz_steps=args.fuzz_steps, seed=args.seed)


def _table(header, rows):
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) for i, h in enumerate(header)]
    line = lambda cells: "| " + " | ".join(str(c).rjust(w) for c, w in zip(cells, widths)) + " |"
    print(line(header))
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for r in rows:
        print(line(r))
    print()


def report(out: pathlib.Path, quick=False, fuzz_steps=100_000, seed=0) -> int:
    """Runs every check, prints the tables, writes PNGs to `out`; returns 0 if every goal holds, 1 if not."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    failures = []
    mu_g = CAR.mu * G

    speeds, steers = ((0.5, 1.0, 2.0, 4.0), (0.05, 0.2, CAR.steer_max)) if quick else (GRID_SPEEDS, GRID_STEERS)
    grid = circle_grid(speeds, steers)
    print(f"Steady circles: rear-axle radius vs L/tan φ, yaw rate vs s·tan φ/L (goal: |radius error| ≤ 0.2 % "
          f"where a_y ≤ {KINEMATIC_REGIME_AY} m/s²)\n")
    _table(["s m/s", "φ rad", "a_y m/s²", "radius m", "L/tan φ m", "radius err %", "yaw-rate err %"],
           [(c.speed, f"{c.steer:.4f}", f"{c.lateral_accel:.2f}", f"{c.radius:.4f}", f"{c.radius_bicycle:.4f}",
             f"{100 * c.radius_error:+.4f}", f"{100 * c.yaw_rate_error:+.4f}") for c in grid])
    worst = max((abs(c.radius_error) for c in grid if c.lateral_accel <= KINEMATIC_REGIME_AY), default=0.0)
    print(f"worst |radius error| with a_y ≤ {KINEMATIC_REGIME_AY} m/s²: {100 * worst:.4f} %\n")
    if worst > 0.002:
        failures.append(f"radius error {100 * worst:.3f} % > 0.2 %")

    pad = skid_pad()
    peak = float(pad["lateral_accel"].max())
    print(f"Skid pad (full lock, +0.25 m/s²): peak sustained ({SMOOTHING} s) lateral acceleration "
          f"{peak:.2f} m/s² = {peak / mu_g:.3f} μg (goal ≤ 1.05); largest contact friction use "
          f"{pad['run']['friction_use'].max():.4f} of μ·N\n")
    rows = []
    for s in np.arange(1.0, 5.01, 0.5):
        i = int(np.argmin(np.abs(pad["speed_ref"] - s)))
        rows.append((f"{s:.1f}", f"{pad['speed'][i]:.2f}", f"{pad['lateral_accel'][i]:.2f}",
                     f"{pad['radius'][i]:.3f}", f"{pad['radius_kinematic'][i]:.3f}",
                     f"{pad['radius_single_track'][i]:.3f}"))
    _table(["s_ref m/s", "s m/s", "a_y m/s²", "radius car m", "kinematic m", "single-track m"], rows)
    if peak > 1.05 * mu_g:
        failures.append(f"skid-pad lateral acceleration {peak / mu_g:.3f} μg > 1.05 μg")

    levels = (0.5, 1.0, 2.0, 3.0, 4.0) if quick else MANOEUVRE_LEVELS
    table = manoeuvre_table(levels=levels, accel_levels=(1.0, 4.0) if quick else (0.5, 1.0, 2.0, 4.0, 8.0))
    print("Open-loop manoeuvres: rear-axle path of the car vs each reference driven by the same (a, φ)\n"
          f"(goal where peak a_y ≤ {KINEMATIC_REGIME_AY} m/s²: kinematic ≤ 0.5 cm/m RMS and ≤ 0.5° heading)\n")
    _table(["manoeuvre", "level", "dist m", "peak a_y", "kin cm/m", "kin head °", "ST cm/m", "ST head °", "closer", "rolled"],
           [(m.name, m.level, f"{m.distance:.1f}", f"{m.peak_lateral_accel:.2f}", f"{m.kinematic_cm_per_m:.3f}",
             f"{m.kinematic_heading_deg:.3f}", f"{m.single_track_cm_per_m:.3f}", f"{m.single_track_heading_deg:.3f}",
             "kin" if m.kinematic_cm_per_m <= m.single_track_cm_per_m else "ST", "yes" if m.rolled_over else "")
            for m in table])
    for m in table:
        if m.peak_lateral_accel <= KINEMATIC_REGIME_AY and (m.kinematic_cm_per_m > 0.5 or m.kinematic_heading_deg > 0.5):
            failures.append(f"{m.name} at {m.level}: {m.kinematic_cm_per_m:.3f} cm/m, {m.kinematic_heading_deg:.3f}°")

    servo = [servo_step(a, b) for a, b in SERVO_STEPS]
    print("Steering servo: settling within 1° (φ and both wheels) beyond the 3.2 rad/s rate limit (goal ≤ 50 ms)\n")
    _table(["from rad", "to rad", "rate-limit ms", "settled ms", "excess ms"],
           [(f"{s.steer_from:+.4f}", f"{s.steer_to:+.4f}", f"{1e3 * s.rate_limit_time:.1f}",
             f"{1e3 * s.settle_time:.1f}", f"{1e3 * s.excess:+.1f}") for s in servo])
    failures += [f"servo {s.steer_from}->{s.steer_to}: excess {1e3 * s.excess:.1f} ms" for s in servo if s.excess > 0.05]

    if fuzz_steps:
        f = fuzz(fuzz_steps, seed)
        print(f"Fuzz: {f['steps']} random steps (reverse at full lock included): {f['non_finite']} non-finite, "
              f"{f['blowups']} blow-ups; max |s| {f['max_speed']:.2f} m/s, max |θ̇| {f['max_yaw_rate']:.2f} rad/s\n")
        if f["non_finite"] or f["blowups"]:
            failures.append(f"fuzz: {f['non_finite']} non-finite, {f['blowups']} blow-ups")

    fig, ax = plt.subplots(figsize=(6, 4))
    ay = np.array([c.lateral_accel for c in grid])
    ax.semilogy(ay, [max(abs(c.radius_error) * 100, 1e-6) for c in grid], "o")
    ax.axvline(KINEMATIC_REGIME_AY, ls="--", c="g", label="a_y = 2 m/s²")
    ax.axvline(mu_g, ls=":", c="r", label="μg")
    ax.axhline(0.2, c="k", lw=0.8, label="0.2 %")
    ax.set(xlabel="bicycle a_y = s² tan φ / L (m/s²)", ylabel="|radius error| (%)", title="Steady circles")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "circles.png", dpi=120)

    fig, (ax, ax_r) = plt.subplots(1, 2, figsize=(11, 4))
    ax_r.plot(pad["speed_ref"], pad["radius"], label="car")
    ax_r.plot(pad["speed_ref"], pad["radius_kinematic"], "k--", label="kinematic bicycle")
    ax_r.plot(pad["speed_ref"], pad["radius_single_track"], "C1-.", label="single-track (ST)")
    ax_r.set(xlabel="reference speed (m/s)", ylabel="rear-axle path radius (m)", ylim=(0, 3), title="Skid pad radius")
    ax_r.legend()
    ax.plot(pad["speed_ref"], pad["lateral_accel"], label="car CoM a_y")
    ax.axhline(mu_g, c="r", ls=":", label="μg")
    ax.plot(pad["speed_ref"], pad["speed_ref"] ** 2 / (CAR.wheelbase / math.tan(CAR.steer_max)), "k--", lw=0.8,
            label="kinematic s²/ρ")
    ax.set(xlabel="reference speed (m/s)", ylabel="lateral acceleration (m/s²)", ylim=(0, 2 * mu_g),
           title="Skid pad, full lock")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "skid_pad.png", dpi=120)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    peaks = np.array([m.peak_lateral_accel for m in table])
    ax.semilogy(peaks, [m.kinematic_cm_per_m for m in table], "o", label="kinematic bicycle")
    ax.semilogy(peaks, [m.single_track_cm_per_m for m in table], "s", mfc="none", label="single-track (ST)")
    ax.axvline(KINEMATIC_REGIME_AY, ls="--", c="g", label="2 m/s²")
    ax.axvline(CONSISTENCY_LIMIT_AY, ls="-.", c="m", label="0.5 μg (kinematic consistency limit)")
    ax.axvline(mu_g, ls=":", c="r", label="μg")
    ax.axhline(0.5, c="k", lw=0.8)
    ax.set(xlabel="peak lateral acceleration of the car (m/s²)", ylabel="RMS position error (cm per m)",
           title="Open-loop manoeuvres: car vs references")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "manoeuvres.png", dpi=120)
    plt.close("all")
    print(f"PNGs written to {out}/ (circles.png, skid_pad.png, manoeuvres.png)")
    for failure in failures:
        print("FAILED:", failure)
    return 1 if failures else 0
