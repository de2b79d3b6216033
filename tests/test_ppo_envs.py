"""PPO's rollout path with N envs a seed (issue 30), as CleanRL's num_envs × num_steps: one rollout a seed over
its N envs, the running return G one an env, the variance and the observation statistics one a seed; a seed
alone equal to itself in a batch at every N, its statistics in the checkpoint."""

import csv

import numpy as np
import pytest
import torch
from dm_env import specs

from pgmj.agents import make_agent
from pgmj.agents.rollouts import gae, gather, scale_rewards
from pgmj.agents.seeds import Seeds, Segments
from pgmj.training import loop
from pgmj.training.config import TrainConfig
from pgmj.training.loop import train_seeds
from pgmj.training.policy_io import load_policy

# the race preset's features, small: rollout_steps, minibatches, both normalisations, value clipping, annealing
RACE_LIKE = dict(minibatches=4, update_every=32, rollout_steps=48, epochs=3, normalise_observations=True,
                 normalise_rewards=True, clip_value_loss=True, lr_anneal_steps=3000, init="orthogonal",
                 normalise_advantages=True, layers=2, initial_std=1.0, lr=3e-4, critic_lr=3e-4, adam_eps=1e-5,
                 value_coef=0.25)


def _config(seed, envs, task="cartpole/balance_continuous", episodes=8, hyper_parameters=RACE_LIKE, **kwargs):
    return TrainConfig(task=task, agent="ppo", seed=seed, episodes=episodes, criterion="none", envs=envs,
                       hyper_parameters=hyper_parameters, **kwargs)


def _metrics(folder):
    with open(folder / "metrics.csv", newline="") as file:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(file)]


def _state(folder):
    return torch.load(folder / "checkpoint.pt", weights_only=True)["agent"]


@pytest.mark.parametrize("envs,task,hyper_parameters", [
    (1, "cartpole/balance_continuous", RACE_LIKE), (2, "cartpole/balance_continuous", RACE_LIKE),
    (3, "cartpole/balance_continuous", RACE_LIKE),
    (2, "f1tenth/lane_continuous", dict(RACE_LIKE, rollout_steps=64, update_every=64)),
    (3, "cartpole/balance_continuous", dict(RACE_LIKE, rollout_steps=0)),  # a rollout a round: N segments
    (2, "cartpole/balance_continuous", dict(lr_anneal_steps=3000)),  # the default path, annealed
])
def test_at_every_n_ppo_race_like_a_seed_alone_equals_that_seed_in_batches_of_3_and_2_bit_for_bit(
        tmp_path, envs, task, hyper_parameters):
    episodes = 3 if task.startswith("f1tenth") else 8
    jobs = [(_config(seed, envs, task, episodes, hyper_parameters), tmp_path / f"b{seed}") for seed in range(3)]
    batch = train_seeds(jobs, progress=False)
    pair = train_seeds([(_config(seed, envs, task, episodes, hyper_parameters), tmp_path / f"p{seed}")
                        for seed in (1, 2)], progress=False)  # seed 1 first of two, not second of three
    alone = train_seeds([(_config(1, envs, task, episodes, hyper_parameters), tmp_path / "alone")], progress=False)
    assert all(isinstance(result, dict) for result in batch + pair + alone)
    assert _metrics(tmp_path / "alone") == _metrics(tmp_path / "b1") == _metrics(tmp_path / "p1")
    assert _metrics(tmp_path / "b0") != _metrics(tmp_path / "b1")  # the seeds are different learners
    ours, theirs, pairs = _state(tmp_path / "alone"), _state(tmp_path / "b1"), _state(tmp_path / "p1")
    assert ours.keys() == theirs.keys() == pairs.keys()
    assert all(torch.equal(ours[k], theirs[k]) and torch.equal(ours[k], pairs[k]) for k in ours)
    updates = int(ours["updates"]) if "updates" in ours else None
    print(f"N = {envs}, {task}: {len(_metrics(tmp_path / 'alone'))} episodes, {updates} rollout updates, "
          f"{float(ours['env_steps']):.0f} env steps learnt from")
    assert updates is None or updates >= 1


def _agent(envs, **overrides):
    torch.manual_seed(0)
    config = TrainConfig(agent="ppo", hyper_parameters={**RACE_LIKE, **overrides}).agent_config
    agent = make_agent("ppo", config, 3, specs.BoundedArray((1,), np.float64, -1, 1))
    agent.fit_envs(envs)
    return agent


def _round(rng, lengths, over, steps=32):
    """One round's segments of one seed's N envs (rows n), env n `lengths[n]` steps long."""
    N = len(lengths)
    observations = rng.normal(loc=[1.0, -2.0, 5.0], scale=[0.5, 2.0, 10.0], size=(N, steps, 3)).astype(np.float32)
    actions = rng.normal(size=(N, steps, 1)).astype(np.float32)
    rewards = rng.uniform(0, 2, (N, steps)).astype(np.float32)
    for n, length in enumerate(lengths):
        rewards[n, length:] = 0
    next_observations = rng.normal(size=(N, 3)).astype(np.float32)
    return Segments(observations, actions, rewards, lengths, next_observations, np.where(over, 0.0, 1.0), over, envs=N)


def test_with_two_envs_a_seed_gathers_both_envs_steps_into_one_rollout_of_2_rollout_steps():
    agent, rng = _agent(2), np.random.default_rng(1)
    seeds = Seeds([agent])
    first, second = _round(rng, [20, 32], [True, False]), _round(rng, [32, 5], [False, True])
    assert agent.update(first) == [{}, {}]  # 52 steps of the 96 (2 envs × 48): kept
    assert int(agent.pending_count) == 52 and float(agent.env_steps) == 0
    terms = agent.update(second)  # 52 + 37 < 96: kept again
    assert terms == [{}, {}] and int(agent.pending_count) == 89
    third = _round(rng, [32, 32], [False, False])
    terms = agent.update(third)  # 153 ≥ 96: the seed learns from all of them, both envs
    assert len(terms) == 2 and terms[0] == terms[1] and terms[0]
    assert int(agent.pending_count) == 0 and float(agent.env_steps) == 153 and int(agent.updates) == 1
    assert float(agent.obs_count) == pytest.approx(153 + 1e-4, abs=1e-9)
    assert agent.return_running.shape == (2,) and seeds.stack.buffers["return_running"].shape == (1, 2)


ROUNDS = [([20, 32], [True, False]), ([32, 5], [False, True]), ([7, 32], [True, False])]


def test_the_rollout_follows_each_envs_own_trajectory_gae_and_bootstrap_as_that_env_alone():
    """GAE over the seed's flat rollout of 2 envs equals GAE over each env's segments on their own."""
    agent, rng = _agent(2, rollout_steps=0), np.random.default_rng(2)
    buffers = Seeds([agent]).stack.buffers
    segments = _round(rng, [20, 32], [True, False])
    rollout = gather(buffers, segments, 0, 64, envs=2)
    assert rollout.lengths.tolist() == [52] and np.flatnonzero(rollout.ends[0]).tolist() == [19, 51]
    values, boots = rng.normal(size=(1, 64)), rng.normal(size=(1, 64))
    advantages, _ = gae(rollout, values, boots, 0.9, 0.8)
    for n, (start, stop) in enumerate([(0, 20), (20, 52)]):  # env n alone: its own segment, its own bootstrap
        alone = Segments(segments.observations[n:n + 1], segments.actions[n:n + 1], segments.rewards[n:n + 1],
                         segments.lengths[n:n + 1], segments.next_observations[n:n + 1],
                         segments.last_discounts[n:n + 1], segments.episode_over[n:n + 1])
        own = gather(buffers, alone, 0, 32)
        own_values = np.zeros((1, 32))
        own_values[0, :stop - start] = values[0, start:stop]
        own_boots = np.zeros((1, 32))
        own_boots[0, stop - start - 1] = boots[0, stop - 1]
        expected, _ = gae(own, own_values, own_boots, 0.9, 0.8)
        np.testing.assert_array_equal(advantages[0, start:stop], expected[0, :stop - start])
    assert rollout.episode_over[0, 19] and not rollout.episode_over[0, 51] and rollout.last_discounts[0, 19] == 0


def test_with_two_envs_rewards_are_scaled_as_normalise_reward_over_a_vector_env_within_1e_12():
    """G one an env (0 after its episode's end), the seed's one RunningMeanStd taking in the live envs' G as a
    batch at each tick (gymnasium's RunningMeanStd as the reference), each reward scaled by the variance after."""
    utils = pytest.importorskip("gymnasium.wrappers.utils")
    agent, rng = _agent(2, rollout_steps=0), np.random.default_rng(3)
    buffers = Seeds([agent]).stack.buffers
    reference, running, got, expected = utils.RunningMeanStd(shape=()), np.zeros(2), [], []
    for lengths, over in ROUNDS:
        segments = _round(rng, lengths, over)
        rollout = gather(buffers, segments, 0, 64, envs=2)
        scaled = scale_rewards(buffers, rollout, agent.config.gamma)[0]
        got += [scaled[:lengths[0]], scaled[lengths[0]:sum(lengths)]]
        out = [np.zeros(lengths[0]), np.zeros(lengths[1])]
        for t in range(max(lengths)):  # the two envs stepped side by side, each until its segment's end
            live = [n for n in range(2) if t < lengths[n]]
            for n in live:
                running[n] = running[n] * agent.config.gamma + float(segments.rewards[n, t])
            reference.update(running[live])
            for n in live:
                out[n][t] = np.clip(float(segments.rewards[n, t]) / np.sqrt(reference.var + 1e-8), -10, 10)
        running[np.asarray(over)] = 0.0
        expected += out
    error = max(np.max(np.abs(g - e) / np.abs(e)) for g, e in zip(got, expected))
    print(f"scaled rewards at N = 2: max relative error {error:.2e}; G per env {agent.return_running.tolist()}")
    assert error < 1e-12
    np.testing.assert_allclose(agent.return_running.numpy(), running, rtol=1e-12)
    assert float(agent.return_count) == pytest.approx(reference.count, abs=1e-9)


def test_a_checkpoint_written_at_two_envs_holds_the_statistics_loads_and_resumes(tmp_path, monkeypatch):
    out = tmp_path / "run"
    assert isinstance(train_seeds([(_config(0, 2, episodes=6, checkpoint_every=2), out)], progress=False)[0], dict)
    state = _state(out)
    assert state["return_running"].shape == (2,) and state["pending_observations"].shape == (96, 4)
    for name in ("obs_mean", "obs_var", "obs_count", "return_mean", "return_var", "return_count", "env_steps",
                 "updates", "minibatch_key"):
        assert name in state
    assert float(state["obs_count"]) > 1 and float(state["env_steps"]) > 0
    for path in (out, out / "policy.pt", out / "checkpoint.pt"):  # built for one env, loaded at the saved two
        policy = load_policy(path)
        assert torch.equal(policy.agent.obs_mean, state["obs_mean"])
        assert policy.agent.return_running.shape == (2,)
        assert np.all(np.isfinite(policy.act(np.array([0.0, 1.0, 0.0, 0.0], np.float32))))
    # loaded, each env starts a new episode: G is 0 from its next step on (after its pending steps, if any)
    agent, count = load_policy(out / "checkpoint.pt").agent, int(state["pending_count"])
    ends = np.flatnonzero(state["pending_ends"][:count].numpy())
    for env in range(2):
        own = ends[env::2]  # rounds of 2 segments, env 0's first
        if len(own):
            assert bool(agent.pending_episode_over[own[-1]])
            assert float(agent.return_running[env]) == float(state["return_running"][env])
        else:
            assert float(agent.return_running[env]) == 0.0
    assert torch.equal(agent.pending_observations, state["pending_observations"])

    original = loop.SeedRun.end_episode

    def killed_after_three(self, *args):
        original(self, *args)
        if self.episode == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(loop.SeedRun, "end_episode", killed_after_three)
    with pytest.raises(KeyboardInterrupt):
        train_seeds([(_config(0, 2, episodes=6, checkpoint_every=2), tmp_path / "killed")], progress=False)
    monkeypatch.setattr(loop.SeedRun, "end_episode", original)
    resumed = train_seeds([(_config(0, 2, episodes=6, checkpoint_every=2), tmp_path / "killed")], progress=False)
    assert isinstance(resumed[0], dict) and len(_metrics(tmp_path / "killed")) == 6
    assert _metrics(tmp_path / "killed")[:2] == _metrics(out)[:2]  # the checkpoint's episodes, as they were


def test_a_fresh_seed_beside_a_resumed_one_at_two_envs_trains_in_one_batch(tmp_path):
    """The buffers that follow N are shaped at N when the agent is built, so a new seed and one resumed from its
    checkpoint stack together."""
    train_seeds([(_config(0, 2, episodes=2, checkpoint_every=2), tmp_path / "s0")], progress=False)
    results = train_seeds([(_config(0, 2, episodes=4, checkpoint_every=2), tmp_path / "s0"),
                           (_config(1, 2, episodes=4), tmp_path / "s1")], progress=False, extend=True)
    assert all(isinstance(result, dict) for result in results)
    alone = train_seeds([(_config(1, 2, episodes=4), tmp_path / "alone")], progress=False)
    assert isinstance(alone[0], dict) and _metrics(tmp_path / "alone") == _metrics(tmp_path / "s1")


def test_buffers_shaped_for_another_n_are_one_sentence_at_the_update():
    agent = _agent(1)
    Seeds([agent])
    with pytest.raises(ValueError, match=r"shaped for 1 envs a seed.*fit_envs\(2\)"):
        agent.update(_round(np.random.default_rng(0), [5, 5], [False, False]))
