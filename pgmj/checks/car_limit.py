"""The car at its friction limit: the runs behind issue 21's goals of `pgmj validate car`.

Every function takes ``tyre`` and ``xml`` as `pgmj.checks.car_measure`'s do. Where a goal counts the
physics steps with four wheels down, the controller runs at the model's physics step so
that every step's contacts are seen.

- Load transfer (`load_transfer`, `longitudinal_transfer`): the wheels' normal forces in steady
  circles and straight-line acceleration, against `pgmj.reference.limit`'s rigid-body figures.
- Cornering stiffness per wheel (`cornering_stiffness`, slip tyre): each wheel's lateral contact
  force over its hinge's slip angle, against μ·C_S·F_z at its own load.
- The tilt table (`tilt_table`); the fuzz of random actions, reverse at full lock included (`fuzz`), and
  a forward fuzz to 7 m/s at full lock both ways (`fuzz_forward`).
- Against `pgmj.reference.single_track` (slip tyre): the skid pad's handling diagram and the first axle to
  saturate (`reference_pad`, `handling_curve`, `pad_saturation`; since issue 29's four-wheel drive both the car
  and the single track saturate the front first, so the rear's `breakaway_speed` is inf on the car)
  and a step steer at 0.6·μ·g (`limit_step_steer`).
"""

import math
import warnings

import mujoco
import numpy as np

from pgmj.checks.car_measure import (CAR, DT, G, TILT_LIMIT, compiled, drive_env, drive_rollout, lateral_acceleration,
                                     path_errors, path_radius, plateau_index, tilt_degrees, tyre_geoms,
                                     wheels_touching)
from pgmj.reference import bicycle, limit, single_track
from pgmj.tasks import base as pgmj_base

WHEELS = tuple(CAR.wheel_positions())
MU_G = CAR.mu * G


# --- wheel loads ----------------------------------------------------------------

def wheel_forces(physics):
    """Per wheel (`WHEELS` order): the normal force F_z and the lateral force along the wheel's own axle
    (N), summed over its contacts with the floor now."""
    model, data = physics.model.ptr, physics.data.ptr
    geoms = [model.geom(f"tyre_{w}").id for w in WHEELS]
    bodies = [model.body(f"wheel_{w}").id for w in WHEELS]
    normal, lateral, force = np.zeros(4), np.zeros(4), np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        geom = contact.geom2 if contact.geom2 in geoms else contact.geom1
        if geom not in geoms:
            continue
        j = geoms.index(geom)
        mujoco.mj_contactForce(model, data, i, force)
        world = contact.frame.reshape(3, 3).T @ force[:3]
        normal[j] += force[0]
        lateral[j] += world @ data.xmat[bodies[j]].reshape(3, 3)[:, 1]
    return normal, lateral


def steady_run(speed, steer, accel=0.0, duration=2.5, settle=1.5, tyre="slip", xml=None):
    """Drives (a, φ) held from a rolling start, the controller at the physics step. Returns the means after
    `settle` s of each wheel's F_z, lateral force and slip-hinge angle (0 on the rigid car), the CoM's
    lateral and longitudinal acceleration, and the fraction of all steps with four wheels down."""
    dt = float(compiled(tyre, xml).opt.timestep)
    steps = int(round(duration / dt))
    env = drive_env(tyre, xml, (steps + 0.5) * dt, initial_speed=speed, initial_steer=steer, control_timestep=dt)
    env.reset()
    physics = env.physics
    chassis = physics.model.name2id("chassis", "body")
    tyres = tyre_geoms(physics)
    joints = [mujoco.mj_name2id(physics.model.ptr, mujoco.mjtObj.mjOBJ_JOINT, f"slip_{w}") for w in WHEELS]
    hinges = [int(physics.model.jnt_qposadr[j]) if j >= 0 else None for j in joints]  # None: the rigid car
    rows, com, heading, down = [], [], [], 0
    for k in range(steps):
        env.step((accel, steer))
        down += wheels_touching(physics, tyres) == 4
        com.append(physics.data.subtree_com[chassis][:2].copy())
        heading.append(physics.heading())
        if k * dt >= settle:
            fz, fy = wheel_forces(physics)
            rows.append(np.r_[fz, fy, [physics.data.qpos[h] if h is not None else 0.0 for h in hinges]])
    com = np.array(com)
    keep = np.arange(steps) * dt >= settle
    velocity = np.gradient(com, dt, axis=0)
    accel_world = np.gradient(velocity, dt, axis=0)
    heading = np.array(heading)
    along = accel_world[:, 0] * np.cos(heading) + accel_world[:, 1] * np.sin(heading)
    mean = np.mean(rows, axis=0)
    return {"loads": mean[:4], "lateral": mean[4:8], "slip": mean[8:], "wheels_down": down / steps,
            "lateral_accel": float(np.mean(lateral_acceleration(com, dt)[keep])),
            "longitudinal_accel": float(np.mean(along[keep][5:-5]))}


def load_transfer(tyre="slip", xml=None, steer=0.25, speeds=(1.5, 2.2, 2.7, 3.1, 3.45)):
    """Steady left circles: per speed, a_y/(μg), the outer (right) wheels' load against m·g/2 + m·a_y·h/t,
    the front axle's share of the lateral load transfer (the roll stiffness split: on this rigid chassis,
    that of the contacts' own compliance) and the fraction of steps with four wheels down."""
    rows = []
    for speed in speeds:
        run = steady_run(speed, steer, tyre=tyre, xml=xml)
        fz, ay = run["loads"], run["lateral_accel"]
        outer = fz[1] + fz[3]
        transfer_rear, transfer_front = (fz[1] - fz[0]) / 2, (fz[3] - fz[2]) / 2
        rows.append({"speed": speed, "ay_mu_g": ay / MU_G, "outer": outer, "outer_ref": limit.outer_wheels_load(ay),
                     "error": outer / limit.outer_wheels_load(ay) - 1,
                     "front_share": transfer_front / (transfer_front + transfer_rear),
                     "wheels_down": run["wheels_down"]})
    return rows


def longitudinal_transfer(tyre="slip", xml=None, cases=((5.0, 1.0), (-5.0, 4.0))):
    """Straight-line (a, initial speed) for 0.6 s: the rear axle's load against m·g·l_f/L + m·a_x·h/L, a_x
    the CoM's measured acceleration."""
    rows = []
    for accel, speed in cases:
        run = steady_run(speed, 0.0, accel=accel, duration=0.6, settle=0.2, tyre=tyre, xml=xml)
        rear, ax = run["loads"][0] + run["loads"][1], run["longitudinal_accel"]
        rows.append({"accel": accel, "ax": ax, "rear": rear, "rear_ref": limit.rear_axle_load(ax),
                     "error": rear / limit.rear_axle_load(ax) - 1})
    return rows


def cornering_stiffness(xml=None, speed=3.0, steers=(0.05, 0.1, 0.14)):
    """The slip car's wheels in steady left circles: rows (φ, wheel, F_z, measured F_y/α, μ·C_S·F_z), α the
    wheel's hinge angle (its slip angle) and F_y its contact's lateral force; the inner and outer wheels of
    the three circles span the loads."""
    rows = []
    for steer in steers:
        run = steady_run(speed, steer, tyre="slip", xml=xml)
        for w, fz, fy, alpha in zip(WHEELS, run["loads"], run["lateral"], run["slip"]):
            c_s = CAR.C_Sf if w.startswith("front") else CAR.C_Sr
            rows.append({"steer": steer, "wheel": w, "load": fz, "measured": abs(fy / alpha),
                         "reference": CAR.mu * c_s * fz})
    return rows


# --- tilt table and the fuzz -----------------------------------------------------

def fuzz(steps=100_000, seed=0, episode_steps=2000, tyre="slip", xml=None):
    """Random actions held for random spells (1–100 steps), a quarter of the spells reverse at
    full lock. Returns counts of non-finite observations and blow-ups, of the steps with the chassis
    tilted past `TILT_LIMIT` (the car turning over, which on flat ground it cannot: docs/REFERENCE.md)
    and of the steps with fewer than four wheels touching, and the extremes seen."""
    rng = np.random.default_rng(seed)
    env = drive_env(tyre, xml, episode_steps * DT)
    spec = env.action_spec()
    non_finite = blowups = done = tilted = lost_wheel = 0
    max_speed = max_yaw_rate = max_tilt = 0.0
    physics = env.physics
    chassis = physics.model.name2id("chassis", "body")
    tyres = tyre_geoms(physics)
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
            tilt = math.degrees(math.acos(min(1.0, max(-1.0, float(physics.data.xmat[chassis][8])))))
            max_tilt = max(max_tilt, tilt)
            tilted += tilt > TILT_LIMIT
            lost_wheel += wheels_touching(physics, tyres) < 4
            if ts.last():
                break
    return {"steps": done, "non_finite": non_finite, "blowups": blowups, "max_speed": max_speed,
            "max_yaw_rate": max_yaw_rate, "tilted": tilted, "lost_wheel": lost_wheel, "max_tilt": max_tilt}


def tilt_table(tyre="slip", xml=None, start=0.0, stop=60.0, rate=3.0, slide_speed=0.05, brake=1.0):
    """The car at rest, its four wheels braked (spin damping `brake` N m s/rad on this model only: a parking
    brake, without which the slip car's free front wheels, turned by the lateral load on their hinges, roll
    downhill from 30°), while gravity tilts about its long axis at `rate` °/s from `start` to `stop` °.
    Returns the tilt θ (°) at which the rear axle first moves faster than `slide_speed` (arctan μ for
    Coulomb tyres; the no-slip pass leaves no creep below it), the
    chassis tilt against the floor
    before then (°, the car stays upright) and the fraction of control steps with four wheels touching."""
    steps = int(round((stop - start) / rate / DT))
    env = drive_env(tyre, xml, (steps + 0.5) * DT)
    env.reset()
    physics = env.physics
    chassis = physics.model.name2id("chassis", "body")
    tyres = tyre_geoms(physics)
    gravity = physics.model.opt.gravity
    for wheel in CAR.wheel_positions():
        physics.model.dof_damping[physics.model.jnt_dofadr[physics.model.name2id(f"spin_{wheel}", "joint")]] = brake
    g = float(np.linalg.norm(gravity))
    max_tilt, down = 0.0, []
    for k in range(steps):
        theta = math.radians(start + rate * k * DT)
        gravity[:] = (0.0, -g * math.sin(theta), -g * math.cos(theta))
        env.step((0.0, 0.0))
        down.append(wheels_touching(physics, tyres) == 4)
        if math.hypot(*physics.rear_axle_velocity()) > slide_speed:
            return {"slide_angle": math.degrees(theta), "max_tilt": max_tilt, "wheels_down": float(np.mean(down))}
        max_tilt = max(max_tilt, math.degrees(math.acos(min(1.0, float(physics.data.xmat[chassis][8])))))
    return {"slide_angle": math.inf, "max_tilt": max_tilt, "wheels_down": float(np.mean(down))}


def fuzz_forward(steps=20_000, seed=0, tyre="slip", xml=None, top_speed=7.0, episode_steps=2000):
    """Random (a, φ) held for random spells, half of them at full lock left or right, the speed kept in
    [0, `top_speed`] m/s (the acceleration clipped at the ends): spins and slides, never reverse. Returns
    the fraction of steps with a wheel off the ground, the steps tilted past `car_measure.TILT_LIMIT` and
    the largest tilt (°)."""
    rng = np.random.default_rng(seed)
    env = drive_env(tyre, xml, episode_steps * DT)
    physics = env.physics
    chassis = physics.model.name2id("chassis", "body")
    tyres = tyre_geoms(physics)
    done = lost = tilted = 0
    max_tilt = 0.0
    accel = steer = 0.0
    while done < steps:
        env.reset()
        for _ in range(min(episode_steps, steps - done)):
            if done % 50 == 0 or rng.random() < 0.02:
                steer = (rng.choice((-1, 1)) * CAR.steer_max if rng.random() < 0.5
                         else rng.uniform(-CAR.steer_max, CAR.steer_max))
                accel = rng.uniform(-CAR.accel_max, CAR.accel_max)
            speed = env.task.speed_reference
            a = min(accel, 0.0) if speed >= top_speed else (max(accel, 0.0) if speed <= 0.0 else accel)
            last = env.step((a, steer)).last()
            done += 1
            tilt = float(tilt_degrees(physics.data.xmat[chassis][8]))
            max_tilt = max(max_tilt, tilt)
            tilted += tilt > TILT_LIMIT
            lost += wheels_touching(physics, tyres) < 4
            if last:
                break
    return {"steps": done, "lost_wheel": lost / done, "tilted": tilted, "max_tilt": max_tilt}


# --- against the single track past the linear range (slip tyre) -----------------

def reference_pad(pad, law="linear"):
    """`single_track`'s run of the skid pad `pad` (`car_measure.skid_pad`'s: the same ramp, steering and dt):
    its time, reference speed, CoM lateral acceleration (0.2 s and 1 s windows), plateau, rear-axle path
    radius, rear sideslip and front slip angle."""
    time = pad["time"]
    dt = float(time[1] - time[0])
    steps = len(time) - 1
    accel = (pad["speed_ref"][-1] - pad["speed_ref"][0]) / (time[-1] - time[0])
    start = single_track.from_rear_axle(np.array((0.0, 0.0, 0.0, pad["speed_ref"][0])), CAR.steer_max)
    run = single_track.simulate(start, np.full(steps, accel), np.full(steps, CAR.steer_max), dt, law=law)
    held = lateral_acceleration(run[:, :2], dt, 1.0)
    return {"time": time, "speed_ref": pad["speed_ref"], "lateral_accel": lateral_acceleration(run[:, :2], dt),
            "lateral_accel_held": held, "plateau": float(held[plateau_index(held, dt)]),
            "radius": path_radius(single_track.rear_axle(run), dt),
            "rear_sideslip": single_track.rear_sideslip(run), "run": run,
            "front_slip": front_slip(CAR.steer_max, run[:, 3], single_track.rear_sideslip(run), run[:, 5])}


def handling_curve(pad):
    """The handling diagram of a skid pad (the car's or `reference_pad`'s): a_y (0.2 s window) against
    φ − L/R (rad), R the rear axle's path radius, from 0.5 s in up to the breakaway (the highest a_y)."""
    ay = pad["lateral_accel"]
    start = int(np.searchsorted(pad["time"], 0.5))  # past the smoothing windows' edge at the run's start
    end = int(np.argmax(ay)) + 1
    return CAR.steer_max - CAR.wheelbase / pad["radius"][start:end], ay[start:end]


def excess_steer_at(curve, levels):
    """φ − L/R (rad) where the handling curve first reaches each a_y in `levels` (m/s²; nan if never)."""
    excess, ay = curve
    return [float(excess[np.argmax(ay >= level)]) if (ay >= level).any() else math.nan for level in levels]


def front_slip(steer, speed, rear_sideslip, yaw_rate):
    """α_f, the bicycle's front slip angle (rad): φ − atan2(v_y,r + L·r, v_x), the rear axle's lateral velocity
    v_y,r = v_x·tan β_r (of the car's run or `single_track`'s states: there v_y,r + L·r = v_y + l_f·r)."""
    speed = np.asarray(speed, float)
    return np.asarray(steer) - np.arctan2(speed * np.tan(rear_sideslip) + CAR.wheelbase * np.asarray(yaw_rate), speed)


def first_saturation(time, speed_ref, alpha_f, beta_r):
    """(s_ref in m/s, axle): where the skid pad's first axle passes its linear tyre's saturation slip, the front
    |α_f| > 1/C_Sf (it washes out) or the rear |β_r| > 1/C_Sr (it breaks away); (inf, "none") if neither does."""
    found = [(np.nonzero(np.abs(x) > limit)[0], axle) for x, limit, axle in
             ((alpha_f, 1 / CAR.C_Sf, "front"), (beta_r, 1 / CAR.C_Sr, "rear"))]
    found = [(int(past[0]), axle) for past, axle in found if len(past)]
    if not found:
        return math.inf, "none"
    index, axle = min(found)
    return float(np.interp(time[index], time, speed_ref)), axle


def pad_saturation(pad):
    """`first_saturation` of a skid pad: the car's (`car_measure.skid_pad`) or `reference_pad`'s."""
    run = pad["run"]
    if isinstance(run, dict):
        alpha_f = front_slip(run["steer"], run["speed"], run["rear_sideslip"], run["yaw_rate"])
        return first_saturation(pad["time"], pad["speed_ref"], alpha_f, run["rear_sideslip"])
    return first_saturation(pad["time"], pad["speed_ref"], pad["front_slip"], pad["rear_sideslip"])


def breakaway_speed(time, speed_ref, beta):
    """The reference speed (m/s) where the rear axle's sideslip |β_r| first passes 1/C_Sr, the linear tyre's
    saturation (inf if it never does): the rear breaking away."""
    past = np.nonzero(np.abs(beta) > 1 / CAR.C_Sr)[0]
    return float(np.interp(time[past[0]], time, speed_ref)) if len(past) else math.inf


def limit_step_steer(ratio=0.6, speed=3.0, duration=3.0, tyre="slip", xml=None, law="linear"):
    """A step steer at `speed` to the φ whose linear steady state has a_y = `ratio`·μ·g (exact steering
    geometry, `bicycle.steady_state_yaw_rate`), the controller at the physics step, against
    `single_track` with the same inputs: the steer, the car's peak a_y (μg), the RMS path error (cm/m),
    the largest heading error (°) and the fraction of steps with four wheels down."""
    dt = float(compiled(tyre, xml).opt.timestep)
    steer = math.atan(ratio * MU_G * (CAR.wheelbase + CAR.understeer_gradient() * speed ** 2 / G) / speed ** 2)
    time = np.arange(int(round(duration / dt))) * dt
    phi = np.where(time >= 0.2, steer, 0.0)
    run = drive_rollout(np.zeros_like(time), phi, initial_speed=speed, control_timestep=dt, tyre=tyre, xml=xml)
    ref = single_track.simulate(single_track.from_rear_axle(np.array((0.0, 0.0, 0.0, speed))), np.zeros_like(time),
                                phi, dt, law=law)
    distance = float(np.sum(np.hypot(*np.diff(run["pose"][:, :2], axis=0).T)))
    path, heading = path_errors(run["pose"], single_track.rear_axle(ref), distance)
    return {"steer": steer, "peak_ay": float(np.max(np.abs(lateral_acceleration(run["com"], dt)))) / MU_G,
            "path": path, "heading": heading, "wheels_down": float(np.mean(run["wheels_down"][1:] == 4)),
            "steady_state_ay": float(speed * bicycle.steady_state_yaw_rate(speed, steer)) / MU_G}



def reference_understeer_gradient(speed=3.0, steers=tuple(np.linspace(0.02, 0.14, 7)), law="linear"):
    """K (rad/g) of `single_track` measured as `car_measure.understeer_sweep` measures the car's: the slope of
    tan φ − L·r/s against s·r/g over steady circles at `speed`. With exact steering geometry this is
    0.0316 rad/g, 15 % above the small-angle formula's 0.0273 (`VehicleParameters.understeer_gradient`)."""
    ay, excess = [], []
    for steer in steers:
        run = single_track.simulate(single_track.from_rear_axle(np.array((0.0, 0.0, 0.0, speed)), steer),
                                    np.zeros(1000), np.full(1000, steer), CAR.timestep, law=law)
        vx, r = run[-1, 3], run[-1, 5]
        ay.append(vx * r / G)
        excess.append(math.tan(steer) - CAR.wheelbase * r / vx)
    return float(np.polyfit(ay, excess, 1)[0])
