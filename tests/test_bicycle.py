"""The reference models: the seed's kinematic bicycle and the single-track (ST) model."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pgmj.reference import bicycle
from pgmj.reference.vehicle import F1TENTH as P

L = P.wheelbase


def test_kinematic_bicycle_drives_the_circle_of_radius_L_over_tan_phi():
    steps, dt, phi, s = 400, 0.01, 0.3, 2.0
    states = bicycle.simulate_kinematic([0, 0, 0, s], np.zeros(steps), np.full(steps, phi), dt)
    rho = L / math.tan(phi)
    r = np.hypot(states[:, 0], states[:, 1] - rho)
    print(f"max |r − ρ| = {np.abs(r - rho).max():.2e} m")
    assert np.abs(r - rho).max() < 1e-9, np.abs(r - rho).max()
    assert math.isclose(states[-1, 2], s * math.tan(phi) / L * steps * dt, rel_tol=1e-12)


def test_kinematic_step_equals_generic_rk4_of_the_seed_equations():
    rng = np.random.default_rng(0)
    state = np.c_[rng.normal(size=(16, 3)), rng.uniform(0.5, 5, 16)]
    a, phi = rng.uniform(-3, 3, 16), rng.uniform(-0.4, 0.4, 16)
    ours = bicycle.simulate_kinematic(state, a[None], phi[None], 0.05)[1]
    generic = bicycle.rk4_step(lambda q, acc, st: bicycle.kinematic_derivative(q, acc, st), state, 0.05, a, phi)
    assert np.abs(ours - generic).max() < 1e-12, np.abs(ours - generic).max()


@pytest.mark.parametrize("model", ["kinematic", "single_track"])
def test_rk4_error_falls_as_dt_to_the_fourth(model):
    T, phi = 2.0, 0.25

    def final(dt):
        n = round(T / dt)
        a = np.full(n, 0.5)
        steer = np.full(n, phi)
        if model == "kinematic":
            return bicycle.simulate_kinematic([0, 0, 0, 2.0], a, steer, dt)[-1, :2]
        s0 = bicycle.single_track_from_rear_axle([0, 0, 0, 2.0], phi)
        return bicycle.simulate_single_track(s0, a, steer, dt)[-1, :2]

    ref = final(0.0005)
    e1, e2 = np.linalg.norm(final(0.02) - ref), np.linalg.norm(final(0.01) - ref)
    print(f"{model}: error at 0.02 s {e1:.2e}, at 0.01 s {e2:.2e}, ratio {e1 / e2:.1f}")
    assert 12 < e1 / e2 < 24, (e1, e2)  # 16 for a fourth-order method


def test_batch_rollout_equals_one_state_at_a_time():
    rng = np.random.default_rng(1)
    starts = np.c_[rng.normal(size=(5, 3)), rng.uniform(0, 4, 5)]
    a, phi = rng.uniform(-5, 5, (50, 5)), rng.uniform(-0.5, 0.5, (50, 5))
    batch = bicycle.simulate_kinematic(starts, a, phi, 0.01)
    for i in range(5):
        one = bicycle.simulate_kinematic(starts[i], a[:, i], phi[:, i], 0.01)
        np.testing.assert_allclose(batch[:, i], one, rtol=0, atol=1e-12)
    st_batch = bicycle.simulate_single_track(bicycle.single_track_from_rear_axle(starts), a, phi, 0.01)
    st_one = bicycle.simulate_single_track(bicycle.single_track_from_rear_axle(starts[2]), a[:, 2], phi[:, 2], 0.01)
    np.testing.assert_allclose(st_batch[:, 2], st_one, rtol=0, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(speed=st.floats(-6, 21), accel=st.floats(-50, 50))
def test_accel_limits_are_the_cars(speed, accel):
    a = float(bicycle.limit_accel(speed, accel))
    assert a == float(bicycle.limit_accel(np.array([speed]), np.array([accel]))[0])  # scalar and array paths agree
    assert abs(a) <= P.accel_max
    if speed > P.v_switch:
        assert a <= P.accel_max * P.v_switch / speed + 1e-12
    if speed >= P.speed_max:
        assert a <= 0
    if speed <= P.speed_min:
        assert a >= 0


def test_speed_stays_within_limits_and_steering_is_clipped_and_rate_limited():
    n, dt = 300, 0.01
    states = bicycle.simulate_kinematic([0, 0, 0, 19.0], np.full(n, 9.51), np.full(n, 1.0), dt)
    assert states[:, 3].max() <= P.speed_max + 9.51 * dt, states[:, 3].max()
    ref = bicycle.limit_steer_rate(np.r_[np.zeros(5), np.full(100, 1.0)], dt)
    assert ref.max() == P.steer_max
    assert np.abs(np.diff(ref)).max() <= P.steer_rate_max * dt + 1e-12


def test_single_track_matches_kinematic_at_low_lateral_acceleration():
    n, dt, phi = 300, 0.01, 0.1
    start = np.array([0, 0, 0, 1.0])  # a_y = 0.30 m/s²
    kin = bicycle.simulate_kinematic(start, np.zeros(n), np.full(n, phi), dt)
    st_ = bicycle.rear_axle_from_single_track(
        bicycle.simulate_single_track(bicycle.single_track_from_rear_axle(start, phi), np.zeros(n), np.full(n, phi), dt))
    err = np.hypot(*(kin[:, :2] - st_[:, :2]).T).max()
    print(f"ST vs kinematic after 3 m at a_y 0.3 m/s²: {100 * err:.2f} cm")
    assert err < 0.05, err  # slip angles of a few mrad: a few cm over 3 m


def test_single_track_is_kinematic_below_half_a_metre_per_second():
    state = bicycle.single_track_from_rear_axle([0, 0, 0.3, 0.4], 0.2)
    f = bicycle.single_track_derivative(state, 0.0, 0.0)
    assert math.isclose(f[4], 0.4 * math.tan(0.2) / L) and f[6] == 0.0
    fast = bicycle.single_track_derivative(bicycle.single_track_from_rear_axle([0, 0, 0.3, 0.6], 0.2), 0.0, 0.0)
    assert fast[6] != 0.0


def test_single_track_reproduces_f1tenth_gym_reverse_full_lock_divergence():
    # f1tenth_gym issue #53: the ST model's yaw rate explodes in reverse at full lock.
    n = 300
    start = bicycle.single_track_from_rear_axle([0, 0, 0, -2.0], P.steer_max)
    with np.errstate(all="ignore"):
        states = bicycle.simulate_single_track(start, np.zeros(n), np.full(n, P.steer_max), 0.01)
    peak = np.nanmax(np.abs(states[:, 5]))
    print(f"ST yaw rate in reverse at full lock reaches {peak:.3g} rad/s")
    assert not np.isfinite(peak) or peak > 1e3


@pytest.mark.parametrize("speed, phi", [(2.0, 0.05), (3.0, 0.03), (4.0, -0.02)])
def test_linear_steady_state_equals_a_long_single_track_integration_at_small_steer(speed, phi):
    n, dt = 1000, 0.01  # 10 s: the yaw modes (≈ −27 and −55 1/s at 2 m/s) have long died out
    start = bicycle.single_track_from_rear_axle([0, 0, 0, speed], phi)
    final = bicycle.simulate_single_track(start, np.zeros(n), np.full(n, phi), dt)[-1]
    v, r, beta = final[3], final[5], final[6]
    K, g = P.understeer_gradient(), bicycle.G
    # ST's own small-angle form (φ for tan φ) holds to the integration's precision ...
    assert math.isclose(r, speed * phi / (L + K * speed ** 2 / g), rel_tol=1e-6), r
    # ... and the exact-geometry form differs by tan φ / φ − 1 (0.08 % at φ = 0.05)
    exact = float(bicycle.steady_state_yaw_rate(speed, phi))
    assert math.isclose(r, exact, rel_tol=1.01 * (math.tan(abs(phi)) / abs(phi) - 1)), (r, exact)
    # rear axle: lateral velocity v sin β − lr·r along the heading's normal, outward of the turn
    beta_rear = math.atan2(v * math.sin(beta) - P.lr * r, v * math.cos(beta))
    expected = float(bicycle.steady_state_rear_sideslip(v * r))
    print(f"v {speed} φ {phi}: r {r:.6f} (exact form {exact:.6f}), β_r {math.degrees(beta_rear):+.4f}° "
          f"(formula {math.degrees(expected):.4f}°)")
    assert math.copysign(1, beta_rear) == -math.copysign(1, r)
    assert math.isclose(abs(beta_rear), expected, rel_tol=2e-3), (beta_rear, expected)


def test_understeer_gradient_is_0p0273_rad_per_g_and_slows_the_yaw_gain_3p3pct_at_2_m_s():
    # REFERENCE.md "Tyres with slip": K ≈ 0.0273 rad/g; ST's yaw gain at 2 m/s 3.3 % below kinematic
    assert math.isclose(P.understeer_gradient(), 0.0273, abs_tol=5e-5)
    ratio = float(bicycle.steady_state_yaw_rate(2.0, 0.1)) / (2.0 * math.tan(0.1) / L)
    assert math.isclose(1 - ratio, 0.033, abs_tol=5e-4), 1 - ratio


def test_linear_single_track_has_the_reference_yaw_modes_and_the_steady_state():
    # REFERENCE.md: at 2 m/s the ST model's yaw modes are about −27.5 and −55 1/s
    a, b = bicycle.linear_single_track(2.0)
    eig = np.sort(np.linalg.eigvals(a).real)
    assert eig[0] == pytest.approx(-55.0, abs=0.5) and eig[1] == pytest.approx(-27.5, abs=0.3)
    assert np.abs(eig[2:]).max() < 1e-9  # the lane's double integrator
    # its (v_y, r) steady state is `steady_state_yaw_rate` (small angle) and −`steady_state_rear_sideslip`
    v_y, r = np.linalg.solve(a[2:, 2:], -b[2:, 0] * 0.05)
    assert r == pytest.approx(2.0 * 0.05 / (L + P.understeer_gradient() * 4.0 / bicycle.G), rel=1e-9)
    assert v_y / 2.0 == pytest.approx(-float(bicycle.steady_state_rear_sideslip(2.0 * r)), rel=1e-9)


def test_the_input_limits_give_numbers_and_arrays_one_rule():
    """limit_accel and steer_rate_step: one rule each, compiled by numba for numbers and as a ufunc for arrays; both
    give the rule's values (the power limit, the speed limits, the rate), NaN passed on."""
    rng = np.random.default_rng(0)
    speeds = np.r_[rng.uniform(-6, 25, 200), P.v_switch, P.speed_max, P.speed_min, 0.0]
    accels = rng.uniform(-15, 15, speeds.size)
    arrays = bicycle.limit_accel(speeds, accels)
    numbers = np.array([bicycle.limit_accel(s, a) for s, a in zip(speeds.tolist(), accels.tolist())])
    print("max |arrays − numbers| of limit_accel:", np.abs(arrays - numbers).max())
    assert np.allclose(arrays, numbers, rtol=1e-14, atol=0.0)
    assert bicycle.limit_accel(1.0, 100.0) == P.accel_max
    assert bicycle.limit_accel(2 * P.v_switch, 100.0) == pytest.approx(P.accel_max / 2, rel=1e-12)
    assert bicycle.limit_accel(P.speed_max, 1.0) == 0.0 and bicycle.limit_accel(P.speed_min, -1.0) == 0.0
    with np.errstate(invalid="ignore"):  # numpy reports the ufunc's comparisons with NaN; the worlds ignore it too
        assert math.isnan(bicycle.limit_accel(1.0, math.nan))
        assert np.isnan(bicycle.limit_accel(np.ones(2), math.nan)).all()
    dt, current, target = 0.02, rng.uniform(-0.4, 0.4, 100), rng.uniform(-0.4, 0.4, 100)
    arrays = bicycle.steer_rate_step(current, target, dt)
    numbers = np.array([bicycle.steer_rate_step(c, t, dt) for c, t in zip(current.tolist(), target.tolist())])
    assert np.allclose(arrays, numbers, rtol=1e-14, atol=1e-17)
    assert np.all(np.abs(arrays - current) <= P.steer_rate_max * dt * (1 + 1e-12))
    assert bicycle.steer_rate_step(0.0, 1e-3, dt) == 1e-3 and isinstance(bicycle.steer_rate_step(0.0, 1.0, dt), float)


def test_one_state_and_a_batch_step_the_same_jitted_equations():
    """The jitted models (numba, one function each) of one state and of a batch of 5: each row as alone, within
    1e-15 relative (the same compiled loop; no test of bits between CPUs); and the ST model's kinematic branch."""
    rng = np.random.default_rng(1)
    states = bicycle.single_track_from_rear_axle(np.c_[rng.normal(size=(5, 3)), rng.uniform(0.1, 5, 5)],
                                                 rng.uniform(-0.3, 0.3, 5))
    rates, accel = rng.uniform(-3, 3, 5), rng.uniform(-5, 5, 5)
    batch = bicycle.single_track_derivative(states, rates, accel)
    for i in range(5):
        alone = bicycle.single_track_derivative(states[i], rates[i], accel[i])
        assert np.allclose(alone, batch[i], rtol=1e-15, atol=0.0)
    assert batch.shape == (5, 7) and np.isfinite(batch).all()
    assert bicycle.kinematic_derivative(np.zeros((2, 3, 4)), 1.0, 0.1).shape == (2, 3, 4)


def test_the_rules_numba_caches_load_in_either_order(tmp_path):
    # njit and vectorize of one function shared one cache entry: a process that loaded one after the other had
    # compiled died of a segmentation fault. Each order, twice (compiled, then loaded), on a cache of its own.
    import os
    import subprocess
    import sys

    script = ("import numpy as np; from pgmj.reference import bicycle as b\n"
              "calls = {'arrays': lambda: float(b.limit_accel(np.array([1.0]), np.array([2.0]))[0])"
              " + float(b.steer_rate_step(np.zeros(1), np.ones(1), 0.1)[0]),"
              " 'numbers': lambda: b.limit_accel(1.0, 2.0) + b.steer_rate_step(0.0, 1.0, 0.1)}\n"
              "import sys; print(sum(calls[name]() for name in sys.argv[1:]))\n")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}
    for order in (("arrays", "numbers"), ("numbers", "arrays")) * 2:
        done = subprocess.run([sys.executable, "-c", script, *order], env=env, capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, (order, done.returncode, done.stderr[-2000:])
        assert abs(float(done.stdout) - 2 * (2.0 + 0.32)) < 1e-12
