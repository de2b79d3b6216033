"""The MJCF F1TENTH car against the kinematic bicycle (KS) and the dynamic single-track model (ST).

    pgmj validate car [--tyre slip|rigid|both] [--out reports/car] [--quick] [--fuzz-steps 100000] [--seed 0]

Each tyre has its goals in `GOALS` (keys ``rigid.*`` and ``slip.*``); the check prints every goal
with its measured figure and PASS or FAIL (`pgmj.checks.goals`) and exits 1 if any fails.

- rigid (Coulomb contacts, no cornering stiffness): the kinematic bicycle up to the friction
  limit. Steady circles: radius vs L/tan φ and yaw rate vs s·tan φ/L where a_y ≤ 2 m/s²;
  manoeuvres: KS path and heading where peak a_y ≤ 2 m/s².
- slip (cornering stiffness C_α = μ·C_S·F_z): f1tenth_gym's ST model in its linear range.
  Steady circles with ST's steady-state a_y ≤ 4 m/s² and φ ≤ 0.25 rad: yaw rate vs
  `bicycle.steady_state_yaw_rate`, rear sideslip vs `bicycle.steady_state_rear_sideslip`;
  the understeer gradient from a steer sweep at 3 m/s, against `pgmj.reference.single_track`'s measured the
  same way (0.0316 rad/g with exact steering geometry; the small-angle formula's 0.0273 is 15 % below what
  this sweep measures); transients (`car_measure.TRANSIENTS`, the controller at every physics step) vs an
  ST integration, path (RMS per metre) and heading, and the yaw-rate 10–90 % rise time of the step steers.
  Past the linear range (`pgmj.checks.car_limit`), against the single track with saturating tyres: a step
  steer to 0.6·μg (path, heading), the speed where the skid pad's first axle saturates (and which), the handling
  diagram (handling_slip.png), and each wheel's cornering stiffness against μ·C_S·F_z at three loads.
- Both, at the friction limit (issue 21), every goal able to fail both ways: the skid pad (full lock,
  speed rising 0.25 m/s², the controller at every physics step): the plateau, the highest lateral
  acceleration held over a 1 s window (breakaway), between 0.85 and 1.02·μg (the full-lock Coulomb
  limit, `pgmj.reference.limit`, printed beside it), four wheels down in ≥ 99.9 % of the steps before
  breakaway, the chassis never past 15°; the car slides out, upright, if its path radius R then leaves the
  full-lock circle ρ = L/tan φ (both: the front slides wide, the drive on four wheels since issue 29; before,
  the slip car's rear, which carried the speed servo's force, let go and the car spun). Load transfer in steady
  circles to 0.8·μg and at ±5 m/s² against the rigid body's,
  four wheels down there and in the step steer; the tilt table (slides at arctan μ ± 2°, upright); the
  steering servo; a fuzz of random actions (reverse at full lock included) and a forward one to 7 m/s at
  full lock both ways, counting non-finite states, blow-ups, steps tilted past 15° and lifted wheels.
  μg is the model's own μ (a copy with μ = 0.8 is judged at 0.8).
- ST is compared only where it is valid: peak a_y ≤ `ST_MAX_AY` (below the friction limit:
  f1tenth_gym's ST has no friction cap) and |φ| ≤ `ST_MAX_STEER` (its small-angle form; at
  0.15 rad tan φ/φ − 1 = 0.75 %). Elsewhere the tables print "—".
- The KS model's limits: its path error (cm/m) against peak a_y/(μg) for both tyres
  (manoeuvres.png, with Polack et al.'s 0.5·μg line), and where it first passes 1 cm/m.

- At racing speed (issue 29, `pgmj.checks.car_racing`, both tyres): launch (rim/road speed, wheel energy),
  braking (deceleration two-sided, stopping distance at five commands, the stopped car's drift), straight
  braking from the top speed, a coast at zero motor current against the single track, the skid-pad plateau
  against the single track's and below 0.95·μg, a tyre rig's per-wheel force against the tyre law, reverse,
  and the hinges at the top speed.
- Sliding against two references (issue 29, `pgmj.checks.car_drift`, both tyres): braking in a turn, power
  oversteer and a held drift, the car beside CommonRoad's STD (wheel dynamics, `pgmj.reference.drift`) and the
  saturating single track, driven alike; each figure judged by one reference (named, with why) in a two-sided
  band at least as wide as the references' own spread, which is printed beside it.

Every figure comes from a run here; the same functions back tests/test_car_*.py.
"""

import math
import pathlib

import numpy as np

from pgmj.reference import limit as friction_limit, vehicle
from pgmj.checks import car_drift, car_limit, car_racing
from pgmj.checks.car_limit import fuzz
from pgmj.checks import car_plots
from pgmj.checks.car_measure import (CAR, DT, G, MANOEUVRES, SERVO_STEPS, TRANSIENTS,  # noqa: F401
                                       TILT_LIMIT, circle_grid, drive_rollout, manoeuvre, manoeuvre_table,
                                       model_friction, print_table,
                                       servo_step, skid_pad, steady_circle, transients,
                                       understeer_sweep)
from pgmj.checks.goals import Goal, exit_status, format_verdicts, judge

KINEMATIC_REGIME_AY = 2.0                      # m/s²: the rigid car's "kinematic regime" (issue 4)
CONSISTENCY_LIMIT_AY = 0.5 * CAR.mu * G        # Polack et al.: ≈ 5.1 m/s²
ST_MAX_AY = 4.0                                # m/s² (≈ 0.4 μg): ST's linear tyre holds below this
ST_MAX_STEER = 0.15                            # rad: ST's small-angle steering holds below this
KS_ERROR_LIMIT = 1.0                           # cm/m: "where the KS error first passes 1 cm/m"
UNDERSTEER_GRADIENT = CAR.understeer_gradient()  # 0.0273 rad/g
COULOMB_LIMIT = min(friction_limit.full_lock_coulomb_limit(CAR))  # μg: 0.90, the rear's (docs/REFERENCE.md)

GRID_SPEEDS = (0.5, 1.0, 2.0, 3.0, 4.0, 6.0)
GRID_STEERS = (0.02, 0.05, 0.1, 0.2, 0.3, CAR.steer_max)
SLIP_GRID_STEERS = (0.02, 0.05, 0.1, 0.15, 0.2, 0.25)
MANOEUVRE_LEVELS = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0)


def _both(key, description, sense, limit, unit=""):
    return tuple(Goal(f"{tyre}.{key}", f"{tyre}: {description}", sense, limit, unit) for tyre in vehicle.TYRES)


GOALS = (
    Goal("rigid.circle_radius_error", "rigid: steady circles, worst |radius / (L/tan φ) − 1| where a_y ≤ 2 m/s²",
         "<=", 0.2, "%"),
    Goal("rigid.circle_yaw_rate_error", "rigid: steady circles, worst |yaw rate / (s·tan φ/L) − 1| where a_y ≤ 2 m/s²",
         "<=", 0.2, "%"),
    Goal("rigid.kinematic_path", "rigid: manoeuvres, worst KS RMS path error where peak a_y ≤ 2 m/s²",
         "<=", 0.5, "cm/m"),
    Goal("rigid.kinematic_heading", "rigid: manoeuvres, worst KS heading error where peak a_y ≤ 2 m/s²",
         "<=", 0.5, "°"),
    Goal("rigid.ks_limit", "rigid: a_y/(μg) where the KS path error first passes 1 cm/m (Polack: 0.5)",
         ">=", 0.5),
    Goal("slip.circle_yaw_rate_vs_st", "slip: steady circles (a_y ≤ 4, φ ≤ 0.25), worst |yaw rate / ST steady state − 1|",
         "<=", 2.0, "%"),
    Goal("slip.circle_rear_sideslip", "slip: steady circles, worst |β_r − ST's| / max(10 % of ST's, 0.1°)",
         "<=", 1.0),
    Goal("slip.understeer_gradient", "slip: understeer gradient (steer sweep at 3 m/s), |K / the single track's "
         "measured the same way (0.0316 rad/g) − 1|", "<=", 10.0, "%"),
    Goal("slip.transient_path", "slip: step and sine steer, worst ST RMS path error where ST is valid",
         "<=", 1.0, "cm/m"),
    Goal("slip.transient_heading", "slip: step and sine steer, worst ST heading error where ST is valid",
         "<=", 1.0, "°"),
    Goal("slip.rise_time", "slip: step steer, worst |yaw-rate 10–90 % rise time / ST's − 1|", "<=", 20.0, "%"),
) + _both("skid_plateau_low", "skid pad plateau (1 s window, at breakaway), not lost grip (Coulomb full "
          "lock: 0.90)", ">=", 0.85, "μg") \
  + _both("skid_plateau_high", "skid pad plateau, not above the friction limit", "<=", friction_limit.FRICTION_CEILING, "μg") \
  + _both("skid_wheels_down", "skid pad up to breakaway, physics steps with four wheels touching", ">=", 99.9, "%") \
  + _both("skid_max_tilt", "skid pad, the chassis's largest tilt (flat ground: it cannot roll)", "<=", TILT_LIMIT, "°") \
  + _both("skid_slide", "skid pad, slides out upright: median |R/(L/tan φ) − 1| of the path from 0.5 s after "
          "breakaway (0 if it tilted past 15°)", ">=", 0.2) \
  + _both("tilt_table_error", "tilt table, |slide angle − arctan μ| (46.4° at the table's μ), upright", "<=", 2.0, "°") \
  + _both("servo_excess", "steering servo, worst settling beyond the rate limit", "<=", 50.0, "ms") \
  + _both("fuzz_non_finite", "fuzz (reverse at full lock included), non-finite states", "==", 0.0) \
  + _both("fuzz_blowups", "fuzz, physics blow-ups", "==", 0.0) \
  + _both("fuzz_tilted", "fuzz, steps with the chassis tilted past 15° (rollovers)", "==", 0.0) \
  + _both("fuzz_forward_tilted", "forward fuzz to 7 m/s, full lock both ways: steps tilted past 15°", "==", 0.0) \
  + _both("circle_wheels_down", "steady circles to 0.8 μg, physics steps with four wheels touching", ">=", 99.9, "%") \
  + _both("limit_step_wheels_down", "step steer to 0.6 μg, physics steps with four wheels touching", ">=", 99.9, "%") \
  + _both("load_transfer_lateral", "steady circles to 0.8 μg, worst |outer wheels' load / (m·g/2 + m·a_y·h/t) − 1|",
          "<=", 10.0, "%") \
  + _both("load_transfer_longitudinal", "±5 m/s², worst |rear axle's load / (m·g·l_f/L + m·a_x·h/L) − 1|",
          "<=", 10.0, "%") \
  + (Goal("slip.cornering_stiffness", "slip: each wheel's F_y/α at three loads, worst |/ (μ·C_S·F_z) − 1|",
          "<=", 10.0, "%"),
     Goal("slip.limit_step_path", "slip: step steer to 0.6 μg vs the single track with saturating tyres, RMS path",
          "<=", 2.0, "cm/m"),
     Goal("slip.limit_step_heading", "slip: step steer to 0.6 μg, worst heading error", "<=", 2.0, "°"),
     Goal("slip.breakaway_speed", "slip: skid pad, |speed where the first axle saturates (front |α_f| > 1/C_Sf, "
          "rear |β_r| > 1/C_Sr) / the single track's − 1| (inf if the axles differ)", "<=", 10.0, "%")) \
  + car_racing.goals("slip") + car_racing.goals("rigid") + car_drift.goals("slip") + car_drift.goals("rigid")


def goals_for(tyre):
    return tuple(g for g in GOALS if g.key.startswith(f"{tyre}."))


def _table(header, rows):
    print_table(header, rows)
    print()


def ks_limit(table, mu_g=CAR.mu * G):
    """The lowest peak a_y/(μg) among the manoeuvres whose KS path error passes KS_ERROR_LIMIT
    (inf when none does)."""
    past = [m.peak_lateral_accel / mu_g for m in table if m.kinematic_cm_per_m > KS_ERROR_LIMIT]
    return min(past, default=math.inf)


def st_valid(m):
    return m.single_track_valid(ST_MAX_AY, ST_MAX_STEER)


def measure_circles(tyre, quick=False, xml=None):
    """The steady-circle figures of `tyre` (and the circles themselves, for the tables)."""
    if tyre == "rigid":
        speeds, steers = ((0.5, 1.0, 2.0, 4.0), (0.05, 0.2, CAR.steer_max)) if quick else (GRID_SPEEDS, GRID_STEERS)
        grid = circle_grid(speeds, steers, tyre, xml)
        regime = [c for c in grid if c.lateral_accel <= KINEMATIC_REGIME_AY]
        return grid, {"rigid.circle_radius_error": 100 * max(abs(c.radius_error) for c in regime),
                      "rigid.circle_yaw_rate_error": 100 * max(abs(c.yaw_rate_error) for c in regime)}
    speeds, steers = ((1.0, 2.0, 4.0), (0.05, 0.1, 0.25)) if quick else (GRID_SPEEDS, SLIP_GRID_STEERS)
    grid = circle_grid(speeds, steers, tyre, xml, max_single_track_ay=ST_MAX_AY)
    return grid, {"slip.circle_yaw_rate_vs_st": 100 * max(abs(c.yaw_rate_error_single_track) for c in grid),
                  "slip.circle_rear_sideslip": max(c.sideslip_allowance_used for c in grid)}


def measure_transients(xml=None, cases=TRANSIENTS):
    runs = transients(cases, "slip", xml)
    valid = [m for m in runs if st_valid(m)]
    steps = [m for m in valid if m.name == "step_steer"]
    return runs, {"slip.transient_path": max(m.single_track_cm_per_m for m in valid),
                  "slip.transient_heading": max(m.single_track_heading_deg for m in valid),
                  "slip.rise_time": 100 * max(abs(m.yaw_rise_time / m.yaw_rise_time_single_track - 1) for m in steps)}


def check(tyre, out=None, quick=False, fuzz_steps=100_000, seed=0, xml=None):
    """Runs the check of one tyre, prints its tables; returns (verdicts, extra figures, manoeuvre table)."""
    mu = model_friction(tyre, xml)  # the goals in units of μg follow the model's own μ
    mu_g = mu * G
    print(f"## Tyre: {tyre} (μ = {mu:g})\n")
    grid, figures = measure_circles(tyre, quick, xml)
    if tyre == "rigid":
        print(f"Steady circles: rear-axle radius vs L/tan φ, yaw rate vs s·tan φ/L (goal where a_y ≤ "
              f"{KINEMATIC_REGIME_AY} m/s²)\n")
        _table(["s m/s", "φ rad", "a_y m/s²", "radius m", "L/tan φ m", "radius err %", "yaw-rate err %"],
               [(c.speed, f"{c.steer:.4f}", f"{c.lateral_accel:.2f}", f"{c.radius:.4f}", f"{c.radius_bicycle:.4f}",
                 f"{100 * c.radius_error:+.4f}", f"{100 * c.yaw_rate_error:+.4f}") for c in grid])
    else:
        print(f"Steady circles where ST's steady-state a_y ≤ {ST_MAX_AY} m/s²: yaw rate vs ST's "
              "r = s·tan φ/(L + K s²/g), rear-axle sideslip β_r vs ST's −sign(r)·(a_y/g)/(μ C_Sr)\n")
        _table(["s m/s", "φ rad", "ST a_y m/s²", "r rad/s", "ST r", "r err %", "β_r °", "ST β_r °", "β allowance used"],
               [(c.speed, f"{c.steer:.4f}", f"{c.single_track_lateral_accel:.2f}", f"{c.yaw_rate:.4f}",
                 f"{c.yaw_rate_single_track:.4f}", f"{100 * c.yaw_rate_error_single_track:+.3f}",
                 f"{math.degrees(c.rear_sideslip):+.3f}", f"{math.degrees(c.rear_sideslip_single_track):+.3f}",
                 f"{c.sideslip_allowance_used:.2f}") for c in grid])
        K, sweep = understeer_sweep(xml=xml)
        K_ref = car_limit.reference_understeer_gradient()
        figures["slip.understeer_gradient"] = 100 * abs(K / K_ref - 1)
        print(f"Understeer gradient from a steer sweep at 3 m/s (φ {sweep[0].steer:.3f}–{sweep[-1].steer:.3f} rad, "
              f"a_y up to {max(c.speed * c.yaw_rate for c in sweep):.2f} m/s²): slope of tan φ − L·r/s against "
              f"s·r/g = {K:.5f} rad/g; the single track measured the same way {K_ref:.5f} (pgmj.reference.single_track, "
              f"exact steering geometry; ST's small-angle formula: {UNDERSTEER_GRADIENT:.5f})\n")
        runs, more = measure_transients(xml)
        figures.update(more)
        print(f"Transients, the controller at every physics step, vs an ST integration (ST valid: peak a_y ≤ {ST_MAX_AY} m/s², "
              f"|φ| ≤ {ST_MAX_STEER} rad)\n")
        _table(["manoeuvre", "s m/s", "φ rad", "peak a_y", "ST cm/m", "ST head °", "rise ms", "ST rise ms", "KS cm/m"],
               [(m.name, m.level, f"{m.max_steer:.2f}", f"{m.peak_lateral_accel:.2f}",
                 f"{m.single_track_cm_per_m:.3f}" if st_valid(m) else "—",
                 f"{m.single_track_heading_deg:.3f}" if st_valid(m) else "—",
                 f"{1e3 * m.yaw_rise_time:.1f}" if m.name == "step_steer" else "",
                 f"{1e3 * m.yaw_rise_time_single_track:.1f}" if m.name == "step_steer" and st_valid(m) else "",
                 f"{m.kinematic_cm_per_m:.3f}") for m in runs])

    pad = skid_pad(tyre=tyre, xml=xml)
    figures[f"{tyre}.skid_plateau_low"] = figures[f"{tyre}.skid_plateau_high"] = pad["plateau"] / mu_g
    figures[f"{tyre}.skid_wheels_down"] = 100 * pad["wheels_down_before"]
    figures[f"{tyre}.skid_max_tilt"] = pad["max_tilt"]
    figures[f"{tyre}.skid_slide"] = pad["slide_departure"] if pad["max_tilt"] <= TILT_LIMIT else 0.0
    after = pad["time"] > pad["plateau_time"]
    saturated = float(np.mean(pad["run"]["friction_use"][after] >= 0.999))
    lo, hi = pad["sliding_range"]
    print(f"Skid pad (full lock, +0.25 m/s²): plateau {pad['plateau']:.2f} m/s² = {pad['plateau'] / mu_g:.3f} μg "
          f"(Coulomb full-lock limit {COULOMB_LIMIT:.3f} μg, pgmj.reference.limit; 1 s window, breakaway at t = {pad['plateau_time']:.2f} s, s = {np.interp(pad['plateau_time'], pad['time'], pad['speed']):.2f} m/s); "
          f"sliding after it {lo / mu_g:.3f}–{hi / mu_g:.3f} μg; final path radius {pad['final_radius_ratio']:.2f}× L/tan φ; "
          f"then |R/ρ − 1| = {pad['slide_departure']:.2f} (median); a tyre at μ·N {100 * saturated:.0f} % of the time "
          f"after breakaway; four wheels down in {100 * pad['wheels_down_before']:.2f} % of the steps before it; "
          f"largest tilt {pad['max_tilt']:.1f}°. "
          "(No ST column: full lock is outside its small-angle form, and ST has no friction cap.)\n")
    rows = []
    for s in np.arange(1.0, 5.01, 0.5):
        i = int(np.argmin(np.abs(pad["speed_ref"] - s)))
        rows.append((f"{s:.1f}", f"{pad['speed'][i]:.2f}", f"{pad['lateral_accel_held'][i] / mu_g:.3f}",
                     f"{pad['radius'][i]:.3f}", f"{pad['radius_kinematic'][i]:.3f}",
                     f"{math.degrees(pad['run']['rear_sideslip'][i]):+.1f}"))
    _table(["s_ref m/s", "s m/s", "a_y (1 s) μg", "radius car m", "kinematic m", "β_r °"], rows)

    figures.update(car_racing.section(tyre, pad, car_limit.reference_pad(pad)["plateau"], xml, mu))
    figures.update(car_drift.section(tyre, xml))

    table_run = car_limit.tilt_table(tyre=tyre, xml=xml)
    upright = table_run["max_tilt"] <= TILT_LIMIT
    slide = math.degrees(math.atan(mu))  # arctan μ, `pgmj.reference.limit.tilt_table_slide_angle` for the model's μ
    figures[f"{tyre}.tilt_table_error"] = abs(table_run["slide_angle"] - slide) if upright else math.inf
    print(f"Tilt table (gravity tilted about the long axis at 3°/s, the car at rest on its parking brake): slides at "
          f"{table_run['slide_angle']:.2f}° (arctan μ = {slide:.2f}°; it would tip at "
          f"{math.degrees(friction_limit.tilt_table_tip_angle(CAR)):.1f}°), chassis tilt before {table_run['max_tilt']:.2f}°, "
          f"four wheels down {100 * table_run['wheels_down']:.2f} % of the steps\n")

    figures.update(limit_section(tyre, pad, mu_g, xml, out, fuzz_steps, seed))

    levels = (0.5, 1.0, 2.0, 3.0, 4.0) if quick else MANOEUVRE_LEVELS
    table = manoeuvre_table(levels=levels, accel_levels=(1.0, 4.0) if quick else (0.5, 1.0, 2.0, 4.0, 8.0),
                            tyre=tyre, xml=xml)
    print("Open-loop manoeuvres: rear-axle path of the car vs each reference driven by the same (a, φ); "
          f"ST (and which is closer) only where ST is valid (peak a_y ≤ {ST_MAX_AY}, |φ| ≤ {ST_MAX_STEER})\n")
    _table(["manoeuvre", "level", "dist m", "peak a_y", "a_y/μg", "KS cm/m", "KS head °", "ST cm/m", "ST head °",
            "closer", "rolled"],
           [(m.name, m.level, f"{m.distance:.1f}", f"{m.peak_lateral_accel:.2f}", f"{m.peak_lateral_accel / mu_g:.2f}",
             f"{m.kinematic_cm_per_m:.3f}", f"{m.kinematic_heading_deg:.3f}",
             *((f"{m.single_track_cm_per_m:.3f}", f"{m.single_track_heading_deg:.3f}",
                "KS" if m.kinematic_cm_per_m <= m.single_track_cm_per_m else "ST") if st_valid(m) else ("—", "—", "—")),
             "yes" if m.rolled_over else "") for m in table])
    limit = ks_limit(table, mu_g)
    print(f"The KS path error first passes {KS_ERROR_LIMIT} cm/m at peak a_y = {limit:.2f} μg "
          f"(Polack et al.: the KS model is consistent below 0.5 μg)\n")
    figures[f"{tyre}.ks_limit"] = limit  # a goal of the rigid car's; the slip car's is reported (the study's finding)
    if tyre == "rigid":
        regime = [m for m in table if m.peak_lateral_accel <= KINEMATIC_REGIME_AY]
        figures["rigid.kinematic_path"] = max(m.kinematic_cm_per_m for m in regime)
        figures["rigid.kinematic_heading"] = max(m.kinematic_heading_deg for m in regime)

    servo = [servo_step(a, b, tyre=tyre, xml=xml) for a, b in SERVO_STEPS]
    figures[f"{tyre}.servo_excess"] = 1e3 * max(s.excess for s in servo)
    print("Steering servo: settling within 1° (φ and both wheels) beyond the 3.2 rad/s rate limit\n")
    _table(["from rad", "to rad", "rate-limit ms", "settled ms", "excess ms"],
           [(f"{s.steer_from:+.4f}", f"{s.steer_to:+.4f}", f"{1e3 * s.rate_limit_time:.1f}",
             f"{1e3 * s.settle_time:.1f}", f"{1e3 * s.excess:+.1f}") for s in servo])

    if fuzz_steps:
        f = fuzz(fuzz_steps, seed, tyre=tyre, xml=xml)
        figures[f"{tyre}.fuzz_non_finite"], figures[f"{tyre}.fuzz_blowups"] = f["non_finite"], f["blowups"]
        figures[f"{tyre}.fuzz_tilted"] = f["tilted"]
        print(f"Fuzz: {f['steps']} random steps (reverse at full lock included): {f['non_finite']} non-finite, "
              f"{f['blowups']} blow-ups, {f['tilted']} tilted past {TILT_LIMIT:g}° (largest {f['max_tilt']:.1f}°), "
              f"{f['lost_wheel']} with a wheel off the ground; max |s| {f['max_speed']:.2f} m/s, "
              f"max |θ̇| {f['max_yaw_rate']:.2f} rad/s\n")
    goals = goals_for(tyre) if fuzz_steps else tuple(g for g in goals_for(tyre) if ".fuzz_" not in g.key)
    verdicts = judge(goals, figures)
    print(format_verdicts(verdicts, f"Goals, tyre {tyre}"), "\n")
    if out is not None:
        car_plots.tyre_plots(out, tyre, grid, pad, mu_g)
    return verdicts, {"ks_limit": limit}, table


def limit_section(tyre, pad, mu_g, xml=None, out=None, fuzz_steps=100_000, seed=0):
    """Prints the runs at the limit (`pgmj.checks.car_limit`) and returns their figures."""
    figures = {}
    transfer = car_limit.load_transfer(tyre, xml)
    figures[f"{tyre}.load_transfer_lateral"] = 100 * max(abs(r["error"]) for r in transfer)
    figures[f"{tyre}.circle_wheels_down"] = 100 * min(r["wheels_down"] for r in transfer)
    print("Load transfer in steady left circles at φ = 0.25 rad: the outer wheels' load vs m·g/2 + m·a_y·h/t "
          "(pgmj.reference.limit), and the front axle's share of the transfer: the roll stiffness split, here the "
          "contacts' own compliance under a rigid chassis (no suspension)\n")
    _table(["s m/s", "a_y μg", "outer N", "m·g/2 + m·a_y·h/t", "err %", "front share", "4 down %"],
           [(r["speed"], f"{r['ay_mu_g']:.3f}", f"{r['outer']:.2f}", f"{r['outer_ref']:.2f}", f"{100 * r['error']:+.2f}",
             f"{r['front_share']:.3f}", f"{100 * r['wheels_down']:.2f}") for r in transfer])
    straight = car_limit.longitudinal_transfer(tyre, xml)
    figures[f"{tyre}.load_transfer_longitudinal"] = 100 * max(abs(r["error"]) for r in straight)
    print("Longitudinal load transfer, straight at ±5 m/s²: the rear axle's load vs m·g·l_f/L + m·a_x·h/L\n")
    _table(["a m/s²", "a_x m/s²", "rear N", "reference N", "err %"],
           [(r["accel"], f"{r['ax']:.3f}", f"{r['rear']:.2f}", f"{r['rear_ref']:.2f}", f"{100 * r['error']:+.2f}")
            for r in straight])
    if fuzz_steps:
        forward = car_limit.fuzz_forward(max(fuzz_steps // 5, 2000), seed, tyre, xml)
        figures[f"{tyre}.fuzz_forward_tilted"] = forward["tilted"]
        print(f"Forward fuzz to 7 m/s, half the spells at full lock left or right: {forward['steps']} steps, "
              f"{forward['tilted']} tilted past {TILT_LIMIT:g}° (largest {forward['max_tilt']:.1f}°), a wheel off the "
              f"ground in {100 * forward['lost_wheel']:.2f} % of them (spins and slides)\n")
    step = car_limit.limit_step_steer(tyre=tyre, xml=xml)
    figures[f"{tyre}.limit_step_wheels_down"] = 100 * step["wheels_down"]
    if tyre != "slip":
        print(f"Step steer at 3 m/s to φ = {step['steer']:.3f} rad (peak {step['peak_ay']:.3f} μg): four wheels down "
              f"{100 * step['wheels_down']:.2f} % of the physics steps\n")
        return figures
    stiffness = car_limit.cornering_stiffness(xml)
    figures["slip.cornering_stiffness"] = 100 * max(abs(r["measured"] / r["reference"] - 1) for r in stiffness)
    print("Cornering stiffness per wheel, steady left circles at 3 m/s: the contact's lateral force over the "
          "hinge's slip angle vs μ·C_S·F_z at the wheel's own load\n")
    _table(["φ rad", "wheel", "F_z N", "F_y/α N/rad", "μ·C_S·F_z", "err %"],
           [(r["steer"], r["wheel"], f"{r['load']:.2f}", f"{r['measured']:.1f}", f"{r['reference']:.1f}",
             f"{100 * (r['measured'] / r['reference'] - 1):+.2f}") for r in stiffness])
    figures["slip.limit_step_path"], figures["slip.limit_step_heading"] = step["path"], step["heading"]
    ref = car_limit.reference_pad(pad)
    (car_v, car_axle), (ref_v, ref_axle) = car_limit.pad_saturation(pad), car_limit.pad_saturation(ref)
    same = car_axle == ref_axle and math.isfinite(car_v + ref_v)
    figures["slip.breakaway_speed"] = 100 * abs(car_v / ref_v - 1) if same else math.inf
    print(f"Against the single track with saturating tyres (pgmj.reference.single_track, law \"linear\"): a step "
          f"steer at 3 m/s to φ = {step['steer']:.3f} rad (linear steady state 0.6 μg; the car peaks at "
          f"{step['peak_ay']:.3f} μg): RMS path {step['path']:.3f} cm/m, heading {step['heading']:.3f}°, four wheels "
          f"down {100 * step['wheels_down']:.2f} %. Skid pad: the {car_axle} axle saturates first at "
          f"s_ref = {car_v:.2f} m/s (single track: the {ref_axle}, {ref_v:.2f}); plateaus {pad['plateau'] / mu_g:.3f} and "
          f"{ref['plateau'] / mu_g:.3f} μg. Handling diagram (handling_slip.png), φ − L/R where a_y first reaches:\n")
    levels = np.array((0.2, 0.4, 0.6, 0.8))
    car_x = car_limit.excess_steer_at(car_limit.handling_curve(pad), levels * mu_g)
    ref_x = car_limit.excess_steer_at(car_limit.handling_curve(ref), levels * mu_g)
    _table(["a_y μg", "car φ − L/R °", "single track °"],
           [(f"{lv:.1f}", f"{math.degrees(c):+.3f}", f"{math.degrees(r):+.3f}") for lv, c, r in zip(levels, car_x, ref_x)])
    if out is not None:
        car_plots.handling_plot(out, car_limit.handling_curve(pad), car_limit.handling_curve(ref), mu_g)
    return figures


def add_arguments(parser):
    parser.add_argument("--tyre", choices=(*vehicle.TYRES, "both"), default="both",
                        help="which car to check (default both)")
    parser.add_argument("--out", default="reports/car", help="folder for the PNGs (default reports/car)")
    parser.add_argument("--quick", action="store_true", help="a smaller grid and fewer manoeuvre levels")
    parser.add_argument("--fuzz-steps", type=int, default=100_000, help="fuzzed control steps (default 1e5)")
    parser.add_argument("--seed", type=int, default=0)


def run(args) -> int:
    if args.fuzz_steps < 0:
        raise ValueError(f"--fuzz-steps must be >= 0, got {args.fuzz_steps}")
    return report(pathlib.Path(args.out), args.tyre, quick=args.quick, fuzz_steps=args.fuzz_steps, seed=args.seed)


def report(out: pathlib.Path, tyre="both", quick=False, fuzz_steps=100_000, seed=0) -> int:
    """Runs the check of each tyre, prints the tables and the goals, writes PNGs to `out`;
    returns 0 if every goal holds, 1 if not."""
    out.mkdir(parents=True, exist_ok=True)
    tyres = vehicle.TYRES if tyre == "both" else (tyre,)
    verdicts, tables = [], {}
    for t in tyres:
        v, _, tables[t] = check(t, out, quick, fuzz_steps, seed)
        verdicts += v
    car_plots.ks_limits_plot(out, tables, CAR.mu * G, KS_ERROR_LIMIT)
    if len(tyres) > 1:
        print(format_verdicts(verdicts, "Goals, all tyres"))
    print(f"\nPNGs written to {out}/")
    return exit_status(verdicts)
