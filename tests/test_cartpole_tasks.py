"""The cart-pole tasks: Gym's semantics, bad input refused, blow-ups detected."""

import math
import warnings

import numpy as np
import pytest
from dm_env import specs
from hypothesis import given, settings
from hypothesis import strategies as st

import pgmj
from pgmj import tasks
from pgmj.tasks import base, cartpole


def test_all_tasks_lists_the_cartpole_tasks():
    assert {("cartpole", t) for t in ("balance", "balance_v0", "balance_continuous", "swingup")} <= set(
        pgmj.ALL_TASKS)


@pytest.mark.parametrize("domain,task", [("nope", "balance"), ("cartpole", "nope")])
def test_unknown_domain_or_task_names_the_valid_ones(domain, task):
    with pytest.raises(ValueError, match="valid") as error:
        tasks.load(domain, task)
    assert ("balance" in str(error.value)) or ("cartpole" in str(error.value))


def test_balance_specs_and_start():
    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
    assert isinstance(env.action_spec(), specs.DiscreteArray) and env.action_spec().num_values == 2
    timestep = env.reset()
    state = timestep.observation["state"]
    assert state.dtype == np.float64 and state.shape == (4,)
    assert np.all(np.abs(state) <= 0.05)
    np.testing.assert_array_equal(state, env.physics.gym_state())


def test_push_directions():
    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
    env.reset()
    x_dot = env.step(1).observation["state"][1]
    env.reset()
    assert x_dot > env.step(0).observation["state"][1]


def test_fall_terminates_with_discount_0_and_reward_1():
    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
    env.reset()
    steps = 0
    while True:
        timestep = env.step(1)
        steps += 1
        if timestep.last():
            break
    assert timestep.discount == 0.0 and timestep.reward == 1.0
    assert abs(timestep.observation["state"][2]) > cartpole.GYM.theta_threshold
    assert 5 < steps < 100


@pytest.mark.parametrize("task,steps", [("balance", 500), ("balance_v0", 200)])
def test_time_limit_truncates_with_discount_1(task, steps):
    env = tasks.load("cartpole", task, task_kwargs={"random": 0, "theta_threshold": 1e9, "x_threshold": 1e9})
    env.reset()
    count = 0
    while True:
        timestep = env.step(count % 2)
        count += 1
        if timestep.last():
            break
    assert count == steps and timestep.discount == 1.0


def test_thresholds_are_task_kwargs():
    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0, "theta_threshold": math.radians(15)})
    assert env.task.theta_threshold == pytest.approx(math.radians(15))
    with pytest.raises(ValueError, match="theta_threshold"):
        tasks.load("cartpole", "balance", task_kwargs={"theta_threshold": -1.0})


BAD_ACTIONS = [("balance", a) for a in (2, -1, float("nan"), float("inf"), 0.5, np.array([0, 1]), "left", None)]
BAD_ACTIONS += [("balance_continuous", a) for a in ([11.0], [-10.5], [float("nan")], [float("inf")], [1.0, 2.0], 3.0,
                                                     ["x"])]


@pytest.mark.parametrize("task,action", BAD_ACTIONS)
def test_bad_action_raises_before_physics(task, action):
    env = tasks.load("cartpole", task, task_kwargs={"random": 0})
    env.reset()
    before = env.physics.get_state().copy()
    with pytest.raises(ValueError):
        env.step(action)
    np.testing.assert_array_equal(env.physics.get_state(), before)


def test_numpy_integer_and_integral_float_actions_are_accepted():
    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
    env.reset()
    for action in (np.int64(1), np.int32(0), np.array(1), 1.0):
        env.step(action)


def test_non_finite_state_ends_episode_with_warning_and_finite_observation():
    env = tasks.load("cartpole", "balance", task_kwargs={"random": 0})
    env.reset()
    env.step(1)
    env.physics.data.qvel[1] = np.inf
    with pytest.warns(base.PhysicsBlowupWarning):
        timestep = env.step(0)
    assert timestep.last() and timestep.discount == 0.0
    assert np.all(np.isfinite(timestep.observation["state"]))
    assert env.step(0).first()  # the next step starts a new episode


def test_swingup_starts_down_with_reward_in_unit_interval_and_no_early_termination():
    env = tasks.load("cartpole", "swingup", task_kwargs={"random": 0})
    timestep = env.reset()
    assert abs(abs(timestep.observation["state"][2]) - math.pi) < 0.1
    rng = np.random.default_rng(0)
    count = 0
    while not timestep.last():
        timestep = env.step(rng.uniform(-10, 10, size=1))
        assert 0.0 <= timestep.reward <= 1.0
        count += 1
    assert count == cartpole.SWINGUP_STEPS and timestep.discount == 1.0


def test_same_seed_same_episode():
    def episode(seed):
        env = tasks.load("cartpole", "balance", task_kwargs={"random": seed})
        states = [env.reset().observation["state"]]
        for i in range(30):
            timestep = env.step(i % 2)
            states.append(timestep.observation["state"])
            if timestep.last():
                break
        return np.array(states)
    np.testing.assert_array_equal(episode(7), episode(7))
    assert not np.array_equal(episode(7), episode(8))


@settings(max_examples=25, deadline=None)
@given(task=st.sampled_from(["balance", "balance_continuous", "swingup"]),
       seed=st.integers(0, 2**31 - 1),
       actions=st.lists(st.floats(-10, 10, allow_nan=False), min_size=1, max_size=300))
def test_every_observation_is_finite(task, seed, actions):
    env = tasks.load("cartpole", task, task_kwargs={"random": seed})
    timestep = env.reset()
    with warnings.catch_warnings():
        warnings.simplefilter("error", base.PhysicsBlowupWarning)
        for value in actions:
            action = int(value > 0) if task == "balance" else np.array([value])
            timestep = env.step(action)
            assert np.all(np.isfinite(timestep.observation["state"]))
            assert np.isfinite(timestep.reward)
            if timestep.last():
                timestep = env.reset()


def test_the_instability_slice_counts_exactly_mujocos_three_instability_warnings():
    indices = range(base.INSTABILITY_SLICE.start, base.INSTABILITY_SLICE.stop)
    assert sorted(indices) == sorted(int(w) for w in base.INSTABILITY_WARNINGS)
