"""Issue 29, item 6: CommonRoad's STD with the F1TENTH's parameters (`pgmj.reference.drift`), and the sliding
manoeuvres of `pgmj.checks.car_drift` (braking in a turn, power oversteer, a held drift) beside it and ST."""

import dataclasses
import math

import numpy as np
import pytest
from scipy.optimize import fsolve
from vehiclemodels.utils import tire_model
from vehiclemodels.vehicle_dynamics_std import vehicle_dynamics_std

from pgmj.checks import car, car_drift
from pgmj.checks.goals import judge
from pgmj.reference import drift, single_track, vehicle
from pgmj.tasks import f1tenth

CAR = vehicle.F1TENTH


def test_std_tyre_has_the_f1tenth_rear_stiffness_and_mu_and_a_front_15_6pct_stiff():
    q = drift.parameters()
    front, rear = CAR.axle_loads()
    slope = [tire_model.formula_lateral(-1e-5, 0.0, load, q.tire)[0] / 1e-5 for load in (front, rear)]
    target = CAR.cornering_stiffness()
    peak = max(abs(tire_model.formula_lateral(-a, 0.0, rear, q.tire)[0]) for a in np.radians(np.arange(0, 90, 0.1)))
    angle = max(np.radians(np.arange(0, 90, 0.1)), key=lambda a: abs(tire_model.formula_lateral(-a, 0.0, rear, q.tire)[0]))
    print(f"STD C_α (N/rad) front {slope[0]:.2f}, rear {slope[1]:.2f}; F1TENTH {target[0]:.2f}, {target[1]:.2f}; "
          f"peak {peak / rear:.4f}·F_z at {math.degrees(angle):.1f}°")
    assert slope[1] == pytest.approx(target[1], rel=1e-3)
    assert slope[0] / target[0] - 1 == pytest.approx(CAR.C_Sr / CAR.C_Sf - 1, abs=1e-3)
    assert peak / rear == pytest.approx(CAR.mu, rel=1e-3)
    assert 32.5 <= math.degrees(angle) <= 34.5  # tan(π/(2·p_cy1))/B_y, B_y = C_Sr/p_cy1


def test_std_with_the_cars_drive_holds_its_speed_on_a_circle_near_the_kinematic_yaw_rate():
    """The car's speed loop in front of STD holds 3 m/s (STD's own open-loop drive slows); with its equal stiffness
    per load its yaw rate lies between ST's (understeering, K = 0.027 rad/g) and the kinematic bicycle's."""
    q, steer, speed = drift.parameters(), 0.1, 3.0
    start = single_track.from_rear_axle(np.array((0.0, 0.0, 0.0, speed)), steer)
    x, ref = drift.from_single_track(start, CAR, steer), speed
    for _ in range(300):
        steer_ref, motor, mid, ref = f1tenth.servo_references(ref, steer, 0.0, steer, 0.01,
                                                              speed=drift.body_velocity(x)[0])
        x = drift.simulate_step(x, steer_ref, motor, mid, 0.01, q)
    st = single_track.simulate(start, np.zeros(1200), np.full(1200, steer), 0.0025)[-1]
    kinematic = speed * math.tan(steer) / CAR.wheelbase
    print(f"after 3 s: STD {drift.body_velocity(x)[0]:.4f} m/s, r {x[5]:.4f} rad/s; ST r {st[5]:.4f}; "
          f"kinematic {kinematic:.4f}")
    assert drift.body_velocity(x)[0] == pytest.approx(speed, rel=0.01)
    assert st[5] < x[5] < kinematic * 1.005


def test_std_has_a_steady_drift_with_the_drive_on_the_rear_axle():
    """The reason the held drift's judge reached no drift: with the drive on the rear alone (T_se = 0) STD has a
    steady drift at β_r = −30° and 3.5 m/s (`pgmj.checks.car_drift.JUDGE`; docs/REFERENCE.md)."""
    q = drift.parameters()
    q.T_se = q.T_sb = 0.0
    speed, target, radius = 3.5, math.radians(-30.0), CAR.wheel_radius

    def residual(z):
        beta, r, delta, u, front, rear = z
        f = vehicle_dynamics_std([0, 0, delta, speed, 0, r, beta, front / radius, rear / radius], [0.0, u], q)
        vx, vy = speed * math.cos(beta), speed * math.sin(beta)
        return [f[3], f[5], f[6], f[7] * radius, f[8] * radius, math.atan2(vy - CAR.lr * r, vx) - target]
    z, _, ok, _ = fsolve(residual, (-0.42, 2.4, 0.32, 4.8, 2.7, 3.85), full_output=True)
    beta, r, delta, u, front, rear = z
    print(f"β = {math.degrees(beta):.2f}°, r {r:.3f} rad/s, δ {delta:.3f}, u {u:.2f} m/s², rims front {front:.2f}, "
          f"rear {rear:.2f} m/s")
    assert ok == 1 and np.max(np.abs(residual(z))) < 1e-8
    assert rear > speed * math.cos(beta) and 0 < u < CAR.accel_max and abs(delta) < CAR.steer_max


def test_the_references_disagree_as_the_judges_say():
    """Braking in a turn, ST's 50/50 split takes its rear's grip: it spins (peak β_r past 45°), STD does not; at the
    judged throttle (6 m/s²) ST's front, given half the drive, ploughs: its yaw rate falls further and its rear comes
    back in, where STD's slides out; the driver holds ST in a
    drift of 20–35° and STD stops short of 20°."""
    refs = car_drift.reference_figures()
    for name, models in refs.items():
        for model, figures in models.items():
            print(name, model, {k: round(v, 3) for k, v in figures.items()})
    brake, power, held = refs["braking_in_turn"], refs["power_oversteer"], refs["held_drift"]
    assert brake["ST"]["peak_sideslip"] > 45 and brake["STD"]["peak_sideslip"] < 25
    assert 0.6 * CAR.mu * car_drift.G < brake["STD"]["decel"] < CAR.mu * car_drift.G
    assert power["ST"]["yaw_gain"] < power["STD"]["yaw_gain"] - 0.1  # ST's front, given half the drive, ploughs
    assert power["ST"]["sideslip_growth"] > 0 > power["STD"]["sideslip_growth"]
    assert -35 <= held["ST"]["sideslip"] <= -20 and held["ST"]["sideslip_swing"] < 3.0
    assert held["STD"]["sideslip"] > -20


def test_the_goals_are_two_sided_bands_at_least_the_references_spread():
    refs = car_drift.reference_figures()
    for manoeuvre, figure, _, floor in car_drift.FIGURES:
        value, spread, width = car_drift.band(manoeuvre, figure, floor, refs)
        print(f"{manoeuvre}.{figure}: {car_drift.JUDGE[manoeuvre][0]} {value:.3f} ± {width:.3f} (spread {spread:.3f})")
        assert width >= spread and width >= floor
    for tyre in vehicle.TYRES:
        keys = {g.key for g in car_drift.goals(tyre)}
        assert keys <= {g.key for g in car.goals_for(tyre)}
        senses = {g.key.rsplit("_", 1)[0]: set() for g in car_drift.goals(tyre)}
        for g in car_drift.goals(tyre):
            senses[g.key.rsplit("_", 1)[0]].add((g.sense, g.limit))
        assert all(s == {(">=", -1.0), ("<=", 1.0)} for s in senses.values())


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_the_car_beside_the_references(tyre):
    """Prints the car's figures and verdicts; every figure is finite, and a car whose tyres grip 20 % less fails
    braking in a turn (the goal can fail)."""
    figures = car_drift.section(tyre)
    verdicts = judge(car_drift.goals(tyre), figures)
    for v in verdicts:
        print(f"{v.goal.key}: {v.measured:+.3f} {v.goal.criterion} {'PASS' if v.passed else 'FAIL'}")
    assert all(math.isfinite(v.measured) for v in verdicts)
    slippery = vehicle.mjcf(dataclasses.replace(CAR, mu=0.8 * CAR.mu), tyre)
    low = car_drift.braking_in_turn(tyre, slippery)
    value, _, width = car_drift.band("braking_in_turn", "decel", 0.5, car_drift.reference_figures())
    score = (low["decel"] - value) / width
    print(f"0.8·μ: decel {low['decel']:.3f} m/s², (car − STD)/band {score:+.2f}")
    goal = next(g for g in car_drift.goals(tyre) if g.key.endswith("braking_in_turn_decel_low"))
    assert math.isfinite(score) and not goal.holds(score)


def test_below_full_throttle_the_slip_car_follows_std_out_of_the_circle():
    """At a = 2, 4, 6 m/s² from the 0.54·μ·g circle the slip car's rear slides out as STD's does (measured within 0.15°
    and 0.06 m/s); at a_max, past the friction circle, it departs (its inner rear wheel spins: printed, not judged,
    docs/REFERENCE.md)."""
    refs = {**car_drift.reference_sweep(), car_drift.OVERSTEER_ACCEL: car_drift.reference_figures()["power_oversteer"]}
    for a in sorted(refs):
        if a >= car_drift.CAR.accel_max:
            continue
        car_run, std = car_drift.power_oversteer("slip", accel=a), refs[a]["STD"]
        print(f"a = {a}: β_r growth car {car_run['sideslip_growth']:+.3f}° STD {std['sideslip_growth']:+.3f}°; v_x car "
              f"{car_run['speed']:.3f} STD {std['speed']:.3f} m/s")
        assert abs(car_run["sideslip_growth"] - std["sideslip_growth"]) <= 0.3
        assert abs(car_run["speed"] - std["speed"]) <= 0.1
