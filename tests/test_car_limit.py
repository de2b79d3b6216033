"""The car at its friction limit (issue 21): contact without chatter, load transfer, a tyre whose grip
follows its load, the friction limit both ways, and the single track past the linear range."""

import dataclasses
import math

import numpy as np
import pytest

from pgmj.checks import car, car_limit
from pgmj.reference import bicycle, limit, single_track, vehicle
from pgmj.tasks import f1tenth

CAR = car.CAR
MU_G = CAR.mu * car.G


def test_the_limit_figures_are_docs_reference_mds():
    front, rear = limit.full_lock_coulomb_limit(CAR)
    assert front == pytest.approx(0.914, abs=5e-4) and rear == pytest.approx(0.90, abs=5e-3), (front, rear)
    assert limit.rollover_threshold(CAR) == pytest.approx(1.82, abs=5e-3)
    assert math.degrees(limit.tilt_table_slide_angle(CAR)) == pytest.approx(46.4, abs=0.05)
    assert math.degrees(limit.tilt_table_tip_angle(CAR)) == pytest.approx(61.3, abs=0.05)
    static_rear = CAR.axle_loads()[1]
    assert limit.rear_axle_load(0.0, CAR) == pytest.approx(static_rear)
    assert limit.outer_wheels_load(0.0, CAR) == pytest.approx(CAR.mass * car.G / 2)


def test_the_single_track_is_st_in_the_linear_range_and_saturates_at_mu_fz():
    start = single_track.from_rear_axle(np.array((0.0, 0.0, 0.0, 2.0)), 0.1)
    run = single_track.simulate(start, np.zeros(1500), np.full(1500, 0.1), 0.002)
    r, beta = run[-1, 5], single_track.rear_sideslip(run[-1])
    print(f"r {r:.5f} (ST {float(bicycle.steady_state_yaw_rate(2.0, 0.1)):.5f}), β_r {math.degrees(beta):.4f}°")
    assert r == pytest.approx(float(bicycle.steady_state_yaw_rate(2.0, 0.1)), rel=5e-3)
    assert -beta == pytest.approx(float(bicycle.steady_state_rear_sideslip(2.0 * r)), rel=2e-2)
    alpha = np.linspace(0.0, 1.0, 50)
    for law in single_track.TYRE_LAWS:
        force = single_track.lateral_force(alpha, 100.0, 10.0, law)
        assert force.max() == pytest.approx(10.0) and np.all(np.diff(force) >= 0)
        assert single_track.lateral_force(np.array(0.01), 100.0, 10.0, law) == pytest.approx(1.0, rel=0.05)
    with pytest.raises(ValueError, match="law"):
        single_track.lateral_force(alpha, 100.0, 10.0, "magic")


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_load_transfer_is_the_rigid_bodys_and_four_wheels_stay_down_to_0p8_mu_g(tyre):
    rows = car_limit.load_transfer(tyre)
    for r in rows:
        print(tyre, {k: round(float(v), 4) for k, v in r.items()})
    assert max(r["ay_mu_g"] for r in rows) >= 0.75
    assert max(abs(r["error"]) for r in rows) <= 0.10  # measured ≤ 1.3 % (slip), 0.9 % (rigid)
    assert min(r["wheels_down"] for r in rows) >= 0.999  # measured 1.0
    assert all(0.4 <= r["front_share"] <= 0.6 for r in rows)  # measured 0.50–0.54: the contacts' own compliance
    for r in car_limit.longitudinal_transfer(tyre):
        print(tyre, r)
        assert abs(r["error"]) <= 0.10  # measured ≤ 1.1 %


def test_each_slip_wheels_cornering_stiffness_is_mu_cs_fz_at_its_own_load():
    rows = car_limit.cornering_stiffness()
    for r in rows:
        print(f"φ {r['steer']} {r['wheel']:12s} F_z {r['load']:.2f} N: {r['measured']:.1f} vs {r['reference']:.1f} N/rad")
    loads = [r["load"] for r in rows]
    assert min(loads) < 7.5 and max(loads) > 11.0  # three load levels: inner, static, outer
    assert max(abs(r["measured"] / r["reference"] - 1) for r in rows) <= 0.10  # measured ≤ 1.3 %


def test_the_tyres_springs_follow_the_lagged_load_less_the_wheels_weight():
    env = f1tenth.drive(tyre="slip", initial_speed=2.0, initial_steer=0.2)
    env.reset()
    tyre = env.physics.tyre
    static = tyre.stiffness()
    for _ in range(50):
        env.step((0.0, 0.2))
    per_newton = np.array([CAR.slip_hinge_stiffness_per_newton(w) for w in car_limit.WHEELS])
    expected = per_newton * (np.clip(tyre.lagged_loads(), CAR.tyre_min_load, CAR.tyre_max_load) - CAR.wheel_mass * CAR.gravity)
    np.testing.assert_allclose(tyre.stiffness(), expected, rtol=1e-5)  # the XML keeps 6 digits
    assert tyre.stiffness()[1] > static[1] and tyre.stiffness()[0] < static[0]  # turning left: the right wheels load up
    assert np.all(np.abs(tyre.lagged_loads() / tyre.loads() - 1) < 0.05)  # 0.5 s is ten lags
    assert f1tenth.drive(tyre="rigid").physics.tyre is None


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_the_tilt_table_slides_at_arctan_mu_upright(tyre):
    run = car_limit.tilt_table(tyre=tyre)
    print(tyre, run)
    assert abs(run["slide_angle"] - math.degrees(math.atan(CAR.mu))) <= 2.0  # measured 46.38° (slip), 47.40° (rigid)
    assert run["max_tilt"] <= 1.0 and run["wheels_down"] >= 0.999


def test_the_goals_follow_mu_on_a_copy_with_mu_0p8():
    xml = vehicle.mjcf(dataclasses.replace(CAR, mu=0.8), "slip")
    mu = car.model_friction("slip", xml)
    pad = car.skid_pad(tyre="slip", xml=xml)
    table = car_limit.tilt_table(tyre="slip", xml=xml)
    print(f"μ {mu}: plateau {pad['plateau'] / (mu * car.G):.3f} μg ({pad['plateau']:.2f} m/s²), tilt table "
          f"{table['slide_angle']:.2f}° (arctan 0.8 = {math.degrees(math.atan(0.8)):.2f}°)")
    assert mu == 0.8
    assert 0.85 <= pad["plateau"] / (0.8 * car.G) <= 1.02
    assert pad["plateau"] < 0.85 * MU_G  # judged against the table's μ it would fail: the goal moved to 0.8
    assert abs(table["slide_angle"] - math.degrees(math.atan(0.8))) <= 2.0


@pytest.mark.parametrize("tyre", vehicle.TYRES)
def test_a_forward_fuzz_to_7_m_s_at_full_lock_never_tilts_the_car_past_15deg(tyre):
    result = car_limit.fuzz_forward(2000, seed=0, tyre=tyre)
    print(tyre, result)
    assert result["tilted"] == 0 and result["max_tilt"] <= car.TILT_LIMIT


def test_the_slip_car_follows_the_single_track_past_the_linear_range():
    """The step steer to 0.6 μg, and the skid pad's first axle to saturate: since issue 29's four-wheel drive the
    car's front washes out first (its rear never passes 1/C_Sr) and so does the single track's, within 10 %."""
    step = car_limit.limit_step_steer()
    print(step)
    assert step["steady_state_ay"] == pytest.approx(0.6)
    assert step["path"] <= 2.0 and step["heading"] <= 2.0  # measured 0.51 cm/m, 1.31°
    assert step["wheels_down"] >= 0.999
    pad = car.skid_pad(tyre="slip")
    ref = car_limit.reference_pad(pad)
    (car_v, car_axle), (ref_v, ref_axle) = car_limit.pad_saturation(pad), car_limit.pad_saturation(ref)
    rear_v = car_limit.breakaway_speed(pad["time"], pad["speed_ref"], pad["run"]["rear_sideslip"])
    print(f"first saturation: the car's {car_axle} at {car_v:.3f} m/s, the single track's {ref_axle} at {ref_v:.3f} "
          f"(the car's rear breaks away at {rear_v})")
    assert car_axle == ref_axle == "front" and rear_v == math.inf
    assert abs(car_v / ref_v - 1) <= 0.10  # measured 2.706 vs 2.918 m/s: 7.3 %


@pytest.mark.xfail(strict=True, reason="the car's handling diagram leaves the single track's at 0.8 μg, where the "
                   "car's front is within 2 % of its saturation (at 2.71 m/s, the single track's at 2.92): φ − L/R "
                   "measured 0.20/1.10/2.75° at 0.4/0.6/0.8 μg against 0.43/1.20/2.05°. Giving the single track the "
                   "car's drive (feed-forward split χ/(1−χ), the servo on the axles' mean rim speed) made it worse: "
                   "0.26/0.81/1.34°")
def test_the_slip_car_handling_diagram_follows_the_single_track_to_0_8_mu_g():
    pad = car.skid_pad(tyre="slip")
    ref = car_limit.reference_pad(pad)
    levels = np.array((0.4, 0.6, 0.8)) * MU_G
    car_x = np.degrees(car_limit.excess_steer_at(car_limit.handling_curve(pad), levels))
    ref_x = np.degrees(car_limit.excess_steer_at(car_limit.handling_curve(ref), levels))
    print(f"φ − L/R at 0.4/0.6/0.8 μg: {car_x} vs {ref_x}")
    assert np.all(np.diff(car_x) > 0) and np.all(np.diff(ref_x) > 0)  # both understeer
    assert np.all(np.abs(car_x - ref_x) <= 0.5)
