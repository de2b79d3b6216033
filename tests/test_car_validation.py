"""The MJCF car against the bicycle models: the issue's "Must show" figures, measured."""

import math

import numpy as np
import pytest

from pgmj.validate import car

CAR = car.CAR
MU_G = CAR.mu * car.G


@pytest.fixture(scope="module")
def grid():
    return car.circle_grid()


def test_mjcf_car_turning_radius_matches_bicycle_within_0p2pct_where_a_y_le_2(grid):
    regime = [c for c in grid if c.lateral_accel <= car.KINEMATIC_REGIME_AY]
    for c in grid:
        print(f"s {c.speed:3.1f} φ {c.steer:.4f} a_y {c.lateral_accel:6.2f}: radius {100 * c.radius_error:+.4f} %, "
              f"yaw rate {100 * c.yaw_rate_error:+.4f} %")
    assert {c.steer for c in regime} == set(car.GRID_STEERS), "every φ up to the limit must be in the regime"
    worst = max(abs(c.radius_error) for c in regime)
    worst_yaw = max(abs(c.yaw_rate_error) for c in regime)
    assert worst <= 0.002, f"worst radius error {100 * worst:.4f} % > 0.2 %"
    assert worst_yaw <= 0.002, f"worst yaw-rate error {100 * worst_yaw:.4f} % > 0.2 %"


@pytest.fixture(scope="module")
def pad():
    return car.skid_pad()


def test_skid_pad_sustained_lateral_acceleration_never_exceeds_mu_g_by_5pct(pad):
    peak = pad["lateral_accel"].max()
    use = pad["run"]["friction_use"].max()
    print(f"skid pad: peak sustained a_y {peak:.2f} m/s² = {peak / MU_G:.3f} μg; max contact friction use {use:.5f}")
    assert peak <= 1.05 * MU_G, f"peak a_y {peak:.2f} m/s² = {peak / MU_G:.3f} μg"
    assert use <= 1.001, f"a contact used {use:.4f} of μ·N"
    assert peak >= 0.9 * MU_G, f"the car never reached the friction limit: {peak / MU_G:.3f} μg"


def test_skid_pad_radius_grows_past_the_limit_and_single_track_is_closer_there(pad):
    late = pad["speed_ref"] >= 4.0
    early = pad["speed_ref"] <= 2.0
    r, kin, st = pad["radius"], pad["radius_kinematic"], pad["radius_single_track"]
    print(f"radius at s_ref ≤ 2: car {np.median(r[early]):.3f} kin {np.median(kin[early]):.3f} "
          f"ST {np.median(st[early]):.3f}; at s_ref ≥ 4: car {np.median(r[late]):.3f} "
          f"kin {np.median(kin[late]):.3f} ST {np.median(st[late]):.3f} m")
    assert np.median(np.abs(r[early] / kin[early] - 1)) < 0.002
    assert np.median(r[late]) > 1.5 * np.median(kin[late])
    assert np.median(np.abs(r[late] - st[late])) < np.median(np.abs(r[late] - kin[late]))


@pytest.fixture(scope="module")
def manoeuvres():
    return car.manoeuvre_table()


def test_open_loop_manoeuvres_follow_the_kinematic_bicycle_in_the_kinematic_regime(manoeuvres):
    regime = [m for m in manoeuvres if m.peak_lateral_accel <= car.KINEMATIC_REGIME_AY]
    for m in manoeuvres:
        print(f"{m.name:16s} {m.level:4.1f} peak a_y {m.peak_lateral_accel:6.2f}: kinematic "
              f"{m.kinematic_cm_per_m:7.3f} cm/m {m.kinematic_heading_deg:7.3f}°, single-track "
              f"{m.single_track_cm_per_m:7.3f} cm/m {m.single_track_heading_deg:7.3f}°")
    assert {m.name for m in regime} == set(car.MANOEUVRES)
    worst_pos = max(m.kinematic_cm_per_m for m in regime)
    worst_head = max(m.kinematic_heading_deg for m in regime)
    assert worst_pos <= 0.5, f"worst RMS position error {worst_pos:.3f} cm/m"
    assert worst_head <= 0.5, f"worst heading error {worst_head:.3f}°"


def test_servo_settles_within_1deg_at_most_50ms_after_the_rate_limit():
    for a, b in car.SERVO_STEPS:
        s = car.servo_step(a, b)
        print(f"{a:+.4f} -> {b:+.4f}: rate limit {1e3 * s.rate_limit_time:.1f} ms, settled {1e3 * s.settle_time:.1f} ms")
        assert s.excess <= 0.05, f"{a} -> {b}: settled {1e3 * s.excess:.1f} ms after the rate limit"


def test_fuzzed_random_actions_never_give_a_non_finite_state_short():
    result = car.fuzz(steps=20_000, seed=1)
    print(result)
    assert result["non_finite"] == 0 and result["blowups"] == 0, result


@pytest.mark.slow
def test_fuzzed_random_actions_never_give_a_non_finite_state_1e5_steps():
    result = car.fuzz(steps=100_000, seed=0)
    print(result)
    assert result["steps"] == 100_000
    assert result["non_finite"] == 0 and result["blowups"] == 0, result
