"""The control step's bookkeeping, written once (`pgmj.tasks.base`): the physics step (`MjStep`), the blow-up rule
(`blowup`) and the time-limit rule (`at_time_limit`), used by the single env, every env of the batch
(`pgmj.tasks.vector`) and, for the last two, the bicycle worlds."""

import math
import re
import threading
import warnings

import mujoco
import numpy as np
import pytest

from pgmj.tasks import base, load
from pgmj.tasks.tyre import LoadFollowingTyre
from pgmj.tasks.vector import BatchedEngine, BicycleEngine, EnvBatch, EnvEngine


def _blowups(step):
    """`step()`'s result and the texts of the PhysicsBlowupWarnings it issued."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", base.PhysicsBlowupWarning)
        result = step()
    return result, [str(w.message) for w in caught if issubclass(w.category, base.PhysicsBlowupWarning)]


# --- the blow-up rule, from each engine ---------------------------------------

@pytest.mark.parametrize("value", [np.inf, 1e12])  # non-finite; finite but past MuJoCo's limit (its counter, a reset)
def test_the_single_env_blow_up_warns_with_reward_0_discount_0_and_the_last_finite_observation(value):
    env = load("f1tenth", "lane", task_kwargs={"random": 0})
    env.reset()
    last = env.step(1).observation["state"].copy()
    env.physics.data.qvel[0] = value
    timestep, messages = _blowups(lambda: env.step(0))
    print(messages)
    assert len(messages) == 1 and "of Lane at t=" in messages[0]
    assert timestep.last() and timestep.discount == 0.0 and timestep.reward == 0.0
    np.testing.assert_array_equal(timestep.observation["state"], last)
    assert env.step(0).first()


@pytest.mark.parametrize("num_envs, threads", [(8, 1), (9, 2)])  # in this thread; over the pool
@pytest.mark.parametrize("value", [np.inf, 1e12])
def test_the_batched_engine_blow_up_warns_once_naming_its_envs_with_the_single_envs_outcome(num_envs, threads, value):
    batch = EnvBatch("f1tenth", "lane", num_envs, max_episode_steps=100, threads=threads)
    assert isinstance(batch.engine, BatchedEngine)
    rows = np.arange(num_envs)
    for i in rows:
        batch.reset_env(i, seed=i)
    observations, *_ = batch.step(rows, np.ones(num_envs, np.int64))
    observations = observations.copy()
    for i in (1, num_envs - 1):
        batch.engine._datas[i].qvel[0] = value  # noqa: SLF001  (envs 1 and N-1's physics, broken from outside)
    (after, rewards, terminated, truncated), messages = _blowups(lambda: batch.step(rows, np.zeros(num_envs, np.int64)))
    print(messages)
    blown = [1, num_envs - 1]
    assert len(messages) == 1 and re.search(rf"of Lane in envs \[1, {num_envs - 1}\] of a batch at t=\[\d+\.\d{{3}}, "
                                            r"\d+\.\d{3}\] s", messages[0])
    assert np.flatnonzero(terminated).tolist() == blown and not truncated.any()
    assert rewards[blown].tolist() == [0.0, 0.0] and (rewards[[0]] == 1.0).all()
    np.testing.assert_array_equal(after[blown], observations[blown])
    assert np.isfinite(after).all()
    batch.reset_env(1, seed=1)  # a new episode counts its instabilities afresh: a normal step is no blow-up
    _, messages = _blowups(lambda: batch.step(np.array([1]), np.ones(1, np.int64)))
    assert messages == []
    batch.close()


def test_the_per_env_engine_blow_up_is_the_single_envs():
    batch = EnvBatch("f1tenth", "race", 2, max_episode_steps=100, env_kwargs=[{"track": "alder"}, {"track": "birch"}])
    assert isinstance(batch.engine, EnvEngine)
    rows = np.arange(2)
    for i in rows:
        batch.reset_env(i, seed=i)
    observations, *_ = batch.step(rows, np.zeros((2, 2)))
    observations = observations.copy()
    batch.engine.envs[1].physics.data.qvel[0] = np.nan
    (after, rewards, terminated, _), messages = _blowups(lambda: batch.step(rows, np.zeros((2, 2))))
    print(messages)
    assert len(messages) == 1 and "Race" in messages[0]
    assert terminated.tolist() == [False, True] and rewards[1] == 0.0
    np.testing.assert_array_equal(after[1], observations[1])
    batch.close()


def test_the_bicycle_worlds_blow_up_warns_too():
    env = load("bicycle", "lane", task_kwargs={"model": "st", "random": 0})
    env.reset()
    last = env.step(0).observation["state"].copy()
    env.physics.place(0.0, 0.0, math.nan, 1.0, 0.0)
    timestep, messages = _blowups(lambda: env.step(0))
    print(messages)
    assert len(messages) == 1 and "Lane on the st equations (env 0)" in messages[0]
    assert timestep.last() and timestep.discount == 0.0 and timestep.reward == 0.0
    np.testing.assert_array_equal(timestep.observation["state"], last)

    batch = EnvBatch("bicycle", "lane", 3, max_episode_steps=100, model="ks")
    assert isinstance(batch.engine, BicycleEngine)
    rows = np.arange(3)
    for i in rows:
        batch.reset_env(i, seed=i)
    observations, *_ = batch.step(rows, np.ones(3, np.int64))
    observations = observations.copy()
    batch.engine.envs[2].physics.place(0.0, 0.0, math.nan, 1.0, 0.0)
    (after, rewards, terminated, _), messages = _blowups(lambda: batch.step(rows, np.ones(3, np.int64)))
    print(messages)
    assert len(messages) == 1 and "(env 2)" in messages[0]
    assert terminated.tolist() == [False, False, True] and rewards[2] == 0.0
    np.testing.assert_array_equal(after[2], observations[2])


def test_the_blow_up_rule_warns_at_the_callers_caller_with_every_env_and_time():
    with pytest.warns(base.PhysicsBlowupWarning, match=r"of Lane in envs \[0, 3\] at t=\[1.250, 2.000\] s") as caught:
        outcome = base.blowup("last", "Lane in envs [0, 3]", [1.25, 2.0])
    assert outcome == (0.0, 0.0, "last") and caught[0].filename == __file__
    with pytest.warns(base.PhysicsBlowupWarning, match=r"t=0.125 s"):
        base.blowup(None, "Balance", 0.125)


# --- the time limit's rule ----------------------------------------------------

def test_the_time_limit_is_reached_at_steps_equal_to_the_limit_for_one_env_and_a_batch():
    assert not base.at_time_limit(9, 10) and base.at_time_limit(10, 10) and base.at_time_limit(11, 10)
    assert not base.at_time_limit(10**9, math.inf)
    assert base.at_time_limit(np.array([9, 10, 11]), 10).tolist() == [False, True, True]
    assert not base.at_time_limit(np.array([0, 10**9]), math.inf).any()


def _termination_step() -> int:
    """The control step on which cart-pole balance (seed 0) terminates under action 1 throughout."""
    env = load("cartpole", "balance", task_kwargs={"random": 0, "time_limit": math.inf})
    env.reset()
    for k in range(1, 1000):
        if env.step(1).last():
            return k
    raise AssertionError("the pole never fell")


def test_a_termination_on_the_time_limits_step_is_terminated_in_the_single_env_and_the_batch():
    k = _termination_step()
    dt = load("cartpole", "balance").control_timestep()
    for steps_allowed, discount in ((k, 0.0), (k - 1, 1.0)):  # ends by the task on the limit's step; by the limit
        env = load("cartpole", "balance", task_kwargs={"random": 0, "time_limit": steps_allowed * dt})
        assert steps_allowed - 1 < env.step_limit <= steps_allowed  # the limit's step is steps_allowed
        env.reset()
        timesteps = [env.step(1) for _ in range(steps_allowed)]
        assert [t.last() for t in timesteps] == [False] * (steps_allowed - 1) + [True]
        assert timesteps[-1].discount == discount, (steps_allowed, k)

    for steps_allowed, ends in ((k, (True, True)), (k - 1, (False, True))):  # (terminated, truncated) at the end
        batch = EnvBatch("cartpole", "balance", 1, max_episode_steps=steps_allowed, threads=1)
        batch.reset_env(0, seed=0)  # load's random=0: the same start
        for step in range(1, steps_allowed + 1):
            _, _, terminated, truncated = batch.step(np.array([0]), np.ones(1, np.int64))
            assert (bool(terminated[0]), bool(truncated[0])) == (ends if step == steps_allowed else (False, False))
        batch.close()


def test_the_gymnasium_id_reports_a_termination_on_the_last_step_as_terminated():
    import gymnasium

    import pgmj  # noqa: F401  (registers the ids)

    env = gymnasium.make("pgmj/CartPole-v1")
    env.reset(seed=0)
    k, terminated = 0, False
    while not terminated:
        k += 1
        _, _, terminated, _, _ = env.step(1)
    env.close()
    for steps_allowed, ends in ((k, (True, True)), (k - 1, (False, True))):  # (terminated, truncated) at the end
        env = gymnasium.make("pgmj/CartPole-v1", max_episode_steps=steps_allowed)
        env.reset(seed=0)
        for step in range(1, steps_allowed + 1):
            _, _, terminated, truncated, _ = env.step(1)
            assert (terminated, truncated) == (ends if step == steps_allowed else (False, False))
        env.close()


# --- the physics step ---------------------------------------------------------

def test_mj_step_reports_a_grown_instability_counter_once_and_begin_takes_a_new_baseline():
    env = load("cartpole", "balance", task_kwargs={"random": 0})
    env.reset()
    physics = env.physics
    step = base.MjStep(physics.model.ptr, physics.data.ptr, env.n_sub_steps)
    assert step.advance() is False
    counters = physics.data.ptr.warning.number
    counters[int(mujoco.mjtWarning.mjWARN_BADQACC)] += 1
    assert step.advance() is True and step.advance() is False  # grown once: reported once
    counters[int(mujoco.mjtWarning.mjWARN_BADQVEL)] += 1
    step.begin()
    assert step.advance() is False
    assert step.data.time == pytest.approx(4 * env.n_sub_steps * physics.timestep())


@pytest.fixture
def counted_updates(monkeypatch):
    """Every `LoadFollowingTyre.update` call, as the tyre it updated (thread-safe)."""
    calls, lock = [], threading.Lock()
    update = LoadFollowingTyre.update

    def counting(self):
        with lock:
            calls.append(id(self))
        return update(self)

    monkeypatch.setattr(LoadFollowingTyre, "update", counting)
    return calls


def test_the_single_env_updates_its_tyre_once_a_control_step_and_not_at_reset(counted_updates):
    env = load("f1tenth", "lane", task_kwargs={"random": 0})
    env.reset()
    assert counted_updates == []
    for _ in range(5):
        env.step(1)
    assert counted_updates == [id(env.physics.tyre)] * 5
    env.reset()
    assert len(counted_updates) == 5
    rigid = load("f1tenth", "lane", task_kwargs={"random": 0, "tyre": "rigid"})
    rigid.reset()
    rigid.step(1)
    assert rigid.physics.tyre is None and len(counted_updates) == 5


@pytest.mark.parametrize("num_envs, threads", [(8, 1), (9, 2)])
def test_the_batch_updates_each_envs_tyre_once_a_control_step(counted_updates, num_envs, threads):
    batch = EnvBatch("f1tenth", "lane", num_envs, max_episode_steps=100, threads=threads)
    for i in range(num_envs):
        batch.reset_env(i, seed=i)
    template_updates = len(counted_updates)  # the template's resets update nothing either
    assert template_updates == 0
    rows = np.arange(num_envs)
    for _ in range(4):
        batch.step(rows, np.ones(num_envs, np.int64))
    tyres = [id(step.tyre) for step in batch.engine._steps]  # noqa: SLF001
    assert len(set(tyres)) == num_envs
    assert sorted(counted_updates) == sorted(tyres * 4)
    counted_updates.clear()
    batch.step(np.array([0, 2]), np.ones(2, np.int64))  # only the envs that step
    assert sorted(counted_updates) == sorted([tyres[0], tyres[2]])
    batch.close()


def test_the_batchs_tyre_follows_the_single_envs_loads_step_for_step():
    env = load("f1tenth", "lane", task_kwargs={"random": 5})
    batch = EnvBatch("f1tenth", "lane", 8, max_episode_steps=100, threads=1)
    assert isinstance(batch.engine, BatchedEngine)
    env.reset()
    for i in range(8):
        batch.reset_env(i, seed=5 + i)
    tyre = batch.engine._steps[0].tyre  # noqa: SLF001
    np.testing.assert_array_equal(tyre.lagged_loads(), env.physics.tyre.lagged_loads())
    for action in (1, 1, 0, 1, 0, 0, 1):
        env.step(action)
        batch.step(np.arange(8), np.array([action] + [0] * 7))
        np.testing.assert_array_equal(tyre.lagged_loads(), env.physics.tyre.lagged_loads())
        np.testing.assert_array_equal(tyre.stiffness(), env.physics.tyre.stiffness())
    batch.close()


def test_placing_the_car_undoes_any_tyre_update():
    """`Physics.place` ends with the tyre's reset: springs, lagged loads, the slide's drag and the hinges' axes as a
    fresh reset leaves them, whatever updates ran before."""
    def tyre_state(physics):
        tyre = physics.tyre
        data = physics.data.ptr
        return (tyre.stiffness(), tyre.lagged_loads(), data.qfrc_applied.copy(),
                physics.model.ptr.jnt_pos.copy())

    env = load("f1tenth", "lane", task_kwargs={"random": 0})
    env.reset()
    fresh = tyre_state(env.physics)
    for k in range(30):
        assert not env.step(k % 2).last()
    assert not np.array_equal(tyre_state(env.physics)[1], fresh[1])  # the loads moved
    env.task.random = np.random.RandomState(0)
    env.reset()
    for before, after in zip(fresh, tyre_state(env.physics)):
        np.testing.assert_array_equal(after, before)
