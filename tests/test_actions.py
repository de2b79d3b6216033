"""Actions at the bounds: one float32 ulp past a bound is the bound (a float32 ``tanh(x) * high`` policy lands
there), farther is the one-sentence ValueError; every Box id has a [-1, 1] variant that SB3's checker accepts."""

import warnings

import gymnasium
import numpy as np
import pytest
from dm_env import specs

import pgmj  # noqa: F401  (registers the ids)
from pgmj.tasks.base import check_actions, check_bounded_action
from pgmj.tasks.gym_ids import GYM_IDS, NORMALIZED_IDS

RACE_SPEC = specs.BoundedArray((2,), np.float64, minimum=(-9.51, -0.4189), maximum=(9.51, 0.4189))


def test_a_float32_action_at_the_bound_is_the_bound():
    high = np.float32(9.51)
    assert float(high) > 9.51  # 9.510000228: the float64 bound is below it
    action = check_bounded_action(np.array([high, -np.float32(0.4189)]), RACE_SPEC)
    np.testing.assert_array_equal(action, [9.51, -0.4189])
    assert action.dtype == np.float64


def test_a_float32_tanh_policy_at_saturation_steps_every_box_id():
    for gym_id in NORMALIZED_IDS.values():
        env = gymnasium.make(gym_id)
        env.reset(seed=0)
        high = env.action_space.high.astype(np.float32)
        saturated = np.tanh(np.full(high.shape, 30.0, dtype=np.float32))
        assert saturated.dtype == np.float32 and np.all(saturated == 1.0)
        env.step(saturated * high)  # above the float64 bound by < 1 float32 ulp: taken as the bound
        env.step(-saturated * high)
        env.close()


@pytest.mark.parametrize("ulps", [2, 1000])
def test_an_action_beyond_one_float32_ulp_is_refused_in_one_sentence(ulps):
    high = np.float32(9.51)
    beyond = float(high) + ulps * float(np.spacing(high))
    with pytest.raises(ValueError, match=r"^action \[.*\] is outside the bounds \[\[-9.51, -0.4189\], "
                                         r"\[9.51, 0.4189\]\]$"):
        check_bounded_action([beyond, 0.0], RACE_SPEC)
    with pytest.raises(ValueError, match="outside the bounds"):
        check_bounded_action([0.0, -0.4189 - ulps * float(np.spacing(np.float32(0.4189)))], RACE_SPEC)



@pytest.mark.parametrize("gym_id", ["pgmj/F1TenthRace-v0", "pgmj/F1TenthLaneContinuous-v0", "pgmj/BicycleRace-v0"])
def test_the_native_vector_env_takes_a_float32_action_at_the_bound_and_refuses_one_beyond(gym_id):
    """The batched check (`check_actions`, the vector env's and training's) has the single env's rule."""
    envs = gymnasium.make_vec(gym_id, num_envs=2)
    envs.reset(seed=0)
    high = envs.single_action_space.high.astype(np.float32)
    envs.step(np.stack([high, -high]))  # one float32 ulp past the float64 bounds: the bounds
    beyond = high.astype(np.float64) + 2 * np.spacing(high).astype(np.float64)
    with pytest.raises(ValueError, match="outside the bounds"):  # the batched check or, per env, the single one
        envs.step(np.stack([beyond, -high]))
    envs.close()
    spec = specs.BoundedArray((2,), np.float64, minimum=(-9.51, -0.4189), maximum=(9.51, 0.4189))
    np.testing.assert_array_equal(check_actions(np.float32([[9.51, -0.4189]] * 3), spec, 3), [[9.51, -0.4189]] * 3)

def test_the_normalized_variants_are_every_box_id():
    boxes = set()
    for gym_id in GYM_IDS:
        env = gymnasium.make(gym_id)
        if isinstance(env.action_space, gymnasium.spaces.Box):
            boxes.add(gym_id)
        env.close()
    print("Box ids:", sorted(boxes))
    assert set(NORMALIZED_IDS.values()) == boxes


@pytest.mark.parametrize("gym_id", sorted(NORMALIZED_IDS))
def test_a_normalized_id_maps_minus_one_and_one_to_its_raw_bounds(gym_id):
    raw = gymnasium.make(NORMALIZED_IDS[gym_id]).action_space
    env = gymnasium.make(gym_id)
    assert env.action_space == gymnasium.spaces.Box(-1.0, 1.0, raw.shape, np.float32)
    assert env.unwrapped.action_space == raw
    for unit, bound in ((1.0, raw.high), (-1.0, raw.low)):
        np.testing.assert_allclose(env.action(np.full(raw.shape, unit)), bound, rtol=0, atol=1e-12)
    env.reset(seed=0)
    env.step(np.ones(raw.shape, dtype=np.float32))  # the ends of [-1, 1], in float32, step
    env.step(-np.ones(raw.shape, dtype=np.float32))
    with pytest.raises(ValueError, match=r"^action must be \(\d,\) values in \[-1, 1\], got \[1.5"):
        env.step(np.full(raw.shape, 1.5))
    env.close()


def test_sb3_check_env_gives_no_action_space_warning_on_a_normalized_id():
    env_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings(record=True) as raw_warnings:
        warnings.simplefilter("always")
        env_checker.check_env(gymnasium.make("pgmj/F1TenthRace-v0").unwrapped)
    with warnings.catch_warnings(record=True) as unit_warnings:
        warnings.simplefilter("always")
        env_checker.check_env(gymnasium.make("pgmj/F1TenthRaceNormalized-v0"))
    def about_actions(caught):
        return [str(w.message) for w in caught if "action space" in str(w.message).lower()]
    print("raw:", about_actions(raw_warnings), "\nnormalized:", about_actions(unit_warnings))
    assert about_actions(raw_warnings)  # SB3 asks for a symmetric, normalised Box
    assert not about_actions(unit_warnings)


def test_a_normalized_id_round_trips_its_json_spec():
    spec = gymnasium.envs.registration.EnvSpec.from_json(gymnasium.spec("pgmj/F1TenthRaceNormalized-v0").to_json())
    env = gymnasium.make(spec)
    assert env.action_space.high.tolist() == [1.0, 1.0]
    env.close()
