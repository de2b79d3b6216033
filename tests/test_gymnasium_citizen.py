"""pgmj's ids as Gymnasium users meet them: vectorised with make_vec, and trained by Stable-Baselines3."""

import importlib.util
import pathlib
import subprocess
import sys

import gymnasium
import numpy as np
import pytest

import pgmj  # noqa: F401  (registers the ids)
from pgmj.tasks.gym_ids import GYM_IDS

REPO = pathlib.Path(__file__).resolve().parents[1]
HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None


@pytest.mark.parametrize("mode", ["sync", "async"])
@pytest.mark.parametrize("gym_id", sorted(GYM_IDS))
def test_make_vec_steps_four_envs(gym_id, mode):
    envs = gymnasium.make_vec(gym_id, num_envs=4, vectorization_mode=mode)
    try:
        observations, _ = envs.reset(seed=0)
        again, _ = envs.reset(seed=0)
        first = observations if not isinstance(observations, dict) else observations[next(iter(observations))]
        assert len(first) == 4
        np.testing.assert_equal(observations, again)  # seeded resets repeat
        envs.action_space.seed(0)
        for _ in range(3):
            observations, rewards, terminated, truncated, _ = envs.step(envs.action_space.sample())
        assert rewards.shape == terminated.shape == truncated.shape == (4,)
        flat = np.concatenate([np.ravel(v) for v in (observations.values() if isinstance(observations, dict)
                                                      else [observations])])
        assert np.isfinite(flat).all()
    finally:
        envs.close()


@pytest.mark.skipif(not HAS_SB3, reason="stable-baselines3 is not installed")
@pytest.mark.parametrize("gym_id", sorted(GYM_IDS))
def test_sb3_check_env_passes(gym_id):
    from stable_baselines3.common.env_checker import check_env

    env = gymnasium.make(gym_id)
    check_env(env, warn=False)
    env.close()


@pytest.mark.skipif(not HAS_SB3, reason="stable-baselines3 is not installed")
def test_sb3_ppo_example_script_trains_and_evaluates(tmp_path):
    result = subprocess.run([sys.executable, str(REPO / "scripts" / "sb3_ppo.py"), "--env", "pgmj/CartPole-v1",
                             "--timesteps", "256", "--eval-episodes", "2", "--out", str(tmp_path / "ppo.zip")],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "ppo.zip").is_file()
    assert "mean return" in result.stdout
