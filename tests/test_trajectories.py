"""Every task's step, the dm_env one and the Gymnasium ids', bit for bit the trajectories recorded for its domain
(tests/trajectories.py: the cart-pole's at 5e15184, the car's at 05b94ce): the same actions give the same
observations, rewards, discounts and episode ends."""

import gymnasium
import numpy as np
import pytest

import pgmj  # noqa: F401  (registers the ids)
from trajectories import DM_CASES, GYM_CASES, RECORDED_AT, dm_environment, fixture, fixture_models, gym_domain, \
    recorded_choice, run_dm, run_gym, vehicle_hash

RECORDED = {domain: dict(np.load(fixture(domain))) for domain in RECORDED_AT}


def _skip_if_the_car_changed(domain):
    if domain == "f1tenth" and str(RECORDED[domain]["vehicle_hash"]) != vehicle_hash():
        pytest.skip("pgmj.reference.vehicle.F1TENTH is not the table the car's trajectories were recorded with "
                    "(tests/trajectories.py: re-record them at a commit whose step is trusted)")


def _recorded(domain, name):
    return {key.partition("/")[2]: value for key, value in RECORDED[domain].items() if key.startswith(name + "/")}


@pytest.mark.parametrize("name", list(DM_CASES))
def test_dm_env_step_repeats_the_recorded_trajectory_bit_for_bit(name):
    _skip_if_the_car_changed(DM_CASES[name][0])
    expected = _recorded(DM_CASES[name][0], name)
    with fixture_models():
        env = dm_environment(name)
        discrete = hasattr(env.action_spec(), "num_values")
        result = run_dm(env, recorded_choice(expected["actions"], discrete))
    for key in ("actions", "observations", "rewards", "discounts", "kinds"):
        assert result[key].shape == expected[key].shape, key
        assert np.array_equal(result[key], expected[key], equal_nan=True), \
            f"{key}: max difference {np.nanmax(np.abs(result[key] - expected[key]))}"
    assert set(expected["discounts"][expected["kinds"] == 2]) == {0.0, 1.0} or name in ("swingup", "drive slip", "balance_500")


@pytest.mark.parametrize("name", list(GYM_CASES))
def test_gymnasium_id_repeats_the_recorded_trajectory_bit_for_bit(name):
    gym_id, kwargs = GYM_CASES[name]
    _skip_if_the_car_changed(gym_domain(gym_id))
    expected = _recorded(gym_domain(gym_id), name)
    with fixture_models():
        env = gymnasium.make(gym_id, **kwargs)
        discrete = isinstance(env.action_space, gymnasium.spaces.Discrete)
        result = run_gym(env, recorded_choice(expected["actions"], discrete))
    for key in ("actions", "observations", "rewards", "terminated", "truncated"):
        assert result[key].shape == expected[key].shape, key
        assert np.array_equal(result[key], expected[key], equal_nan=True), key
