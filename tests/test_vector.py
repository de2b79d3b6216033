"""The native vector env (`pgmj.tasks.vector.TaskVectorEnv`) against Gymnasium's SyncVectorEnv of the single
env, step by step and bit for bit, through autoresets, time limits and seeds; its spaces and metadata."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.vector import AutoresetMode

import pgmj  # noqa: F401  (registers the ids)
from pgmj.tasks.gym_ids import GYM_IDS, VECTOR_IDS
from pgmj.tasks.vector import TaskVectorEnv


@pytest.mark.parametrize("gym_id,threads,num_envs", [(gym_id, 2, 9) for gym_id in VECTOR_IDS]
                         + [("pgmj/CartPole-v1", 1, 9), ("pgmj/CartPole-v1", 2, 3)])  # 3 < POOL_MIN_ENVS: no pool
def test_native_vector_env_steps_as_sync_vector_env_bit_for_bit(gym_id, threads, num_envs):
    native = TaskVectorEnv(*GYM_IDS[gym_id][:2], num_envs=num_envs, max_episode_steps=30, threads=threads)
    sync = gymnasium.make_vec(gym_id, num_envs=num_envs, vectorization_mode="sync", max_episode_steps=30)
    assert isinstance(native, gymnasium.vector.VectorEnv)
    assert native.single_observation_space == sync.single_observation_space
    assert native.single_action_space == sync.single_action_space
    assert native.observation_space == sync.observation_space and native.action_space == sync.action_space
    assert native.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    for seed in (5, None):
        first = native.reset(seed=seed)
        expected = sync.reset(seed=seed)
        if seed is not None:
            assert data_equivalence(first, expected, exact=True)
        else:  # unseeded: each env goes on from its own stream; the two runs' streams differ, so align them
            native.reset(seed=17)
            sync.reset(seed=17)
        sync.action_space.seed(3)
        ends = 0
        for _ in range(80):
            actions = sync.action_space.sample()
            result, expected = native.step(actions), sync.step(actions)
            assert data_equivalence(result[:4], expected[:4], exact=True)
            if not isinstance(expected[0], dict):
                assert result[0].dtype == expected[0].dtype
            assert result[2].dtype == bool
            ends += int(np.sum(result[2] | result[3]))
        assert ends >= num_envs  # autoresets were compared
    native.close()
    sync.close()


def test_make_vec_defaults_to_the_native_env_for_every_id():
    for gym_id, (*_, max_steps, _threshold) in GYM_IDS.items():
        envs = gymnasium.make_vec(gym_id, num_envs=2, vectorization_mode="vector_entry_point")
        assert isinstance(envs.unwrapped, TaskVectorEnv) and envs.unwrapped.max_episode_steps == max_steps
        assert envs.spec.max_episode_steps == max_steps
        observations, _ = envs.reset(seed=[5, 6])
        assert envs.observation_space.contains(observations)
        envs.step(envs.action_space.sample())
        envs.close()
    default = gymnasium.make_vec("pgmj/CartPole-v1", num_envs=2)
    assert isinstance(default.unwrapped, TaskVectorEnv)
    default.close()


@pytest.mark.parametrize("gym_id", ["pgmj/CartPole-v1", "pgmj/BicycleRace-v0"])
def test_a_list_of_seeds_seeds_each_env_as_sync_vector_env_does(gym_id):
    native = gymnasium.make_vec(gym_id, num_envs=3, vectorization_mode="vector_entry_point")
    sync = gymnasium.make_vec(gym_id, num_envs=3, vectorization_mode="sync")
    first, expected = native.reset(seed=[5, 6, 7])[0], sync.reset(seed=[5, 6, 7])[0]
    assert data_equivalence(first, expected, exact=True)
    assert not np.array_equal(first[0], first[1])  # each env its own seed
    assert data_equivalence(native.reset(seed=5)[0], first, exact=True)  # s: s, s + 1, s + 2, as SyncVectorEnv
    with pytest.raises(ValueError, match="3 ints"):
        native.reset(seed=[1, 2])
    native.close()
    sync.close()


def test_each_race_env_drives_its_own_track_as_the_single_env_on_that_track():
    from pgmj.tasks.gym_env import TaskEnv

    tracks = ["alder", "ginkgo"]
    envs = TaskVectorEnv("f1tenth", "race", num_envs=2, max_episode_steps=50, tracks=tracks)
    singles = [TaskEnv("f1tenth", "race", track=track) for track in tracks]
    observations, _ = envs.reset(seed=[3, 4])
    for i, single in enumerate(singles):
        np.testing.assert_array_equal(observations[i], single.reset(seed=3 + i)[0])
    actions = np.array([[2.0, 0.1], [2.0, -0.1]])
    for _ in range(20):
        observations, rewards, *_ = envs.step(actions)
        for i, single in enumerate(singles):
            alone = single.step(actions[i])
            np.testing.assert_array_equal(observations[i], alone[0])
            assert rewards[i] == alone[1]
    # the curvature ahead (indices 8-15) differs between the two tracks' starts
    assert not np.array_equal(observations[0][8:], observations[1][8:])
    with pytest.raises(ValueError, match="2 tracks"):
        TaskVectorEnv("f1tenth", "race", num_envs=2, tracks=["alder"])
    envs.close()


def test_returned_arrays_are_not_reused_between_steps():
    envs = TaskVectorEnv("cartpole", "balance", num_envs=4, max_episode_steps=500)
    observations, _ = envs.reset(seed=0)
    kept = observations.copy()
    step = envs.step(np.ones(4, np.int64))
    assert data_equivalence(observations, kept, exact=True) and step[0] is not observations
    envs.close()


@pytest.mark.parametrize("actions", [np.array([0, 1, 2, 0]), np.array([0, 1]), np.array([0.5, 1, 0, 1])])
def test_bad_actions_raise_value_error(actions):
    envs = TaskVectorEnv("cartpole", "balance", num_envs=4, max_episode_steps=500)
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        envs.step(actions)
    envs.close()


def test_an_env_that_blows_up_ends_with_discount_0_a_warning_and_its_last_finite_observation():
    from pgmj.tasks.base import PhysicsBlowupWarning

    envs = TaskVectorEnv("cartpole", "balance", num_envs=8, max_episode_steps=500, threads=1)  # the batched engine
    observations, _ = envs.reset(seed=0)
    observations, *_ = envs.step(np.ones(8, np.int64))
    envs._batch.engine._datas[1].qvel[1] = np.inf  # noqa: SLF001  (the physics of env 1, broken from outside)
    with pytest.warns(PhysicsBlowupWarning):
        after, rewards, terminated, truncated, _ = envs.step(np.ones(8, np.int64))
    assert terminated.tolist() == [False, True] + [False] * 6 and rewards[1] == 0.0
    np.testing.assert_array_equal(after[1], observations[1])
    envs.close()


def test_the_batched_engine_steps_the_tasks_with_batched_rules_on_mujoco_and_the_others_env_by_env():
    """From `BATCHED_MIN_ENVS` envs a task with batched rules on MuJoCo steps on the batched engine; below, and any
    other task at any size, as its own single envs (one env: the single env itself)."""
    from pgmj.tasks import base, load
    from pgmj.tasks.vector import BATCHED_MIN_ENVS, BatchedEngine, EnvBatch, EnvEngine

    for domain, task, *_ in GYM_IDS.values():
        env = load(domain, task)
        batched_rules = isinstance(env, base.Environment) and env.task.batched
        small = EnvBatch(domain, task, num_envs=BATCHED_MIN_ENVS - 1)
        assert not isinstance(small.engine, BatchedEngine)
        assert isinstance(small.engine, EnvEngine)
        small.close()
        if batched_rules:
            batch = EnvBatch(domain, task, num_envs=BATCHED_MIN_ENVS)
            assert isinstance(batch.engine, BatchedEngine)
            batch.close()


def test_cleanrl_ppo_script_learns_the_same_on_the_native_and_the_sync_vector_env():
    import pathlib
    import subprocess
    import sys

    script = pathlib.Path(__file__).resolve().parents[1] / "scripts" / "cleanrl_ppo.py"
    outputs = []
    for mode in ("vector_entry_point", "sync"):
        result = subprocess.run([sys.executable, str(script), "--total-timesteps", "1024", "--num-envs", "4",
                                 "--vectorization-mode", mode], capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        assert "SPS:" in result.stdout
        outputs.append([line for line in result.stdout.splitlines() if "episodic_return" in line])
    assert outputs[0] and outputs[0] == outputs[1]  # the same envs, step for step: the same learning


def test_the_batch_gives_each_race_env_its_own_step_info():
    from pgmj.tasks.gym_env import TaskEnv
    from pgmj.tasks.vector import EnvBatch

    batch = EnvBatch("f1tenth", "race", 2, max_episode_steps=100)
    single = TaskEnv("f1tenth", "race")
    batch.reset_env(0, 1)
    batch.reset_env(1, 2)
    single.reset(seed=2)
    for _ in range(30):
        batch.step([1], np.array([[3.0, 0.0]]))  # env 1 drives, env 0 stands
        info = single.step(np.array([3.0, 0.0]))[4]
    assert batch.step_info(1) == info and batch.step_info(1)["progress"] > 0.5
    assert batch.step_info(0)["progress"] == 0.0
    batch.close()
