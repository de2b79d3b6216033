"""Sliding against two references (issue 29, item 6): braking in a turn, power oversteer, a held drift.

The MuJoCo car (both tyres, the public ``f1tenth/drive`` task), pgmj's saturating single track (ST,
`pgmj.reference.single_track`, linear law) and CommonRoad's single-track drift model (STD, `pgmj.reference.drift`,
wheel dynamics) are driven by one driver, a function of the time and of what the car reads (speed, yaw rate,
rear sideslip), through the same drive: the car's `servo_references` (the steering-rate limit, the speed
reference) in front of each. ST keeps its own speed servo (ṡ_ref = a on the rear axle); STD takes the car's (the
feed-forward and the VESC loop on the wheels' mean rim speed, `drift.drive_input`). All start on the kinematic
circle of the manoeuvre's φ at its speed and hold a = 0 for `SETTLE` s.

- `braking_in_turn`: a circle at 4 m/s, φ = 0.11 (0.52·μ·g), then a = −a_max with φ held: the mean deceleration
  from 3.5 to 1 m/s, and the heading turned from the brake's start to 1 m/s against the kinematic bicycle's
  (the yaw the car keeps while braking: above 1 it tucks in, below it ploughs).
- `power_oversteer`: a circle at 3 m/s, φ = 0.2 (0.54·μ·g), then a = 6 m/s² (`OVERSTEER_ACCEL`: the most the
  friction circle leaves there, within a margin) for 0.5 s with φ held: the rear sideslip's growth over the 0.5 s
  and the yaw rate after it; at 2, 4 m/s² and full throttle printed beside it.
- `held_drift`: from the 3 m/s, φ = 0.2 circle, the driver that holds ST at β_r = −25° (`drift_driver`: an LQR
  designed on ST's drift equilibrium at 3.5 m/s, with integral action on β_r) for 2 s: the mean β_r, φ, yaw rate
  and speed over the last second. STD, with the car's drive, has no steady drift at β_r = 20–35° (docs/REFERENCE.md)
  and neither car holds one under this driver: the figures say how far each gets.

`measure` gives each manoeuvre's figures per model; `goals` judges the car against the manoeuvre's judging
reference (`JUDGE`) in a band at least as wide as the references' own spread.
"""

import functools
import math
import warnings

import numpy as np
from scipy import linalg, optimize

from pgmj.checks.car_measure import CAR, DT, G, drive_env, print_table as _table, rear_sideslip as car_rear_sideslip
from pgmj.checks.goals import Goal
from pgmj.reference import drift, single_track
from pgmj.reference.rk4 import rk4_step
from pgmj.tasks import base as pgmj_base
from pgmj.tasks.f1tenth import servo_references

MODELS = ("STD", "ST", "slip", "rigid")
REFERENCES = ("STD", "ST")
SETTLE = 1.0  # s of a = 0 on the circle before each manoeuvre


# --- running a model under a driver ----------------------------------------------

def _st_run(driver, speed, steer, duration):
    state = single_track.from_rear_axle(np.array((0.0, 0.0, 0.0, speed)), steer, CAR)
    sub = int(round(DT / CAR.timestep))
    accel_x, steer_ref, speed_ref = 0.0, steer, speed
    rows = []
    for k in range(int(round(duration / DT)) + 1):
        obs = {"time": k * DT, "speed": float(state[3]), "yaw_rate": float(state[5]),
               "rear_sideslip": float(single_track.rear_sideslip(state, CAR)), "heading": float(state[2]),
               "xy": (float(state[0]), float(state[1]))}
        rows.append(obs)
        if k * DT >= duration - 1e-9:
            break
        a, phi = driver(obs)
        steer_ref, motor, _, speed_ref = servo_references(speed_ref, steer_ref, a, phi, DT)
        for _ in range(sub):
            d = single_track.derivative(state, motor, steer_ref, CAR, "linear", accel_x)
            new = rk4_step(lambda s: single_track.derivative(s, motor, steer_ref, CAR, "linear", accel_x),
                           state, CAR.timestep, k1=d)
            accel_x = d[3] - state[4] * state[5]
            state = new
        if not np.all(np.isfinite(state)):
            raise FloatingPointError("the single track left the finite")
    return rows


def _std_run(driver, speed, steer, duration):
    q = drift.parameters(CAR)
    state = drift.from_single_track(single_track.from_rear_axle(np.array((0.0, 0.0, 0.0, speed)), steer, CAR),
                                    CAR, steer)
    steer_ref, speed_ref = steer, speed
    rows = []
    for k in range(int(round(duration / DT)) + 1):
        vx, _ = drift.body_velocity(state)
        obs = {"time": k * DT, "speed": vx, "yaw_rate": float(state[5]),
               "rear_sideslip": drift.rear_sideslip(state, CAR), "heading": float(state[4]),
               "xy": (float(state[0]), float(state[1])), "wheel_speed": drift.wheel_speed(state, CAR)}
        rows.append(obs)
        if k * DT >= duration - 1e-9:
            break
        a, phi = driver(obs)
        steer_ref, motor, mid, speed_ref = servo_references(speed_ref, steer_ref, a, phi, DT, speed=vx)
        state = drift.simulate_step(state, steer_ref, motor, mid, DT, q, CAR)
    return rows


def _car_run(tyre, driver, speed, steer, duration, xml=None):
    steps = int(round(duration / DT))
    env = drive_env(tyre, xml, (steps + 0.5) * DT, initial_speed=speed, initial_steer=steer)
    env.reset()
    physics = env.physics
    rows = []
    with warnings.catch_warnings():
        warnings.simplefilter("error", pgmj_base.PhysicsBlowupWarning)
        for k in range(steps + 1):
            pose = physics.rear_axle_pose()
            obs = {"time": k * DT, "speed": physics.speed(), "yaw_rate": physics.yaw_rate(),
                   "rear_sideslip": car_rear_sideslip(physics), "heading": float(pose[2]),
                   "xy": (float(pose[0]), float(pose[1]))}
            rows.append(obs)
            if k == steps:
                break
            env.step(driver(obs))
    return rows


def run(model, driver, speed, steer, duration, xml=None):
    """`model` (one of `MODELS`; the car's on the MJCF text `xml` if given) from the kinematic circle of φ = `steer` at `speed`, driven by driver(obs) → (a, φ)
    each control step for `duration` s. Returns a dict of arrays: time, speed, yaw_rate, rear_sideslip, heading
    (unwrapped), xy."""
    if model == "ST":
        rows = _st_run(driver, speed, steer, duration)
    elif model == "STD":
        rows = _std_run(driver, speed, steer, duration)
    elif model in ("slip", "rigid"):
        rows = _car_run(model, driver, speed, steer, duration, xml)
    else:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    out = {key: np.array([r[key] for r in rows]) for key in ("time", "speed", "yaw_rate", "rear_sideslip", "heading")}
    out["heading"] = np.unwrap(out["heading"])
    out["xy"] = np.array([r["xy"] for r in rows])
    return out


# --- the manoeuvres ------------------------------------------------------------


BRAKE_SPEED, BRAKE_STEER = 4.0, 0.11    # m/s, rad: a_y = s²·tan φ/L = 0.52·μ·g on the kinematic circle
OVERSTEER_SPEED, OVERSTEER_STEER = 3.0, 0.2  # 0.54·μ·g
OVERSTEER_TIME = 0.5                     # s of throttle
# The judged throttle: 6 m/s², under the 8.7 m/s² the friction circle leaves at the circle's 0.54·μ·g
# (μg·√(1 − 0.54²)). Full throttle (a_max 9.51) asks for more; there the car's open differentials let the unloaded
# inner rear wheel spin, which a single track (one wheel an axle, no lateral load transfer) cannot show, so no
# reference here can judge it: it is printed beside the judged one (`THROTTLE_SWEEP`), not judged.
OVERSTEER_ACCEL = 6.0
THROTTLE_SWEEP = (2.0, 4.0, CAR.accel_max)  # m/s²: power oversteer's other throttles, printed beside it
DRIFT_SIDESLIP = math.radians(-25.0)     # the held drift's rear sideslip (a left-hand drift: β_r < 0)
DRIFT_SPEED = 3.5                        # m/s: the held drift's v_x
DRIFT_HOLD, DRIFT_WINDOW = 2.0, 1.0      # s of the drift driver; the figures are the last window's means


def _crossing(time, speed, level, i):
    """The time the speed falls to `level`, interpolated within the step before index i (the first at or below)."""
    return float(np.interp(level, [speed[i], speed[i - 1]], [time[i], time[i - 1]]))


def braking_in_turn(model, xml=None):
    """A 4 m/s, φ = 0.11 circle, then a = −a_max with φ held: {decel: mean deceleration 3.5 → 1 m/s (m/s²),
    yaw_ratio: heading turned from the brake's start to 1 m/s / the kinematic bicycle's (s²−1)/(2·a_max)·tan φ/L,
    peak_sideslip: largest |β_r| meanwhile (°)}."""
    def driver(obs):
        return (0.0 if obs["time"] < SETTLE - 1e-9 else -CAR.accel_max, BRAKE_STEER)
    r = run(model, driver, BRAKE_SPEED, BRAKE_STEER, SETTLE + 2.0, xml)
    t, s = r["time"], r["speed"]
    start = int(round(SETTLE / DT))
    below = np.nonzero(s[start:] <= 1.0)[0]
    if not len(below):
        return {"decel": math.nan, "yaw_ratio": math.nan, "peak_sideslip": math.nan}
    hi, lo = start + int(np.nonzero(s[start:] <= 3.5)[0][0]), start + int(below[0])
    t_hi, t_lo = _crossing(t, s, 3.5, hi), _crossing(t, s, 1.0, lo)
    kinematic = (BRAKE_SPEED ** 2 - 1.0) / (2 * CAR.accel_max) * math.tan(BRAKE_STEER) / CAR.wheelbase
    turned = float(np.interp(t_lo, t, r["heading"]) - r["heading"][start])
    return {"decel": 2.5 / (t_lo - t_hi), "yaw_ratio": turned / kinematic,
            "peak_sideslip": math.degrees(float(np.max(np.abs(r["rear_sideslip"][start:lo + 1]))))}


def power_oversteer(model, xml=None, accel=None):
    """A 3 m/s, φ = 0.2 circle, then a = `accel` (default `OVERSTEER_ACCEL`) for 0.5 s with φ held: {sideslip: β_r at the end (°),
    sideslip_growth: β_r at the end less at the throttle's start (°; the rear sliding out), yaw_gain:
    the yaw rate at the end / at the throttle's start, speed: v_x at the end (m/s)}."""
    accel = OVERSTEER_ACCEL if accel is None else accel

    def driver(obs):
        return (0.0 if obs["time"] < SETTLE - 1e-9 else accel, OVERSTEER_STEER)
    r = run(model, driver, OVERSTEER_SPEED, OVERSTEER_STEER, SETTLE + OVERSTEER_TIME, xml)
    start = int(round(SETTLE / DT))
    beta = np.degrees(r["rear_sideslip"])
    return {"sideslip": float(beta[-1]), "sideslip_growth": float(beta[-1] - beta[start]),
            "yaw_gain": float(r["yaw_rate"][-1] / r["yaw_rate"][start]), "speed": float(r["speed"][-1])}


def _st_rates(x, u):
    """ST's (v̇_x, v̇_y, ṙ, ṡ_ref) at body state x = (v_x, v_y, r, s_ref) and inputs u = (δ, a), no load transfer."""
    vx, vy, r, s = x
    return single_track.derivative(np.array((0.0, 0.0, 0.0, vx, vy, r, s)), u[1], u[0], CAR, "linear", 0.0)[3:7]


def _drift_sideslip_row(vx, vy, r):
    """∂β_r/∂(v_x, v_y, r, s_ref) at a state."""
    w = vy - CAR.lr * r
    n = vx ** 2 + w ** 2
    return np.array((-w / n, vx / n, -CAR.lr * vx / n, 0.0))


@functools.lru_cache(maxsize=1)
def drift_design():
    """The held drift's driver, designed on ST: its equilibrium at v_x = `DRIFT_SPEED`, β_r = `DRIFT_SIDESLIP`
    (a = 0; unknowns v_y, r, δ, s_ref: the rear saturated by the speed servo's force) and a discrete LQR at the
    control step on the linearised (v_x, v_y, r, s_ref) with the integral of β_r's error (Q = diag(1, 1, 1, 1,
    100), R = diag(10, 1) on (δ, a)). Returns (state x_e, inputs u_e, gain K)."""
    def residual(z):
        vy, r, delta, s = z
        return [*_st_rates((DRIFT_SPEED, vy, r, s), (delta, 0.0))[:3],
                math.atan2(vy - CAR.lr * r, DRIFT_SPEED) - DRIFT_SIDESLIP]
    z, _, ok, message = optimize.fsolve(residual, (-1.0, 2.5, 0.0, DRIFT_SPEED + 0.05), full_output=True)
    if ok != 1:
        raise RuntimeError(f"the single track has no drift equilibrium at β_r = {math.degrees(DRIFT_SIDESLIP):g}°: "
                           f"{message}")
    xe, ue, eps = np.array((DRIFT_SPEED, z[0], z[1], z[3])), np.array((z[2], 0.0)), 1e-6
    a = np.array([(_st_rates(xe + eps * e, ue) - _st_rates(xe - eps * e, ue)) / (2 * eps) for e in np.eye(4)]).T
    b = np.array([(_st_rates(xe, ue + eps * e) - _st_rates(xe, ue - eps * e)) / (2 * eps) for e in np.eye(2)]).T
    a = np.block([[a, np.zeros((4, 1))], [_drift_sideslip_row(*xe[:3])[None, :], np.zeros((1, 1))]])
    b = np.vstack([b, np.zeros((1, 2))])
    m = linalg.expm(np.block([[a, b], [np.zeros((2, 7))]]) * DT)
    ad, bd = m[:5, :5], m[:5, 5:]
    q, r = np.diag((1.0, 1.0, 1.0, 1.0, 100.0)), np.diag((10.0, 1.0))
    p = linalg.solve_discrete_are(ad, bd, q, r)
    return xe, ue, np.linalg.solve(r + bd.T @ p @ bd, bd.T @ p @ ad)


def drift_driver():
    """A fresh driver for `held_drift`: a = 0, φ = 0.2 on the circle for `SETTLE` s, then the LQR of `drift_design`
    on what the car reads (v_x, v_y = v_x·tan β_r + l_r·r, r), its own integral of a as s_ref and its integral of
    β_r − β*; (a, φ) clipped to ±a_max, ±φ_max. Returns driver(obs) → (a, φ), which also lists its φ in
    ``driver.steers``."""
    xe, ue, gain = drift_design()
    memory = {"speed_ref": None, "integral": 0.0}
    steers = []

    def driver(obs):
        if memory["speed_ref"] is None:
            memory["speed_ref"] = obs["speed"]
        if obs["time"] < SETTLE - 1e-9:
            a, phi = 0.0, OVERSTEER_STEER
        else:
            vx, r = obs["speed"], obs["yaw_rate"]
            memory["integral"] += (obs["rear_sideslip"] - DRIFT_SIDESLIP) * DT
            x = np.array((vx, vx * math.tan(obs["rear_sideslip"]) + CAR.lr * r, r, memory["speed_ref"]))
            phi, a = ue - gain @ np.append(x - xe, memory["integral"])
        a = float(np.clip(a, -CAR.accel_max, CAR.accel_max))
        phi = float(np.clip(phi, -CAR.steer_max, CAR.steer_max))
        memory["speed_ref"] += a * DT
        steers.append(phi)
        return a, phi
    driver.steers = steers
    return driver


def held_drift(model, xml=None):
    """From the 3 m/s, φ = 0.2 circle, `drift_driver` for `DRIFT_HOLD` s: the last `DRIFT_WINDOW` s's {sideslip:
    mean β_r (°), sideslip_swing: its peak-to-peak (°), steer: mean φ (rad), yaw_rate (rad/s), speed: v_x (m/s)}."""
    driver = drift_driver()
    duration = SETTLE + DRIFT_HOLD
    r = run(model, driver, OVERSTEER_SPEED, OVERSTEER_STEER, duration, xml)
    late = r["time"] >= duration - DRIFT_WINDOW - 1e-9
    return {"sideslip": math.degrees(float(np.mean(r["rear_sideslip"][late]))),
            "sideslip_swing": math.degrees(float(np.ptp(r["rear_sideslip"][late]))),
            "steer": float(np.mean(np.array(driver.steers)[late[:-1]])),
            "yaw_rate": float(np.mean(r["yaw_rate"][late])), "speed": float(np.mean(r["speed"][late]))}


MANOEUVRES = {"braking_in_turn": braking_in_turn, "power_oversteer": power_oversteer, "held_drift": held_drift}


def measure(models=MODELS):
    """{manoeuvre: {model: its figures}} for every model in `models`."""
    return {name: {m: f(m) for m in models} for name, f in MANOEUVRES.items()}


# --- the goals of `pgmj validate car` -------------------------------------------------

# manoeuvre -> (the reference that judges it, why)
JUDGE = {
    "braking_in_turn": ("STD", "it has the car's drive (73/27 brake split, speed loop on the rims); ST's fixed 50/50 "
                        "split takes its rear's grip and it spins"),
    "power_oversteer": ("STD", "it has the car's drive (its centre differential's split) and wheel spin; ST's 50/50 "
                        "split gives its front half the drive, and it ploughs (its yaw rate falls further)"),
    "held_drift": ("STD", "it has the car's drive; ST holds β_r = −25° only because its speed servo drives its rear "
                   "axle alone (STD with the drive on the rear has a steady drift at −30°; with the car's split none "
                   "at 20–35° is found)"),
}
# (manoeuvre, figure, what, the band's floor): the band = max(|STD − ST|, floor, 10 % of the judge's |value|)
FIGURES = (
    ("braking_in_turn", "decel", "mean deceleration 3.5 → 1 m/s", 0.5),
    ("braking_in_turn", "yaw_ratio", "heading turned while braking / the kinematic bicycle's", 0.1),
    ("power_oversteer", "sideslip_growth", "β_r's change in 0.5 s (the circle's own sideslip, judged on the "
     "steady circles, taken off)", 2.0),
    ("power_oversteer", "yaw_gain", "yaw rate after 0.5 s / before", 0.1),
    ("held_drift", "sideslip", "mean β_r over the last 1 s", 2.0),
)
BAND_RELATIVE = 0.1
UNITS = {"decel": "m/s²", "yaw_ratio": "", "peak_sideslip": "°", "sideslip": "°", "sideslip_growth": "°", "yaw_gain": "", "speed": "m/s",
         "sideslip_swing": "°", "steer": "rad", "yaw_rate": "rad/s"}
# figures printed and not judged, with why
UNJUDGED = {
    "power_oversteer": "speed (v_x after 0.5 s) is printed, not judged, and so is full throttle (a_max, past the "
                       "friction circle): a single track has one wheel an axle, and at full throttle the car's open "
                       "differentials let its unloaded inner rear wheel spin in the turn (slip car: rim 4.9 m/s at "
                       "3.7 m/s), which the speed servo on the four wheels' mean then brakes",
}
TITLES = {"braking_in_turn": "braking in a turn (4 m/s, φ = 0.11, 0.52·μ·g, then a = −a_max)",
          "power_oversteer": "power oversteer (3 m/s, φ = 0.2, 0.54·μ·g, then a = 6 m/s² for 0.5 s)",
          "held_drift": "held drift (from the 3 m/s, φ = 0.2 circle, 2 s of the LQR driver that holds ST at β_r = −25°)"}


def band(manoeuvre, figure, floor, refs):
    """(the judge's value, the references' spread |STD − ST|, the band max(spread, floor, 10 % of the judge))."""
    judge = refs[manoeuvre][JUDGE[manoeuvre][0]][figure]
    spread = abs(refs[manoeuvre]["STD"][figure] - refs[manoeuvre]["ST"][figure])
    return judge, spread, max(spread, floor, BAND_RELATIVE * abs(judge))


def goals(tyre):
    """Two `Goal`s a figure (keys ``<tyre>.drift_<manoeuvre>_<figure>_low`` and ``_high``): (car − judge)/band
    within ±1."""
    out = []
    for manoeuvre, figure, what, floor in FIGURES:
        judge, why = JUDGE[manoeuvre]
        unit = UNITS[figure]
        text = (f"{tyre}: {manoeuvre.replace('_', ' ')}, {what}: (car − {judge})/band, band = max(|STD − ST|, "
                f"{floor:g}{' ' + unit if unit else ''}, 10 % of {judge}); {judge} judges: {why}")
        key = f"{tyre}.drift_{manoeuvre}_{figure}"
        out += [Goal(f"{key}_low", text, ">=", -1.0), Goal(f"{key}_high", text, "<=", 1.0)]
    return tuple(out)


@functools.lru_cache(maxsize=1)
def reference_figures():
    """`measure` of the two references (deterministic: measured once a process)."""
    return measure(REFERENCES)


@functools.lru_cache(maxsize=1)
def reference_sweep():
    """{a: {reference: `power_oversteer` at throttle a}} for a in `THROTTLE_SWEEP`."""
    return {a: {m: power_oversteer(m, accel=a) for m in REFERENCES} for a in THROTTLE_SWEEP}


def section(tyre, xml=None):
    """Runs the three manoeuvres on `tyre` (on the MJCF text `xml` if given) beside both references, prints a
    table a manoeuvre, and returns the figures of `goals`."""
    refs = reference_figures()
    car = {name: f(tyre, xml) for name, f in MANOEUVRES.items()}
    print("Sliding against two references (issue 29): CommonRoad's STD (wheel dynamics, `pgmj.reference.drift`) and "
          "the saturating single track ST, driven by the same driver through the car's servo references\n")
    out = {}
    for manoeuvre in MANOEUVRES:
        judge, why = JUDGE[manoeuvre]
        print(f"{TITLES[manoeuvre]}: {judge} judges ({why})\n")
        rows = []
        shown = sorted(refs[manoeuvre]["STD"])
        floors = {f: fl for m, f, _, fl in FIGURES if m == manoeuvre}
        for figure in shown:
            std, st, mine = refs[manoeuvre]["STD"][figure], refs[manoeuvre]["ST"][figure], car[manoeuvre][figure]
            if figure in floors:
                value, spread, width = band(manoeuvre, figure, floors[figure], refs)
                score = (mine - value) / width
                out[f"{tyre}.drift_{manoeuvre}_{figure}_low"] = out[f"{tyre}.drift_{manoeuvre}_{figure}_high"] = score
                rows.append((figure, UNITS[figure], f"{std:.3f}", f"{st:.3f}", f"{spread:.3f}",
                             f"{value:.3f} ± {width:.3f}", f"{mine:.3f}", f"{score:+.2f}"))
            else:
                rows.append((figure, UNITS[figure], f"{std:.3f}", f"{st:.3f}", f"{abs(std - st):.3f}", "(printed)", f"{mine:.3f}", ""))
        _table(["figure", "unit", "STD", "ST", "|STD − ST|", f"{judge} ± band", tyre, "(car − judge)/band"], rows)
        print(f"\n{UNJUDGED[manoeuvre]}\n" if manoeuvre in UNJUDGED else "")
        if manoeuvre == "power_oversteer":
            _throttle_sweep(tyre, xml)
    return out


def _throttle_sweep(tyre, xml=None):
    """Prints power oversteer at the throttles of `THROTTLE_SWEEP` (not judged): β_r's growth and v_x after 0.5 s."""
    refs = reference_sweep()
    print("Power oversteer at the other throttles (printed, not judged): β_r's growth (°) / v_x after 0.5 s (m/s)\n")
    rows = []
    for a in THROTTLE_SWEEP:
        car = power_oversteer(tyre, xml, accel=a)
        rows.append((f"{a:g}", *(f"{f['sideslip_growth']:+.2f} / {f['speed']:.2f}" for f in (*refs[a].values(), car))))
    _table(["a m/s²", *REFERENCES, tyre], rows)
    print()
