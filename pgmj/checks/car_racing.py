"""The car at racing speed (issue 29): launch, braking, the stopped car, coasting, sliding, reverse, top speed.

Every function takes ``tyre`` and ``xml`` as `pgmj.checks.car_measure`'s do, and drives the public
``f1tenth/drive`` task by (a, φ), so the same code measures today's models and the fixtures of older ones.

- `launch`: full throttle from rest; each wheel's rim speed ω·R against the car's speed, and the wheels'
  rotational energy against the car's translational energy.
- `braking`: a = −|a| from 7 m/s until the car stops, then a = 0 for 5 s: the mean deceleration from 6.5 to
  0.5 m/s, the stopping distance against v²/(2·a) (v the speed when the command starts), and how far the
  stopped car then moves (the speed reference's wind-up).
- `straight_braking`: a = −a_max from the top speed, no steering: the largest change of heading.
- `coast`: a φ = 0.2 circle from 3 m/s with the motor at zero current (`coast_physics`), its speed lost in 3 s,
  against `pgmj.reference.single_track` with its drive off (speed_kv = 0, a = 0).
- `slide_forces`: the car put into a slide at chassis sideslip β with the motor at zero current; each wheel's
  contact force at every physics step against `tyre_law` (magnitude, and direction: along the negative slip
  velocity of the wheel's knuckle).
- `reverse`: −1 m/s at φ = ±0.2: yaw rate against the kinematic s·tan φ/L, the slip hinges against their stops.
- `top_speed_hinges`: a small steering pulse at the top speed; the slip hinges' oscillation after it.
"""

import math
import warnings

import mujoco
import numpy as np

from pgmj.checks.car_measure import CAR, DT, G, compiled, drive_env
from pgmj.checks.goals import Goal
from pgmj.reference import limit, single_track
from pgmj.tasks import base as pgmj_base

WHEELS = tuple(CAR.wheel_positions())
DRIVE_ACTUATORS = ("drive_accel", "drive_speed")


def _run(env, actions, record, until=None):
    """Steps `env` through the (a, φ) of `actions` (an iterable, or a function of the step index and the
    physics), calling record(physics) after reset and after each step; stops early when until(physics)."""
    physics = env.physics
    env.reset()
    record(physics)
    with warnings.catch_warnings():
        warnings.simplefilter("error", pgmj_base.PhysicsBlowupWarning)
        for k, action in enumerate(actions):
            env.step(action(k, physics) if callable(action) else action)
            record(physics)
            if until is not None and until(physics):
                break


def coast_physics(physics):
    """The motor at zero current: the drive's actuators (``drive_accel``, ``drive_speed``) apply no force.
    (Their gains and biases zeroed in this Physics's model only: the wheels still turn through the drivetrain.)"""
    model = physics.model
    for name in DRIVE_ACTUATORS:
        i = model.name2id(name, "actuator")
        model.actuator_gainprm[i, :] = 0.0
        model.actuator_biasprm[i, :] = 0.0


def _slip_hinges(model):
    """The joint ids of the slip tyre's hinges (none on the rigid car)."""
    return [model.ptr.joint(f"slip_{w}").id for w in WHEELS
            if mujoco.mj_name2id(model.ptr, mujoco.mjtObj.mjOBJ_JOINT, f"slip_{w}") >= 0]


def _spin_dofs(physics):
    return [int(physics.model.jnt_dofadr[physics.model.name2id(f"spin_{w}", "joint")]) for w in WHEELS]


def _spin_inertia(physics):
    """Each wheel's inertia about its spin axis, armature included (kg m²)."""
    model = physics.model
    out = []
    for w, dof in zip(WHEELS, _spin_dofs(physics)):
        body = model.name2id(f"wheel_{w}", "body")
        out.append(float(model.body_inertia[body][1] + model.dof_armature[dof]))
    return np.array(out)


# --- launch -----------------------------------------------------------------------

def launch(tyre="slip", xml=None, duration=1.0, accel=None, after=0.3):
    """Full throttle (a = a_max, φ = 0) from rest for `duration` s. Returns the time, the car's speed, the
    four rim speeds ω·R, the wheels' rotational energy ½·Σ I·ω² and the translational energy ½·m·v², and
    the worst rim/road ratio and energy ratio from `after` s on."""
    accel = CAR.accel_max if accel is None else accel
    steps = int(round(duration / DT))
    env = drive_env(tyre, xml, (steps + 0.5) * DT)
    dofs, inertia = _spin_dofs(env.physics), _spin_inertia(env.physics)
    mass = float(np.sum(env.physics.model.body_mass))
    out = {"speed": [], "rim": [], "wheel_energy": [], "car_energy": []}

    def record(physics):
        omega = physics.data.qvel[dofs]
        out["speed"].append(physics.speed())
        out["rim"].append(omega * CAR.wheel_radius)
        out["wheel_energy"].append(0.5 * float(inertia @ omega ** 2))
        v = physics.data.qvel[:3]
        out["car_energy"].append(0.5 * mass * float(v @ v))

    _run(env, [(accel, 0.0)] * steps, record)
    run = {k: np.array(v) for k, v in out.items()}
    run["time"] = np.arange(len(run["speed"])) * DT
    late = run["time"] >= after - 1e-9
    speed = np.maximum(np.abs(run["speed"][late]), 1e-6)
    run["rim_ratio"] = float(np.max(np.abs(run["rim"][late]) / speed[:, None]))
    run["energy_ratio"] = float(np.max(run["wheel_energy"][late] / np.maximum(run["car_energy"][late], 1e-9)))
    return run


# --- braking and the stopped car ------------------------------------------------

def braking(decel, tyre="slip", xml=None, initial_speed=7.0, hold=5.0, time_limit=20.0):
    """a = −decel from `initial_speed` (φ = 0) until the car's speed reaches 0, then a = 0 for `hold` s.
    Returns the mean deceleration from 6.5 to 0.5 m/s (nan if it never gets there), the stopping distance
    and its ratio to v²/(2·decel), the stop's time, and the largest distance the car moves from where it
    stopped during the hold (m)."""
    steps = int(round(time_limit / DT))
    env = drive_env(tyre, xml, (steps + 0.5) * DT, initial_speed=initial_speed)
    trace = {"speed": [], "xy": []}
    state = {"stopped_at": None}

    def record(physics):
        trace["speed"].append(physics.speed())
        trace["xy"].append(physics.rear_axle_pose()[:2])
        if state["stopped_at"] is None and trace["speed"][-1] <= 0.0:
            state["stopped_at"] = len(trace["speed"]) - 1

    def action(k, physics):
        return (0.0 if state["stopped_at"] is not None else -decel, 0.0)

    def until(physics):
        stop = state["stopped_at"]
        return stop is not None and (len(trace["speed"]) - 1 - stop) * DT >= hold - 1e-9

    _run(env, [action] * steps, record, until)
    speed, xy = np.array(trace["speed"]), np.array(trace["xy"])
    time = np.arange(len(speed)) * DT
    stop = state["stopped_at"]
    out = {"time": time, "speed": speed, "xy": xy, "decel": decel, "initial_speed": initial_speed}
    above = np.nonzero(speed <= 6.5)[0]
    below = np.nonzero(speed <= 0.5)[0]
    out["mean_decel"] = (6.0 / (_crossing(time, speed, 0.5, below) - _crossing(time, speed, 6.5, above))
                         if len(above) and len(below) else math.nan)
    if stop is None:
        out.update(stop_time=math.inf, distance=math.inf, distance_ratio=math.inf, drift=math.nan)
        return out
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy[:stop + 1], axis=0).T))])
    out["stop_time"] = float(time[stop])
    out["distance"] = float(path[-1])
    out["distance_ratio"] = out["distance"] / (initial_speed ** 2 / (2 * decel))
    out["drift"] = float(np.max(np.hypot(*(xy[stop:] - xy[stop]).T)))
    return out


def _crossing(time, speed, level, indices):
    """The time speed first falls to `level`, interpolated within the step (indices: where speed ≤ level)."""
    i = int(indices[0])
    if i == 0:
        return float(time[0])
    return float(np.interp(level, [speed[i], speed[i - 1]], [time[i], time[i - 1]]))


def straight_braking(tyre="slip", xml=None, initial_speed=None, decel=None):
    """a = −decel (default a_max) from `initial_speed` (default the car's top speed, ``speed_cap``) with φ = 0 until the car
    stops. Returns the largest |heading change| (°), the stop's time and the speeds."""
    initial_speed = CAR.speed_cap if initial_speed is None else initial_speed
    decel = CAR.accel_max if decel is None else decel
    steps = int(round((initial_speed / decel * 2 + 1) / DT))
    env = drive_env(tyre, xml, (steps + 0.5) * DT, initial_speed=initial_speed)
    heading, speed = [], []

    def record(physics):
        heading.append(physics.heading())
        speed.append(physics.speed())

    _run(env, [(-decel, 0.0)] * steps, record, until=lambda physics: speed[-1] <= 0.0)
    change = np.unwrap(np.array(heading)) - heading[0]
    return {"heading_change": float(np.degrees(np.max(np.abs(change)))), "speed": np.array(speed),
            "stop_time": (len(speed) - 1) * DT if speed[-1] <= 0.0 else math.inf}


# --- coasting ------------------------------------------------------------------

def coast(tyre="slip", xml=None, speed=3.0, steer=0.2, duration=3.0):
    """A φ = `steer` circle from `speed` with the motor at zero current: the fraction of the speed lost in
    `duration` s by the car and by the saturating single track with its drive off."""
    steps = int(round(duration / DT))
    env = drive_env(tyre, xml, (steps + 0.5) * DT, initial_speed=speed, initial_steer=steer)
    speeds = []
    env.reset()
    coast_physics(env.physics)
    speeds.append(env.physics.speed())
    with warnings.catch_warnings():
        warnings.simplefilter("error", pgmj_base.PhysicsBlowupWarning)
        for _ in range(steps):
            env.step((0.0, steer))
            speeds.append(env.physics.speed())
    return {"loss": 1 - speeds[-1] / speed, "speed": np.array(speeds),
            "single_track_loss": single_track_coast_loss(speed, steer, duration)}


def single_track_coast_loss(speed=3.0, steer=0.2, duration=3.0, law="linear"):
    """The saturating single track's coast: drive off (speed_kv = 0, a = 0); 1 − v_x(duration)/v_x(0)."""
    import dataclasses
    p = dataclasses.replace(CAR, speed_kv=0.0)
    steps = int(round(duration / CAR.timestep))
    run = single_track.simulate(single_track.from_rear_axle(np.array((0.0, 0.0, 0.0, speed)), steer, p),
                                np.zeros(steps), np.full(steps, steer), CAR.timestep, p, law)
    return float(1 - run[-1, 3] / speed)


# --- the tyre in a slide ---------------------------------------------------------

def tyre_law(tyre, load, slip_angle, wheel, mu=CAR.mu):
    """The force magnitude (N) the tyre law gives a free-rolling wheel (index `wheel` in `WHEELS`) at slip angle α
    (rad) and load F_z: rigid, Coulomb: μ·F_z once it slides; slip, the saturating linear law
    min(μ·C_S·F_z·|α|, μ·F_z) of its axle's C_S (`pgmj.reference.single_track.lateral_force`). Its direction is
    the negative slip velocity."""
    if tyre == "rigid":
        return mu * load
    c_s = CAR.C_Sf if WHEELS[wheel].startswith("front") else CAR.C_Sr
    return float(abs(single_track.lateral_force(abs(slip_angle), mu * c_s * load, mu * load)))


def _knuckle(physics, wheel):
    """(heading unit vector in the plane, velocity in the plane) of `wheel`'s knuckle: the chassis, steered
    for the front wheels; its velocity that of the chassis at the wheel's centre."""
    model, data = physics.model, physics.data
    chassis = model.name2id("chassis", "body")
    body = model.name2id(f"wheel_{wheel}", "body")
    rot = data.xmat[chassis].reshape(3, 3)
    heading = rot[:, 0].copy()
    if wheel.startswith("front"):
        delta = float(data.qpos[model.jnt_qposadr[model.name2id(f"steer_{wheel}", "joint")]])
        axis = rot[:, 2]
        heading = heading * math.cos(delta) + np.cross(axis, heading) * math.sin(delta)
    velocity = np.zeros(6)
    mujoco.mj_objectVelocity(model.ptr, data.ptr, mujoco.mjtObj.mjOBJ_BODY, chassis, velocity, 0)
    v = velocity[3:] + np.cross(velocity[:3], data.xpos[body] - data.xipos[chassis])
    return heading[:2] / np.linalg.norm(heading[:2]), v[:2]


def _contact_forces(physics):
    """Per wheel (`WHEELS` order): the floor contact's world force (3,), summed over its contacts."""
    model, data = physics.model.ptr, physics.data.ptr
    geoms = [model.geom(f"tyre_{w}").id for w in WHEELS]
    total, force = np.zeros((4, 3)), np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        geom = contact.geom2 if contact.geom2 in geoms else contact.geom1
        if geom not in geoms:
            continue
        mujoco.mj_contactForce(model, data, i, force)
        world = contact.frame.reshape(3, 3).T @ force[:3]
        total[geoms.index(geom)] += world if contact.geom2 == geom else -world
    return total


def slide_forces(sideslip, tyre="slip", xml=None, speed=3.0, settle=0.3, duration=0.4, slip_floor=0.05):
    """A tyre rig: the chassis held at `speed` with its velocity `sideslip` rad left of its heading and no yaw
    (reset after every physics step; heave, roll and pitch free, so the loads transfer), φ = 0, the motor at
    zero current, the wheels free to spin. From `settle` s to `duration` s, at each physics step and wheel
    sliding faster than `slip_floor` m/s: the knuckle's slip angle α, F_z and the horizontal contact force against
    `tyre_law`. Returns the worst |F/F_law − 1| and the worst angle (°) between the force and the knuckle's
    negative slip velocity (Pacejka's (V_x − Ω·R, V_y) in the knuckle's frame; on the slip car the wheel rolls
    along its hinge's angle α_h, so its rolling speed along the knuckle is ω·R·cos α_h), with the per-step arrays."""
    dt = float(compiled(tyre, xml).opt.timestep)
    steps = int(round(duration / dt))
    env = drive_env(tyre, xml, (steps + 0.5) * dt, control_timestep=dt)
    env.reset()
    physics = env.physics
    coast_physics(physics)
    data = physics.data
    hinges = [int(physics.model.jnt_qposadr[h]) for h in _slip_hinges(physics.model)]
    held = speed * math.cos(sideslip), speed * math.sin(sideslip)
    data.qvel[0:2] = held
    for dof in _spin_dofs(physics):  # rolling along the wheel at the speed's component along it
        data.qvel[dof] = speed * math.cos(sideslip) / CAR.wheel_radius
    mujoco.mj_forward(physics.model.ptr, data.ptr)
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("error", pgmj_base.PhysicsBlowupWarning)
        for k in range(steps):
            env.step((0.0, 0.0))
            if (k + 1) * dt >= settle - 1e-12:
                forces = _contact_forces(physics)
                spin = data.qvel[_spin_dofs(physics)] * np.cos(data.qpos[hinges]) if hinges else data.qvel[_spin_dofs(physics)]
                for j, w in enumerate(WHEELS):
                    heading, v = _knuckle(physics, w)
                    lateral = np.array((-heading[1], heading[0]))
                    v_long, v_lat = float(v @ heading), float(v @ lateral)
                    slip = np.array((v_long - spin[j] * CAR.wheel_radius, v_lat))  # along (heading, lateral)
                    f = forces[j]
                    rows.append((j, math.atan2(v_lat, abs(v_long)), f[2], np.array((f[:2] @ heading, f[:2] @ lateral)),
                                 slip))
            data.qvel[0:2] = held
            data.qvel[5] = 0.0
    keep = [r for r in rows if r[2] > 0.5 and float(np.hypot(*r[4])) > slip_floor]
    if not keep:
        return {"sideslip": sideslip, "magnitude_error": math.inf, "direction_error": math.inf}
    index = np.array([r[0] for r in keep])
    alpha = np.array([r[1] for r in keep])
    load = np.array([r[2] for r in keep])
    force = np.array([float(np.hypot(*r[3])) for r in keep])
    law = np.array([tyre_law(tyre, z, a, j) for j, z, a in zip(index, load, alpha)])
    angle = np.array([math.degrees(abs(math.atan2(r[3][0] * -r[4][1] + r[3][1] * r[4][0], -(r[3] @ r[4]))))
                      for r in keep])
    return {"sideslip": sideslip, "wheel": index, "alpha": alpha, "load": load, "force": force, "law": law,
            "angle": angle, "magnitude_error": float(np.max(np.abs(force / law - 1))),
            "direction_error": float(np.max(angle))}


# --- reverse ------------------------------------------------------------------------

def reverse(tyre="slip", xml=None, speed=-1.0, steer=0.2, duration=3.0, window=1.0):
    """Reversing at `speed` with φ = `steer` (a = 0): the mean yaw rate over the last `window` s against the
    kinematic s·tan φ/L, and the slip hinges' largest |angle| over the run against their stops."""
    steps = int(round(duration / DT))
    env = drive_env(tyre, xml, (steps + 0.5) * DT, initial_speed=speed, initial_steer=steer)
    model = env.physics.model
    hinges = _slip_hinges(model)
    qpos = [int(model.jnt_qposadr[h]) for h in hinges]
    stops = [float(model.jnt_range[h][1]) for h in hinges]
    yaw, angle = [], []

    def record(physics):
        yaw.append(physics.yaw_rate())
        angle.append(np.abs(physics.data.qpos[qpos]).max() if qpos else 0.0)

    _run(env, [(0.0, steer)] * steps, record)
    keep = int(round(window / DT))
    kinematic = speed * math.tan(steer) / CAR.wheelbase
    return {"yaw_rate": float(np.mean(yaw[-keep:])), "kinematic": kinematic,
            "yaw_error": float(np.mean(yaw[-keep:]) / kinematic - 1),
            "hinge_max": float(max(angle)), "hinge_stop": min(stops) if stops else math.inf}


# --- top speed --------------------------------------------------------------------

def top_speed_hinges(tyre="slip", xml=None, speed=None, pulse=0.02, pulse_time=0.05, duration=2.0, window=1.0):
    """At `speed` (default the car's top speed, ``speed_cap``), a steering pulse of `pulse` rad for `pulse_time` s, then φ = 0:
    the slip hinges' largest half peak-to-peak angle (°) over the last `window` s (0 on the rigid car, which
    has none), and the chassis yaw rate's (rad/s)."""
    speed = CAR.speed_cap if speed is None else speed
    dt = float(compiled(tyre, xml).opt.timestep)
    steps = int(round(duration / dt))
    env = drive_env(tyre, xml, (steps + 0.5) * dt, initial_speed=speed, control_timestep=dt)
    model = env.physics.model
    hinges = _slip_hinges(model)
    qpos = [int(model.jnt_qposadr[h]) for h in hinges]
    angles, yaw = [], []

    def record(physics):
        angles.append(physics.data.qpos[qpos].copy())
        yaw.append(physics.yaw_rate())

    pulse_steps = int(round(pulse_time / dt))
    _run(env, [(0.0, pulse if k < pulse_steps else 0.0) for k in range(steps)], record)
    keep = int(round(window / dt))
    late = np.array(angles[-keep:])
    amplitude = float(np.degrees(np.max(late.max(axis=0) - late.min(axis=0)) / 2)) if qpos else 0.0
    late_yaw = np.array(yaw[-keep:])
    return {"hinge_amplitude": amplitude, "yaw_amplitude": float((late_yaw.max() - late_yaw.min()) / 2),
            "speed": speed}


MU_G = CAR.mu * G


# --- the goals of `pgmj validate car` (issue 29) ------------------------------------

BRAKING_COMMANDS = (2.0, 4.0, 6.0, 8.0, CAR.accel_max)  # m/s²: the stopping distance is judged at each
SLIDE_ANGLES = (5.0, 10.0, 15.0, 20.0, 35.0)            # °: the tyre rig's sideslips
FRICTION_CEILING = 1.02                                  # a deceleration above 1.02·min(a_max, μg) is not the tyres'


def braking_limit(mu=CAR.mu):
    """min(a_max, μ·g) (m/s²): the most the car can brake, by its command or its tyres."""
    return min(CAR.accel_max, mu * G)


def goals(tyre):
    """`pgmj.checks.goals.Goal`s of `tyre` for the racing section (keys ``<tyre>.racing_*``)."""
    rows = [
        ("launch_rim_speed", "launch at full throttle from rest, every wheel's rim speed / the car's after 0.3 s",
         "<=", 1.3, "×"),
        ("launch_wheel_energy", "launch, the wheels' rotational energy / the car's translational energy", "<=", 10.0, "%"),
        ("braking_decel_low", "braking at a_max from 7 m/s, mean deceleration 6.5 → 0.5 m/s / min(a_max, μg)",
         ">=", 0.95, ""),
        ("braking_decel_high", "braking, not above the command or the friction limit", "<=", FRICTION_CEILING, ""),
        ("braking_distance", "stops at a = 2, 4, 6, 8, a_max from 7 m/s, worst |distance / (v²/2a) − 1|", "<=", 5.0, "%"),
        ("stopped_drift", "stopped by braking, then a = 0 for 5 s: largest distance moved", "<=", 0.05, "m"),
        ("straight_braking_heading", "a_max from the top speed (speed_cap), φ = 0: largest heading change", "<=", 2.0, "°"),
    ]
    if tyre == "slip":  # a slip tyre: the saturating single track is its reference (the same tyre law, drag included)
        rows += [
            ("coast_loss", "coast (zero motor current) in a φ = 0.2 circle from 3 m/s, 3 s: |speed lost / the "
             "saturating single track's − 1|", "<=", 10.0, "%"),
            ("skid_plateau_vs_single_track", "skid pad plateau / the single track's measured the same way, "
             "|ratio − 1|", "<=", 3.0, "%"),
            ("skid_plateau_band", "skid pad plateau below 0.95 μg (issue 29's band 0.85–0.95)", "<=", 0.95, "μg")]
    else:  # no slip below the limit: the kinematic bicycle, and at the limit Coulomb's full-lock figure of its drive
        rows += [
            ("coast_loss", "coast (zero motor current) in a φ = 0.2 circle from 3 m/s, 3 s: speed lost (the "
             "kinematic bicycle's reference: 0; a car that rolls without slip dissipates nothing), |loss|", "<=", 2.0, "%"),
            ("skid_plateau_vs_coulomb_low", "skid pad plateau / the four-wheel-drive Coulomb full-lock limit "
             "(pgmj.reference.limit, 0.975 μg)", ">=", 0.95, ""),
            ("skid_plateau_vs_coulomb_high", "skid pad plateau / the four-wheel-drive Coulomb full-lock limit",
             "<=", 1.0, "")]
    rows += [
        ("slide_force_magnitude", "tyre rig at 5–35° sideslip, each wheel's force, worst |F / tyre law − 1|",
         "<=", 5.0, "%"),
        ("slide_force_direction", "tyre rig, worst angle from the knuckle's negative slip velocity", "<=", 2.0, "°"),
        ("reverse_yaw_error", "reversing at −1 m/s, φ = ±0.2: worst |yaw rate / (s·tan φ/L) − 1|", "<=", 5.0, "%"),
        ("top_speed_yaw", "at the top speed after a 0.02 rad steering pulse, yaw-rate oscillation in the last 1 s",
         "<=", 0.005, "rad/s"),
    ]
    if tyre == "slip":
        rows += [("reverse_hinges", "reversing, the slip hinges' largest |angle| / their stop (inside them)", "<=", 0.99, ""),
                 ("top_speed_hinges", "at the top speed, the slip hinges' oscillation in the last 1 s", "<=", 0.05, "°")]
    return tuple(Goal(f"{tyre}.racing_{k}", f"{tyre}: {d}", s, lim, u) for k, d, s, lim, u in rows)


def section(tyre, pad, reference_plateau, xml=None, mu=CAR.mu):
    """Runs issue 29's measurements on `tyre`, prints them, and returns their figures (keys of `goals`). `pad` is
    `car_measure.skid_pad`'s run and `reference_plateau` the single track's plateau (m/s²) measured the same way."""
    mu_g, most = mu * G, braking_limit(mu)
    f = {}
    run = launch(tyre, xml)
    f["launch_rim_speed"], f["launch_wheel_energy"] = run["rim_ratio"], 100 * run["energy_ratio"]
    print(f"Launch, a = {CAR.accel_max} m/s² from rest: worst rim/road speed after 0.3 s {run['rim_ratio']:.3f}; "
          f"wheels' energy {100 * run['energy_ratio']:.1f} % of the car's; after 1 s the car does "
          f"{run['speed'][-1]:.2f} m/s, the wheels hold {run['wheel_energy'][-1]:.1f} J against "
          f"{run['car_energy'][-1]:.1f} J\n")
    stops = [braking(a, tyre, xml) for a in BRAKING_COMMANDS]
    hardest = stops[-1]
    f["braking_decel_low"] = f["braking_decel_high"] = hardest["mean_decel"] / most
    f["braking_distance"] = 100 * max(abs(b["distance_ratio"] - 1) for b in stops)
    f["stopped_drift"] = max(b["drift"] for b in stops)
    print(f"Braking from 7 m/s (min(a_max, μg) = {most:.2f} m/s²), then a = 0 for 5 s:")
    for b in stops:
        print(f"  a = {b['decel']:5.2f}: mean decel 6.5→0.5 m/s {b['mean_decel']:.3f} m/s², distance "
              f"{b['distance']:.3f} m = {b['distance_ratio']:.3f} × v²/2a, stopped car moved {100 * b['drift']:.2f} cm")
    straight = straight_braking(tyre, xml)
    f["straight_braking_heading"] = straight["heading_change"]
    print(f"Straight braking at a_max from {CAR.speed_cap:g} m/s (the car's top speed): heading change "
          f"{straight['heading_change']:.3f}°, stopped in {straight['stop_time']:.2f} s\n")
    c = coast(tyre, xml)
    f["coast_loss"] = 100 * (abs(c["loss"] / c["single_track_loss"] - 1) if tyre == "slip" else abs(c["loss"]))
    print(f"Coast, zero motor current, φ = 0.2 from 3 m/s for 3 s: the car loses {100 * c['loss']:.1f} % of its "
          f"speed; the saturating single track (drive off) {100 * c['single_track_loss']:.1f} %; the kinematic "
          f"bicycle 0 %\n")
    coulomb = min(limit.full_lock_coulomb_limit_four_wheel(CAR))
    if tyre == "slip":
        f["skid_plateau_vs_single_track"] = 100 * abs(pad["plateau"] / reference_plateau - 1)
        f["skid_plateau_band"] = pad["plateau"] / mu_g
    else:
        f["skid_plateau_vs_coulomb_low"] = f["skid_plateau_vs_coulomb_high"] = pad["plateau"] / mu_g / coulomb
    print(f"Skid pad plateau {pad['plateau'] / mu_g:.3f} μg; the single track's, measured the same way, "
          f"{reference_plateau / mu_g:.3f} μg; the Coulomb full-lock limit with the drive on both axles "
          f"{coulomb:.3f} μg (judges the {'rigid' if tyre == 'rigid' else 'slip'} car: "
          f"{'no slip below the limit' if tyre == 'rigid' else 'the single track, the same tyre law'})\n")
    rig = [slide_forces(math.radians(b), tyre, xml) for b in SLIDE_ANGLES]
    f["slide_force_magnitude"] = 100 * max(r["magnitude_error"] for r in rig)
    f["slide_force_direction"] = max(r["direction_error"] for r in rig)
    print("Tyre rig (chassis held at a sideslip, 3 m/s, wheels free): each wheel's force against the tyre law")
    for b, r in zip(SLIDE_ANGLES, rig):
        print(f"  β = {b:4.1f}°: worst |F/F_law − 1| {100 * r['magnitude_error']:.2f} %, worst direction "
              f"{r['direction_error']:.2f}°")
    back = [reverse(tyre, xml, steer=s) for s in (0.2, -0.2)]
    f["reverse_yaw_error"] = 100 * max(abs(r["yaw_error"]) for r in back)
    print("\nReverse at −1 m/s: yaw rate against s·tan φ/L = {:.4f} rad/s: ".format(back[0]["kinematic"])
          + ", ".join(f"φ = {s:+.1f}: {r['yaw_rate']:+.4f} ({100 * r['yaw_error']:+.1f} %)"
                      for s, r in zip((0.2, -0.2), back)))
    top = top_speed_hinges(tyre, xml)
    f["top_speed_yaw"] = top["yaw_amplitude"]
    if tyre == "slip":
        f["reverse_hinges"] = max(r["hinge_max"] / r["hinge_stop"] for r in back)
        f["top_speed_hinges"] = top["hinge_amplitude"]
        print(f"  slip hinges up to {max(r['hinge_max'] for r in back):.3f} rad (stops ±{back[0]['hinge_stop']:g})")
    print(f"Top speed {top['speed']:g} m/s, a 0.02 rad pulse of 0.05 s: in the last 1 s the slip hinges swing "
          f"±{top['hinge_amplitude']:.4f}°, the yaw rate ±{top['yaw_amplitude']:.5f} rad/s\n")
    return {f"{tyre}.racing_{k}": v for k, v in f.items()}
