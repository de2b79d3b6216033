"""Issue 29: the car at racing speed. The goals of `pgmj.checks.car_racing` on today's models, and the models of
a0e12d3 (before the drivetrain, the braking and the slide drag: tests/fixtures/f1tenth_*_a0e12d3.xml) failing them."""

import math
import pathlib

import pytest

from pgmj.checks import car_limit, car_measure, car_racing
from pgmj.checks.goals import judge
from pgmj.reference import limit, vehicle
from pgmj.tasks import f1tenth

FIXTURES = pathlib.Path(__file__).resolve().parent / "fixtures"
CAR = vehicle.F1TENTH


def _old(tyre):
    return (FIXTURES / f"f1tenth_{tyre}_a0e12d3.xml").read_text()


def _verdicts(tyre, figures):
    goals = {g.key: g for g in car_racing.goals(tyre)}
    return {v.goal.key.split(".racing_")[1]: v.passed for v in judge([goals[k] for k in figures], figures)}


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_launch_keeps_every_rim_within_1_3x_the_road_and_the_wheels_energy_within_10pct(tyre):
    run = car_racing.launch(tyre)
    print(f"{tyre}: rim/road {run['rim_ratio']:.3f}, wheel energy {100 * run['energy_ratio']:.2f} %")
    assert run["rim_ratio"] <= 1.3 and run["energy_ratio"] <= 0.10


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_braking_reaches_0_95_of_the_limit_and_stops_within_5pct_of_v2_over_2a(tyre):
    stops = [car_racing.braking(a, tyre) for a in car_racing.BRAKING_COMMANDS]
    ratio = stops[-1]["mean_decel"] / car_racing.braking_limit()
    worst = max(abs(b["distance_ratio"] - 1) for b in stops)
    print(f"{tyre}: decel {stops[-1]['mean_decel']:.3f} m/s² = {ratio:.4f} of the limit; worst distance "
          f"error {100 * worst:.2f} %; drift {max(b['drift'] for b in stops):.4f} m")
    assert 0.95 <= ratio <= car_racing.FRICTION_CEILING
    assert worst <= 0.05
    assert max(b["drift"] for b in stops) <= 0.05


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_a_stopped_car_reverses_only_when_told(tyre):
    env = f1tenth.drive(tyre=tyre, time_limit=10.0, initial_speed=3.0)
    env.reset()
    while env.physics.speed() > 0.0:
        env.step((-CAR.accel_max, 0.0))
    start = env.physics.rear_axle_pose()[:2]
    for _ in range(300):
        env.step((0.0, 0.0))
    held = math.dist(start, env.physics.rear_axle_pose()[:2])
    for _ in range(100):
        env.step((-2.0, 0.0))
    print(f"{tyre}: moved {100 * held:.3f} cm in 3 s at a = 0; after 1 s at a = −2: {env.physics.speed():.3f} m/s")
    assert held <= 0.05
    assert -2.2 <= env.physics.speed() <= -1.7


def test_the_lane_servo_rule_is_the_same_with_and_without_the_car_speed_at_a_0():
    """The batched lane (`Lane.batch_controls`) calls `servo_references` without the car's speed; at a = 0 the
    lead rule does not apply, so both paths give the same references bit for bit."""
    for s_ref, steer, speed in ((2.0, 0.1, 1.7), (4.0, -0.4, 4.5), (0.1, 0.0, 0.3)):
        assert (f1tenth.servo_references(s_ref, 0.0, 0.0, steer, 0.02)
                == f1tenth.servo_references(s_ref, 0.0, 0.0, steer, 0.02, speed))


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_straight_braking_from_the_top_speed_holds_the_heading_within_2_degrees(tyre):
    run = car_racing.straight_braking(tyre)
    print(f"{tyre}: heading change {run['heading_change']:.3f}° from {CAR.speed_cap} m/s")
    assert run["heading_change"] <= 2.0


def test_slip_car_coasts_within_10pct_of_the_saturating_single_tracks_loss():
    c = car_racing.coast("slip")
    print(f"slip: lost {100 * c['loss']:.2f} %, single track {100 * c['single_track_loss']:.2f} %")
    assert abs(c["loss"] / c["single_track_loss"] - 1) <= 0.10


def test_rigid_car_coasts_as_the_kinematic_bicycle_within_2pct():
    """The rigid tyre rolls without slip below the friction limit (the kinematic regime's model): no cornering drag,
    so its reference is the kinematic bicycle (no loss), not the single track (27.1 %)."""
    c = car_racing.coast("rigid")
    print(f"rigid: lost {100 * c['loss']:.2f} %, single track {100 * c['single_track_loss']:.2f} %")
    assert abs(c["loss"]) <= 0.02


def test_rigid_skid_pad_plateau_within_0_95_to_1_of_the_four_wheel_drive_coulomb_limit():
    pad = car_measure.skid_pad(tyre="rigid")
    coulomb = min(limit.full_lock_coulomb_limit_four_wheel(CAR))
    print(f"rigid: plateau {pad['plateau'] / car_racing.MU_G:.4f} μg, Coulomb (four-wheel drive) {coulomb:.4f} μg")
    assert 0.95 <= pad["plateau"] / car_racing.MU_G / coulomb <= 1.0


def test_four_wheel_drive_coulomb_limit_balances_the_car_at_full_lock():
    """The closed form against the force and yaw balances solved directly for the rear-limited case."""
    front, rear = limit.full_lock_coulomb_limit_four_wheel(CAR)
    d, m, g = CAR.steer_max, CAR.mass, CAR.gravity
    f_yf = rear * CAR.mu * m * g * CAR.lr / CAR.wheelbase  # m·a_y = F_yf·L/l_r at the rear's limit
    x = f_yf * math.tan(d / 2)
    f_yr = CAR.lf / CAR.lr * f_yf
    assert x * (1 + math.cos(d)) == pytest.approx(f_yf * math.sin(d))
    assert CAR.lf * (f_yf * math.cos(d) + x * math.sin(d)) == pytest.approx(CAR.lr * f_yr)
    assert math.hypot(f_yr, x) == pytest.approx(CAR.mu * m * g * CAR.lf / CAR.wheelbase)
    assert (round(front, 3), round(rear, 3)) == (0.978, 0.975)


def test_slip_skid_pad_plateau_within_3pct_of_the_single_tracks_and_inside_0_85_to_0_95_mu_g():
    tyre = "slip"
    pad = car_measure.skid_pad(tyre=tyre)
    ref = car_limit.reference_pad(pad)["plateau"]
    print(f"{tyre}: plateau {pad['plateau'] / car_racing.MU_G:.4f} μg, single track {ref / car_racing.MU_G:.4f} μg")
    assert abs(pad["plateau"] / ref - 1) <= 0.03
    assert 0.85 <= pad["plateau"] / car_racing.MU_G <= 0.95


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_tyre_rig_force_magnitude_within_5pct_of_the_tyre_law(tyre):
    worst = max(car_racing.slide_forces(math.radians(b), tyre)["magnitude_error"] for b in car_racing.SLIDE_ANGLES)
    print(f"{tyre}: worst |F/F_law − 1| {100 * worst:.2f} %")
    assert worst <= 0.05


def test_rigid_tyre_rig_force_within_2_degrees_of_the_negative_slip_velocity():
    worst = max(car_racing.slide_forces(math.radians(b), "rigid")["direction_error"] for b in car_racing.SLIDE_ANGLES)
    print(f"rigid: worst direction {worst:.3f}°")
    assert worst <= 2.0


def test_slip_tyre_rig_force_within_2_degrees_of_the_negative_slip_velocity():
    """The slide drag turns the slip car's force square to the knuckle: 10.3° at 15° on a0e12d3's model."""
    worst = max(car_racing.slide_forces(math.radians(b), "slip")["direction_error"] for b in car_racing.SLIDE_ANGLES)
    print(f"slip: worst direction {worst:.3f}°")
    assert worst <= 2.0


def test_rigid_car_reverses_within_5pct_of_the_kinematic_yaw_rate():
    runs = [car_racing.reverse("rigid", steer=s) for s in (0.2, -0.2)]
    print("rigid: yaw errors", [f"{100 * r['yaw_error']:+.3f} %" for r in runs])
    assert max(abs(r["yaw_error"]) for r in runs) <= 0.05


def test_slip_car_reverses_within_5pct_of_the_kinematic_yaw_rate_with_the_hinges_inside_their_stops():
    """Reversing, the hinges' axes move behind the contacts (`pgmj.tasks.tyre`): at a0e12d3 the yaw rate was 113 %
    and 82 % off and the hinges at 0.37 rad, past their 0.2 rad stops."""
    runs = [car_racing.reverse("slip", steer=s) for s in (0.2, -0.2)]
    print("slip: yaw errors", [f"{100 * r['yaw_error']:+.3f} %" for r in runs], "hinges", [r["hinge_max"] for r in runs])
    assert max(abs(r["yaw_error"]) for r in runs) <= 0.05
    assert max(r["hinge_max"] / r["hinge_stop"] for r in runs) <= 0.99


def test_slip_hinges_hold_no_limit_cycle_at_the_top_speed():
    run = car_racing.top_speed_hinges("slip")
    print(f"slip at {CAR.speed_cap} m/s: hinges ±{run['hinge_amplitude']:.4f}°, yaw ±{run['yaw_amplitude']:.5f} rad/s")
    assert run["hinge_amplitude"] <= 0.05 and run["yaw_amplitude"] <= 0.005


def test_the_speed_reference_stops_at_the_top_speed_cap():
    env = f1tenth.drive(tyre="rigid", time_limit=3.0, initial_speed=CAR.speed_cap - 0.5)
    env.reset()
    for _ in range(100):
        env.step((CAR.accel_max, 0.0))
    print(f"s_ref {env.task.speed_reference:.3f}, s {env.physics.speed():.3f} m/s")
    assert env.task.speed_reference == CAR.speed_cap
    assert env.physics.speed() <= CAR.speed_cap + 0.2


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_the_models_of_a0e12d3_fail_the_launch_and_braking_goals(tyre):
    xml = _old(tyre)
    run = car_racing.launch(tyre, xml)
    stop = car_racing.braking(CAR.accel_max, tyre, xml)
    figures = {f"{tyre}.racing_launch_rim_speed": run["rim_ratio"],
               f"{tyre}.racing_launch_wheel_energy": 100 * run["energy_ratio"],
               f"{tyre}.racing_braking_decel_low": stop["mean_decel"] / car_racing.braking_limit(),
               f"{tyre}.racing_braking_distance": 100 * abs(stop["distance_ratio"] - 1)}
    print(tyre, {k.split(".")[1]: round(v, 3) for k, v in figures.items()})
    verdicts = _verdicts(tyre, figures)
    assert not verdicts["launch_rim_speed"]      # measured 9.0 (slip), 11.0 (rigid)
    assert not verdicts["launch_wheel_energy"]   # 179 %, 263 %
    assert not verdicts["braking_decel_low"]     # 0.81, 0.79 of 9.51 m/s² (under today's controller)
    assert not verdicts["braking_distance"]      # 24 %, 27 %


def test_the_slip_model_of_a0e12d3_fails_the_coast_and_the_slide_direction():
    xml = _old("slip")
    c = car_racing.coast("slip", xml)
    rig = car_racing.slide_forces(math.radians(15.0), "slip", xml)
    print(f"coast {100 * c['loss']:.2f} % (single track {100 * c['single_track_loss']:.2f} %), "
          f"direction at 15° {rig['direction_error']:.2f}°")
    verdicts = _verdicts("slip", {"slip.racing_coast_loss": 100 * abs(c["loss"] / c["single_track_loss"] - 1),
                                  "slip.racing_slide_force_direction": rig["direction_error"]})
    assert not verdicts["coast_loss"]               # 0.4 % against 27.1 %
    assert not verdicts["slide_force_direction"]    # 10.3°


def test_drive_split_follows_the_axle_loads_and_the_shaft_ratio_the_wheel_paths():
    """`vehicle.front_drive_share` is each axle's share of the rigid body's load (`pgmj.reference.limit`'s transfer);
    `vehicle.drive_shaft_ratio` the four wheels' mean rolling speed over the rear axle's, from the wheels' own paths."""
    for accel in (-CAR.accel_max, 0.0, 5.0, CAR.accel_max):
        rear = CAR.mass * (CAR.gravity * CAR.lf + accel * CAR.h) / CAR.wheelbase
        assert vehicle.front_drive_share(accel) == pytest.approx(1 - rear / (CAR.mass * CAR.gravity))
    assert vehicle.drive_shaft_ratio(0.0) == 1.0
    phi = CAR.steer_max
    r = math.tan(phi) / CAR.wheelbase  # yaw rate per unit rear-axle speed
    speeds = [math.hypot(1 - r * y, r * x) for x, y in CAR.wheel_positions().values()]
    assert vehicle.drive_shaft_ratio(phi) == pytest.approx(sum(speeds) / 4, rel=1e-12)
    assert vehicle.drive_shaft_ratio(-phi) == pytest.approx(vehicle.drive_shaft_ratio(phi))
