"""The MJCF car against the bicycle models: the goals of `pgmj.checks.car`, measured, for both tyres."""

import dataclasses
import math
import pathlib

import numpy as np
import pytest

from pgmj.reference import vehicle
from pgmj.checks import car, car_limit
from pgmj.checks.goals import exit_status, judge

CAR = car.CAR
MU_G = CAR.mu * car.G


def _verdicts(figures):
    goals = [g for g in car.GOALS if g.key in figures]
    verdicts = judge(goals, figures)
    for v in verdicts:
        print(f"{v.goal.key}: {v.measured:.4g} {v.goal.criterion} {v.word}")
    return verdicts


# --- rigid tyre: the kinematic bicycle up to the friction limit (issue 4's figures) -------------

@pytest.fixture(scope="module")
def rigid_circles():
    return car.measure_circles("rigid")


def test_rigid_car_turning_radius_and_yaw_rate_match_the_kinematic_bicycle_where_a_y_le_2(rigid_circles):
    grid, figures = rigid_circles
    regime = [c for c in grid if c.lateral_accel <= car.KINEMATIC_REGIME_AY]
    assert {c.steer for c in regime} == set(car.GRID_STEERS), "every φ up to the limit must be in the regime"
    assert exit_status(_verdicts(figures)) == 0
    # measured 0.0036 % (radius) and 0.0075 % (yaw rate), with the no-slip pass (before issue 21, without it:
    # 0.0059 % and 0.018 %, the soft contact's creep)
    # 4 no-slip iterations): about ten times that
    assert figures["rigid.circle_radius_error"] <= 0.06, figures
    assert figures["rigid.circle_yaw_rate_error"] <= 0.15, figures


@pytest.fixture(scope="module", params=vehicle.TYRES)
def pad(request):
    return request.param, car.skid_pad(tyre=request.param)


def test_skid_pad_plateau_is_the_friction_limit_four_wheels_down_and_the_car_then_slides_upright(pad):
    tyre, pad = pad
    lo, hi = pad["sliding_range"]
    coulomb = car.COULOMB_LIMIT
    print(f"{tyre}: plateau {pad['plateau'] / MU_G:.4f} μg (Coulomb full lock {coulomb:.3f}) at t = "
          f"{pad['plateau_time']:.2f} s, sliding {lo / MU_G:.3f}–{hi / MU_G:.3f} μg, four wheels down "
          f"{100 * pad['wheels_down_before']:.3f} % before, largest tilt {pad['max_tilt']:.2f}°, |R/ρ − 1| "
          f"{pad['slide_departure']:.2f}, final radius {pad['final_radius_ratio']:.2f}× L/tan φ, max friction use "
          f"{pad['run']['friction_use'].max():.5f}")
    # the friction limit both ways (issue 21): not lost grip, not above μg
    assert 0.85 * MU_G <= pad["plateau"] <= 1.02 * MU_G, pad["plateau"] / MU_G
    assert pad["run"]["friction_use"].max() <= 1.001, "a contact exceeded its friction cone"
    assert pad["wheels_down_before"] >= 0.999, pad["wheels_down_before"]
    assert pad["max_tilt"] <= car.TILT_LIMIT, pad["max_tilt"]
    assert hi <= pad["plateau"]
    # after breakaway the motion is chaotic (issue 24: a MuJoCo release moves its figures), so only
    # physical bounds: the car leaves the full-lock circle
    assert pad["slide_departure"] >= 0.2, pad["slide_departure"]
    # the front slides wide: the path radius grows past ρ. (Before issue 29 the slip car's rear, which carried the
    # speed servo's whole force, slid out instead; with the drive on four wheels its front, which now carries half
    # of it, lets go first: final radius 3.7× ρ, rear sideslip 0.15 rad at the end.)
    assert pad["final_radius_ratio"] > 1.0


@pytest.fixture(scope="module")
def rigid_manoeuvres():
    return car.manoeuvre_table(tyre="rigid")


def test_rigid_open_loop_manoeuvres_follow_the_kinematic_bicycle_in_the_kinematic_regime(rigid_manoeuvres):
    regime = [m for m in rigid_manoeuvres if m.peak_lateral_accel <= car.KINEMATIC_REGIME_AY]
    for m in rigid_manoeuvres:
        print(f"{m.name:16s} {m.level:4.1f} peak a_y {m.peak_lateral_accel:6.2f}: KS "
              f"{m.kinematic_cm_per_m:7.3f} cm/m {m.kinematic_heading_deg:7.3f}°")
    assert {m.name for m in regime} == set(car.MANOEUVRES)
    worst_pos = max(m.kinematic_cm_per_m for m in regime)
    worst_head = max(m.kinematic_heading_deg for m in regime)
    assert worst_pos <= 0.5, f"worst RMS position error {worst_pos:.3f} cm/m"   # measured 0.24
    assert worst_head <= 0.5, f"worst heading error {worst_head:.3f}°"           # measured 0.36
    assert car.ks_limit(rigid_manoeuvres) >= 0.5  # Polack et al.'s 0.5 μg


def test_servo_settles_within_1deg_at_most_50ms_after_the_rate_limit():
    for tyre in vehicle.TYRES:
        for a, b in car.SERVO_STEPS:
            s = car.servo_step(a, b, tyre=tyre)
            print(f"{tyre} {a:+.4f} -> {b:+.4f}: rate limit {1e3 * s.rate_limit_time:.1f} ms, "
                  f"settled {1e3 * s.settle_time:.1f} ms")
            assert s.excess <= 0.005, f"{a} -> {b}: settled {1e3 * s.excess:.1f} ms after the rate limit"  # measured < 0


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_fuzzed_random_actions_never_give_a_non_finite_state_short(tyre):
    result = car.fuzz(steps=20_000, seed=1, tyre=tyre)
    print(result)
    assert result["non_finite"] == 0 and result["blowups"] == 0, result
    assert result["tilted"] == 0, result  # it never tips over on flat ground (impratio 1 did: issue 21)


@pytest.mark.slow
@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_fuzzed_random_actions_never_give_a_non_finite_state_1e5_steps(tyre):
    result = car.fuzz(steps=100_000, seed=0, tyre=tyre)
    print(result)
    assert result["steps"] == 100_000
    assert result["non_finite"] == 0 and result["blowups"] == 0, result
    assert result["tilted"] == 0, result  # it never tips over on flat ground (impratio 1 did: issue 21)


# --- slip tyre: f1tenth_gym's single-track model in its linear range ---------------------------

@pytest.fixture(scope="module")
def slip_circles():
    return car.measure_circles("slip")


def test_slip_car_steady_circles_match_the_single_track_steady_state(slip_circles):
    grid, figures = slip_circles
    assert all(c.single_track_lateral_accel <= car.ST_MAX_AY and c.steer <= 0.25 for c in grid)
    assert len(grid) >= 20 and max(c.single_track_lateral_accel for c in grid) > 3.5
    assert exit_status(_verdicts(figures)) == 0  # yaw rate ≤ 2 % (measured 1.23 %), sideslip ≤ 1 (0.64)
    # the slip is real: 1.02° of rear sideslip per m/s² (REFERENCE.md), not the rigid car's creep
    for c in grid:
        assert math.copysign(1, c.rear_sideslip) == -math.copysign(1, c.yaw_rate)


def test_slip_car_understeer_gradient_within_10pct_of_the_single_tracks_measured_the_same_way():
    K, sweep = car.understeer_sweep()
    K_ref = car_limit.reference_understeer_gradient()
    print(f"K = {K:.5f} rad/g from {len(sweep)} circles at 3 m/s; the single track's {K_ref:.5f}")
    # ST's small-angle K = 0.0273 rad/g; measured by this sweep (tan φ − L·r/s against a_y/g, exact geometry) the
    # single track gives 0.0316: the sweep's own bias, so the car is compared with the single track's sweep
    assert K_ref == pytest.approx(0.0316, abs=2e-4)
    assert abs(K / K_ref - 1) <= 0.10, K  # measured 0.0311 (−1.4 %)
    rigid, _ = car.understeer_sweep(tyre="rigid")
    assert abs(rigid) < 0.002, rigid  # the rigid car is neutral: no cornering stiffness


def test_slip_car_transients_follow_the_single_track_model_path_heading_and_rise_time():
    runs, figures = car.measure_transients()
    for m in runs:
        print(f"{m.name} {m.level} φ {m.max_steer}: peak a_y {m.peak_lateral_accel:.2f}, ST "
              f"{m.single_track_cm_per_m:.3f} cm/m {m.single_track_heading_deg:.3f}°, rise "
              f"{1e3 * m.yaw_rise_time:.1f} vs ST {1e3 * m.yaw_rise_time_single_track:.1f} ms, KS {m.kinematic_cm_per_m:.3f}")
    assert exit_status(_verdicts(figures)) == 0
    # and the kinematic bicycle is visibly off on the same runs: the slip matters
    assert min(m.kinematic_cm_per_m for m in runs if m.name == "step_steer") > 5 * figures["slip.transient_path"]


def test_a_car_with_a_10pct_longer_wheelbase_fails_the_car_check():
    longer = dataclasses.replace(CAR, lf=CAR.lf + 0.1 * CAR.wheelbase)  # a copy: models/ is not touched
    for tyre in vehicle.TYRES:
        _, figures = car.measure_circles(tyre, quick=True, xml=vehicle.mjcf(longer, tyre))
        verdicts = _verdicts(figures)
        assert exit_status(verdicts) == 1, f"{tyre}: the longer car passed"
    _, figures = car.measure_transients(xml=vehicle.mjcf(longer, "slip"), cases=car.TRANSIENTS[:1])
    assert exit_status(_verdicts(figures)) == 1


def test_every_goal_of_the_check_has_a_tyre_and_the_table_is_what_the_check_judges():
    keys = [g.key for g in car.GOALS]
    assert len(set(keys)) == len(keys)
    assert all(k.split(".")[0] in vehicle.TYRES for k in keys)
    assert car.goals_for("slip") and car.goals_for("rigid")
    assert set(car.goals_for("slip")) | set(car.goals_for("rigid")) == set(car.GOALS)


FIXTURES = pathlib.Path(__file__).resolve().parent / "fixtures"


@pytest.mark.parametrize("tyre, fixture", [("slip", "f1tenth_slip_5e15184.xml"), ("rigid", "f1tenth_rigid_5e15184.xml")])
def test_the_check_fails_the_models_of_before_issue_21_on_the_hop_the_rollover_and_the_slip_cars_plateau(tyre, fixture):
    xml = (FIXTURES / fixture).read_text()
    pad = car.skid_pad(tyre=tyre, xml=xml)  # the controller at the fixture's own 2 ms step
    forward = car_limit.fuzz_forward(2000, seed=0, tyre=tyre, xml=xml)
    figures = {f"{tyre}.skid_plateau_low": pad["plateau"] / MU_G, f"{tyre}.skid_wheels_down": 100 * pad["wheels_down_before"],
               f"{tyre}.fuzz_forward_tilted": forward["tilted"]}
    verdicts = {v.goal.key: v.passed for v in _verdicts(figures)}
    print(f"largest tilt in the forward fuzz {forward['max_tilt']:.1f}°")
    assert not verdicts[f"{tyre}.skid_wheels_down"]  # measured 96.1 % (slip), 96.2 % (rigid): one-step drop-outs
    assert not verdicts[f"{tyre}.fuzz_forward_tilted"]  # measured 97 steps, 32° (slip); 1358 steps, 180° (rigid)
    if tyre == "slip":  # its springs fixed at the static load: the inner wheels saturate first
        assert not verdicts["slip.skid_plateau_low"]  # measured 0.655 μg
