"""The Gymnasium ids (pgmj.tasks.gym_env.TaskEnv): check_env-clean, terminated vs truncated as dm_env's discounts say."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pgmj  # noqa: F401  (registers the ids)
from pgmj.tasks.gym_ids import GYM_IDS

CARTPOLE_IDS = [gym_id for gym_id, (domain, *_) in GYM_IDS.items() if domain == "cartpole"]


@pytest.mark.parametrize("gym_id", CARTPOLE_IDS)
def test_check_env_passes(gym_id):
    env = gymnasium.make(gym_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("gym_id,steps,threshold", [("pgmj/CartPole-v0", 200, 195), ("pgmj/CartPole-v1", 500, 475)])
def test_registration_matches_gym(gym_id, steps, threshold):
    spec = gymnasium.spec(gym_id)
    assert spec.reward_threshold == threshold
    env = gymnasium.make(gym_id, theta_threshold=1e9, x_threshold=1e9)
    env.reset(seed=0)
    for count in range(1, steps + 1):
        _, reward, terminated, truncated, _ = env.step(count % 2)
        if terminated or truncated:
            break
    assert (count, terminated, truncated) == (steps, False, True)


def test_fall_is_terminated():
    env = gymnasium.make("pgmj/CartPole-v1")
    observation, _ = env.reset(seed=0)
    assert observation.shape == (4,) and observation.dtype == np.float64
    for _ in range(200):
        observation, reward, terminated, truncated, _ = env.step(1)
        if terminated or truncated:
            break
    assert terminated and not truncated and reward == 1.0


def test_reset_seed_is_reproducible():
    env = gymnasium.make("pgmj/CartPole-v1")
    first, _ = env.reset(seed=123)
    again, _ = env.reset(seed=123)
    np.testing.assert_array_equal(first, again)


def test_rgb_array_render_is_an_image():
    env = gymnasium.make("pgmj/CartPole-v1", render_mode="rgb_array", render_kwargs={"height": 60, "width": 80})
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (60, 80, 3) and frame.dtype == np.uint8 and frame.std() > 1
    env.close()


def test_out_of_spec_action_raises_value_error():
    env = gymnasium.make("pgmj/CartPole-v1")
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(2)
