"""The lanes' fast paths (`CartPoleLanes`, `CarLanes`) against the adapter's step, step by step: every
observation, reward, discount and episode end identical, blow-ups included."""

import warnings

import numpy as np
import pytest

from pgmj.study.transfer import CartPoleView
from pgmj.tasks import load
from pgmj.tasks.base import PhysicsBlowupWarning
from pgmj.training.adapters import DmEnvironment
from pgmj.training.lockstep.lanes import CarLanes, CartPoleLanes, Lanes, make_lanes

CASES = {  # name: (domain, task, task_kwargs, view scale or None, fast class)
    "balance": ("cartpole", "balance", {"time_limit": 1.0}, None, CartPoleLanes),
    "balance_continuous": ("cartpole", "balance_continuous", {"time_limit": 1.0}, None, CartPoleLanes),
    "lane slip": ("f1tenth", "lane", {"time_limit": 2.0}, None, CarLanes),
    "lane_continuous rigid": ("f1tenth", "lane_continuous", {"time_limit": 2.0, "tyre": "rigid"}, None, CarLanes),
    "lane as cart-pole": ("f1tenth", "lane", {"time_limit": 2.0}, "limits", CarLanes),
    "lane_continuous as cart-pole": ("f1tenth", "lane_continuous", {"time_limit": 2.0}, "identity", CarLanes),
}


def _adapter(domain, task, kwargs, scale):
    env = load(domain, task, task_kwargs={"random": 0, **kwargs})
    return DmEnvironment(env if scale is None else CartPoleView(env, scale))


def _action(spec, observation, rng, sign, hold):
    """With `hold`, mostly a stabilising rule (action 1, a push toward +x or a steer right, when the state's
    sum is positive) with a random action one step in five, so that the episode runs to its time limit;
    otherwise, mostly the other way, so that it terminates. `sign`: that of a continuous action that pushes
    toward +x (−1 for the car's φ, `f1tenth.CARTPOLE_FORCE_SIGN_OF_STEER`)."""
    push = (float(np.sum(observation)) > 0 if hold else False) if rng.random() < 0.8 else rng.random() < 0.5
    if hasattr(spec, "num_values"):
        return int(push)
    bound = float(np.asarray(spec.maximum).ravel()[0])
    return np.array([sign * bound * rng.uniform(0.2, 1.0) * (1 if push else -1)])


@pytest.mark.parametrize("name", list(CASES))
def test_fast_lanes_match_the_adapter_step_by_step(name):
    domain, task, kwargs, scale, fast = CASES[name]
    quick, plain = make_lanes([_adapter(domain, task, kwargs, scale)]), Lanes([_adapter(domain, task, kwargs, scale)])
    assert type(quick) is fast
    spec = quick.envs[0].action_spec
    rng = np.random.default_rng(1)
    ends = {"terminated": 0, "truncated": 0}
    for episode, seed in enumerate((3, 4, None, 5, 6, None)):  # None: the task's generator goes on
        observation = quick.reset(0, seed)
        np.testing.assert_array_equal(observation, plain.reset(0, seed))
        last = False
        while not last:
            sign = -1.0 if domain == "f1tenth" and scale is None else 1.0
            action = _action(spec, observation, rng, sign, hold=episode % 2 == 0)
            result, expected = quick.step(0, action), plain.step(0, action)
            np.testing.assert_array_equal(result[0], expected[0])
            assert result[0].dtype == expected[0].dtype == np.float32
            assert result[1:] == expected[1:] and all(type(a) is type(b) for a, b in zip(result[1:], expected[1:]))
            observation, _, discount, last = result
        ends["terminated" if discount == 0.0 else "truncated"] += 1
    assert ends["terminated"] and ends["truncated"], ends  # both ways an episode ends were compared


@pytest.mark.parametrize("name", ["balance", "lane slip", "lane as cart-pole"])
def test_fast_lanes_end_a_blown_up_episode_as_the_environment_does(name):
    domain, task, kwargs, scale, _ = CASES[name]
    quick, plain = make_lanes([_adapter(domain, task, kwargs, scale)]), Lanes([_adapter(domain, task, kwargs, scale)])
    for lanes in (quick, plain):
        lanes.reset(0, 7)
        lanes.step(0, 1)
    results = []
    for lanes in (quick, plain):
        env = lanes.envs[0].env
        (env.lane_env if scale else env).physics.data.qvel[0] = np.nan
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            results.append(lanes.step(0, 1))
        assert [w.category for w in caught if issubclass(w.category, PhysicsBlowupWarning)] == [PhysicsBlowupWarning]
    (observation, reward, discount, last), expected = results
    np.testing.assert_array_equal(observation, expected[0])
    assert np.isfinite(observation).all() and (reward, discount, last) == expected[1:] == (0.0, 0.0, True)


def test_lanes_keep_the_adapter_path_for_environments_they_do_not_know():
    from pgmj.training.adapters import GymEnvironment

    assert type(make_lanes([GymEnvironment("CartPole-v1")])) is Lanes
    car, pole = _adapter("f1tenth", "lane", {}, None), _adapter("cartpole", "balance", {}, None)
    assert type(make_lanes([car, pole])) is Lanes  # one class for all lanes, or the plain path
    assert not CarLanes.fits([DmEnvironment(_Wrapped(car.env))])


class _Wrapped:
    """A wrapper that is not a view: its step may change anything, so the fast path must not skip it."""

    def __init__(self, env):
        self.env, self.task = env, env.task

    def action_spec(self):
        return self.env.action_spec()

    def observation_spec(self):
        return self.env.observation_spec()
