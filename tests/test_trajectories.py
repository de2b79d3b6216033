"""Every task's step, the dm_env one and the Gymnasium ids', against the trajectories recorded for its domain
(tests/trajectories.py: the cart-pole's at 5e15184, the car's at c802165): the same actions give the same episode
ends exactly, and observations and rewards within `trajectories.tolerance`, KERNEL_ULPS · eps · (S · (1 + n · G) + R),
the bound on what numpy's CPU-chosen kernels can change (the module doc derives it: S the array's scale, n the
longest episode, G the rollout's amplification measured here by a kicked twin, R a track reading's condition).
The recording was made on an AVX2 CPU; on AVX-512 the car's observations differ by up to 6e-14 (checked on one
machine both ways with `NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"`). Bit for bit is asserted only between two
runs of one code path in this process."""

import gymnasium
import numpy as np
import pytest

import pgmj  # noqa: F401  (registers the ids)
from trajectories import DM_CASES, FLOAT_KEYS, GYM_CASES, RECORDED_AT, dm_environment, fixture, fixture_models, \
    growth, gym_domain, kicked, longest_episode, reading_condition, recorded_choice, run_dm, run_gym, tolerance, \
    vehicle_hash

RECORDED = {domain: dict(np.load(fixture(domain))) for domain in RECORDED_AT}


def _skip_if_the_car_changed(domain):
    if domain == "f1tenth" and str(RECORDED[domain]["vehicle_hash"]) != vehicle_hash():
        pytest.skip("pgmj.reference.vehicle.F1TENTH is not the table the car's trajectories were recorded with "
                    "(tests/trajectories.py: re-record them at a commit whose step is trusted)")


def _recorded(domain, name):
    return {key.partition("/")[2]: value for key, value in RECORDED[domain].items() if key.startswith(name + "/")}


def _compare(name, expected, result, again, twin, reading):
    """Exact keys exactly; FLOAT_KEYS within `tolerance`; `again` (the same code path) bit for bit."""
    for key in expected:
        assert np.array_equal(again[key], result[key], equal_nan=True), f"{key}: two runs in one process differ"
        assert result[key].shape == expected[key].shape, key
        if key not in FLOAT_KEYS:
            assert np.array_equal(result[key], expected[key], equal_nan=True), key
    amplification, steps = growth(expected, twin), longest_episode(expected["rewards"])
    for key in FLOAT_KEYS:
        bound = tolerance(expected[key], steps, amplification, reading if key == "observations" else 0.0)
        worst = float(np.nanmax(np.abs(result[key] - expected[key]), initial=0.0))
        print(f"{name} {key}: max |Δ| {worst:.2g} ≤ {bound:.2g} (n {steps}, G {amplification:.3g}, R {reading:.3g})")
        assert worst <= bound, f"{key}: max difference {worst:.3g} over the bound {bound:.3g}"


@pytest.mark.parametrize("name", list(DM_CASES))
def test_dm_env_step_repeats_the_recorded_trajectory_within_the_kernels_rounding(name):
    _skip_if_the_car_changed(DM_CASES[name][0])
    expected = _recorded(DM_CASES[name][0], name)
    with fixture_models():
        env = dm_environment(name)
        choose = recorded_choice(expected["actions"], hasattr(env.action_spec(), "num_values"))
        result, again = run_dm(env, choose), run_dm(env, choose)
        twin = run_dm(env, kicked(choose, lambda: env.physics))
        reading = reading_condition(env)
    _compare(name, expected, result, again, twin, reading)
    assert set(expected["discounts"][expected["kinds"] == 2]) == {0.0, 1.0} or name in ("swingup", "drive slip", "balance_500")


@pytest.mark.parametrize("name", list(GYM_CASES))
def test_gymnasium_id_repeats_the_recorded_trajectory_within_the_kernels_rounding(name):
    gym_id, kwargs = GYM_CASES[name]
    _skip_if_the_car_changed(gym_domain(gym_id))
    expected = _recorded(gym_domain(gym_id), name)
    with fixture_models():
        env = gymnasium.make(gym_id, **kwargs)
        choose = recorded_choice(expected["actions"], isinstance(env.action_space, gymnasium.spaces.Discrete))
        result, again = run_gym(env, choose), run_gym(env, choose)
        twin = run_gym(env, kicked(choose, lambda: env.unwrapped.physics))
        reading = reading_condition(env.unwrapped)
    _compare(name, expected, result, again, twin, reading)


@pytest.mark.parametrize("name", ["balance", "lane slip"])
def test_the_bound_still_sees_gravity_changed_by_one_part_in_a_million(name):
    """The tolerance is rounding's, not a physics change's: g · (1 + 1e-6) moves the observations past it."""
    _skip_if_the_car_changed(DM_CASES[name][0])
    expected = _recorded(DM_CASES[name][0], name)
    with fixture_models():
        env = dm_environment(name)
        choose = recorded_choice(expected["actions"], hasattr(env.action_spec(), "num_values"))
        twin = run_dm(env, kicked(choose, lambda: env.physics))
        env.physics.model.opt.gravity[:] *= 1 + 1e-6
        result = run_dm(env, choose)
        reading = reading_condition(env)
    assert result["observations"].shape == expected["observations"].shape
    bound = tolerance(expected["observations"], longest_episode(expected["rewards"]), growth(expected, twin), reading)
    worst = float(np.max(np.abs(result["observations"] - expected["observations"])))
    print(f"{name}: g · (1 + 1e-6) moves the observations by {worst:.2g}, the bound is {bound:.2g}")
    assert worst > 10 * bound
