"""PPO's CleanRL features (issue 30): minibatches, normalisation, value clipping, annealing, diagnostics; each
seed alone equal to itself in a batch, its statistics in the checkpoint and restored exactly."""

import csv

import numpy as np
import pytest
import torch
from dm_env import specs

from pgmj.agents import make_agent
from pgmj.agents.policies import Batch
from pgmj.agents.rollouts import gather, gae, minibatch_parts, scale_rewards, update_observation_statistics
from pgmj.agents.seeds import Seeds, Segments
from pgmj.training import loop
from pgmj.training.config import TrainConfig
from pgmj.training.loop import train_seeds

EVERY_FEATURE = dict(minibatches=4, update_every=32, rollout_steps=48, epochs=3, normalise_observations=True, normalise_rewards=True,
                     clip_value_loss=True, lr_anneal_steps=3000, init="orthogonal", normalise_advantages=True)


def _config(seed, episodes=8, **kwargs):
    return TrainConfig(task="cartpole/balance_continuous", agent="ppo", seed=seed, episodes=episodes,
                       criterion="none", hyper_parameters=EVERY_FEATURE, **kwargs)


def _metrics(folder):
    with open(folder / "metrics.csv", newline="") as file:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(file)]


def test_ppo_with_every_feature_a_seed_alone_equals_that_seed_in_a_batch_of_3_bit_for_bit(tmp_path):
    batch = train_seeds([(_config(seed), tmp_path / f"b{seed}") for seed in range(3)], progress=False)
    alone = train_seeds([(_config(1), tmp_path / "alone")], progress=False)
    assert all(isinstance(result, dict) for result in batch + alone)
    assert _metrics(tmp_path / "alone") == _metrics(tmp_path / "b1")
    assert _metrics(tmp_path / "b0") != _metrics(tmp_path / "b1")
    ours = torch.load(tmp_path / "alone" / "checkpoint.pt", weights_only=True)["agent"]
    theirs = torch.load(tmp_path / "b1" / "checkpoint.pt", weights_only=True)["agent"]
    assert ours.keys() == theirs.keys() and all(torch.equal(ours[k], theirs[k]) for k in ours)
    for name in ("obs_mean", "obs_var", "obs_count", "return_mean", "return_var", "env_steps", "updates"):
        assert name in ours  # the statistics and counters travel with the weights
    steps = sum(int(row["length"]) for row in _metrics(tmp_path / "alone"))
    assert float(ours["env_steps"]) == steps and float(ours["obs_count"]) == pytest.approx(steps + 1e-4, abs=1e-9)
    for row in _metrics(tmp_path / "alone"):
        assert all(np.isfinite(float(row[name])) for name in ("approx_kl", "clip_fraction", "explained_variance"))


def test_ppo_with_every_feature_resumes_after_a_kill_exactly(tmp_path, monkeypatch):
    straight = train_seeds([(_config(0, episodes=9, checkpoint_every=3), tmp_path / "straight")], progress=False)
    assert isinstance(straight[0], dict)
    original = loop.SeedRun.end_episode

    def killed_after_five(self, *args):
        original(self, *args)
        if self.episode == 5:
            raise KeyboardInterrupt

    monkeypatch.setattr(loop.SeedRun, "end_episode", killed_after_five)
    with pytest.raises(KeyboardInterrupt):
        train_seeds([(_config(0, episodes=9, checkpoint_every=3), tmp_path / "killed")], progress=False)
    monkeypatch.setattr(loop.SeedRun, "end_episode", original)
    train_seeds([(_config(0, episodes=9, checkpoint_every=3), tmp_path / "killed")], progress=False)
    assert _metrics(tmp_path / "killed") == _metrics(tmp_path / "straight")
    a = torch.load(tmp_path / "killed" / "checkpoint.pt", weights_only=True)["agent"]
    b = torch.load(tmp_path / "straight" / "checkpoint.pt", weights_only=True)["agent"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_the_default_preset_has_no_buffers_and_logs_the_diagnostics():
    config = TrainConfig(agent="ppo").agent_config
    agent = make_agent("ppo", config, 4, specs.DiscreteArray(2))
    assert list(agent.named_buffers()) == []  # its state_dict (policy files) is what it was before issue 30
    assert {"approx_kl", "clip_fraction", "explained_variance"} <= set(agent.LOSS_NAMES)
    assert config.minibatches == 1 and not (config.normalise_observations or config.normalise_rewards
                                            or config.clip_value_loss or config.lr_anneal_steps)


def _agent(**overrides):
    torch.manual_seed(0)
    config = TrainConfig(agent="ppo", hyper_parameters={**EVERY_FEATURE, **overrides}).agent_config
    return make_agent("ppo", config, 3, specs.BoundedArray((1,), np.float64, -1, 1))


def _segments(agent, rng, steps=32, length=32, over=False):
    observations = rng.normal(loc=[1.0, -2.0, 5.0], scale=[0.5, 2.0, 10.0], size=(steps, 3)).astype(np.float32)
    actions = torch.as_tensor(rng.normal(size=(steps, 1)).astype(np.float32))
    rewards = rng.uniform(0, 2, steps).astype(np.float32)
    rewards[length:] = 0
    return Segments(observations[None], actions[None], rewards[None], [length], observations[-1][None], [1.0], [over])


def test_the_running_statistics_are_gymnasiums_running_mean_std_within_1e_12():
    utils = pytest.importorskip("gymnasium.wrappers.utils")
    agent, rng = _agent(rollout_steps=0), np.random.default_rng(0)
    buffers = Seeds([agent]).stack.buffers
    reference_obs, reference_return = utils.RunningMeanStd(shape=(3,)), utils.RunningMeanStd(shape=())
    running, expected_rewards, got_rewards = 0.0, [], []
    for length in (32, 17, 32, 5):
        rollout = gather(buffers, _segments(agent, rng, length=length, over=length < 32), 0, 32)
        got_rewards += scale_rewards(buffers, rollout, agent.config.gamma)[0, :length].tolist()
        for r in rollout.rewards[0, :length].numpy().astype(np.float64):  # NormalizeReward's step, then its scale
            running = running * agent.config.gamma + r
            reference_return.update(np.array([running]))
            expected_rewards.append(np.clip(r / np.sqrt(reference_return.var + 1e-8), -10, 10))
        if length < 32:
            running = 0.0
        update_observation_statistics(buffers, rollout.observations.numpy(), rollout.lengths, rollout.ready)
        reference_obs.update(rollout.observations[0, :length].numpy().astype(np.float64))
    error = np.max(np.abs(np.array(got_rewards) - np.array(expected_rewards)) / np.abs(expected_rewards))
    obs_error = np.max(np.abs(agent.obs_mean.numpy() - reference_obs.mean)) + \
        np.max(np.abs(agent.obs_var.numpy() / reference_obs.var - 1))
    print(f"scaled rewards: max relative error {error:.2e}; observation statistics {obs_error:.2e}")
    assert error < 1e-12 and obs_error < 1e-12
    assert float(agent.obs_count) == pytest.approx(reference_obs.count, abs=1e-9)


def test_a_seed_gathers_segments_across_episodes_until_its_rollout_is_complete():
    agent = _agent(rollout_steps=48)
    buffers = Seeds([agent]).stack.buffers
    rng = np.random.default_rng(4)
    first, second = _segments(agent, rng, length=20, over=True), _segments(agent, rng, length=32)
    kept = gather(buffers, first, 48, 32 + 47)
    assert not kept.ready[0] and int(agent.pending_count) == 20
    rollout = gather(buffers, second, 48, 32 + 47)
    assert rollout.ready[0] and int(agent.pending_count) == 0 and rollout.lengths[0] == 52
    assert torch.equal(rollout.observations[0, :20], first.observations[0, :20])
    assert torch.equal(rollout.observations[0, 20:52], second.observations[0, :32])
    assert np.flatnonzero(rollout.ends[0]).tolist() == [19, 51] and rollout.episode_over[0, 19]
    # GAE stops at the episode's end: the advantage of step 19 is its own δ with V(s') bootstrapped
    values, boots = rng.normal(size=(1, 79)), rng.normal(size=(1, 79))
    advantages, _ = gae(rollout, values, boots, 0.9, 0.8)
    r = rollout.rewards.numpy().astype(np.float64)
    assert advantages[0, 19] == pytest.approx(r[0, 19] + 0.9 * boots[0, 19] - values[0, 19], rel=1e-12)
    assert advantages[0, 18] == pytest.approx(r[0, 18] + 0.9 * values[0, 19] - values[0, 18]
                                              + 0.9 * 0.8 * advantages[0, 19], rel=1e-12)


def test_each_epoch_visits_every_step_once_in_parts_as_even_as_they_can_be():
    lengths, ready = np.array([21, 9]), np.array([True, False])
    first, mask = minibatch_parts(np.array([5, 6]), np.array([0, 0]), lengths, ready, 4, 0, 32)
    assert sorted(first[0][mask[0]].tolist()) == list(range(21)) and mask[0].sum(1).tolist() == [6, 5, 5, 5]
    assert not mask[1].any()  # a seed still gathering has no part
    second, _ = minibatch_parts(np.array([5, 6]), np.array([0, 0]), lengths, ready, 4, 1, 32)
    assert not torch.equal(first, second)  # another permutation each epoch


def test_the_learning_rates_anneal_linearly_with_the_seeds_own_env_steps():
    agent = _agent(lr_anneal_steps=100, update_every=32, minibatches=1, rollout_steps=0)
    seeds = Seeds([agent])
    rng = np.random.default_rng(2)
    for expected in (1.0, 1 - 32 / 100, 1 - 64 / 100, 1 - 96 / 100, 0.0):
        agent.update(_segments(agent, rng))
        lrs = [float(np.asarray(group["lr"])[0]) for group in seeds.optimizer.param_groups]
        assert lrs == pytest.approx([agent.config.lr * expected, agent.config.critic_lr * expected], rel=1e-12)


def test_value_clipping_bounds_the_critics_step_around_its_old_values():
    """With the clip, a step that moves V further than ε from V_old past its target earns no gradient."""
    agent = _agent(minibatches=1, normalise_observations=False, normalise_rewards=False, rollout_steps=0)
    segments = _segments(agent, np.random.default_rng(3))
    params = {name: p.unsqueeze(0) for name, p in agent.named_parameters()}
    advantages, targets, old_log_probs, old_values = agent.batch_targets(params, segments)
    far = old_values + 1.0  # V_old moved by 1 > ε = 0.2 from both V and R = V_old + 1.5
    loss, terms = agent.batch_loss(params, segments, [agent], advantages, old_values + 1.5, old_log_probs, far)
    values = agent.values(params, segments.observations).detach()
    clipped = far + (values - far).clamp(-0.2, 0.2)
    expected = torch.max((values - (old_values + 1.5)) ** 2, (clipped - (old_values + 1.5)) ** 2).mean()
    assert terms[0]["value_loss"] == pytest.approx(float(expected), rel=1e-6)


def test_bad_combinations_are_one_sentence():
    with pytest.raises(ValueError, match="--minibatches 64 is more than"):
        TrainConfig(agent="ppo", hyper_parameters={"minibatches": 64})
    with pytest.raises(ValueError, match="--clip-value-loss clips a squared error"):
        TrainConfig(agent="ppo", hyper_parameters={"clip_value_loss": True, "critic_loss": "huber"})


def test_a_normalising_policy_acts_on_the_normalised_observation_when_loaded(tmp_path):
    from pgmj.training.policy_io import load_policy

    train_seeds([(_config(0, episodes=3), tmp_path / "run")], progress=False)
    policy = load_policy(tmp_path / "run")
    agent = policy.agent
    observation = np.array([0.1, -0.2, 0.05, 0.3], np.float32)
    normalised = np.clip((observation - agent.obs_mean.numpy()) / np.sqrt(agent.obs_var.numpy() + 1e-8), -10, 10)
    with torch.no_grad():
        mean = agent.distribution(torch.as_tensor(normalised, dtype=torch.float32)[None]).mean[0].numpy()
    expected = agent.head.to_env_action(mean)
    np.testing.assert_allclose(policy.act(observation), expected, rtol=1e-5, atol=1e-6)
    batch = Batch(observation[None], [torch.zeros(1)], [0.0], observation, 1.0, True)  # a Batch updates alone:
    fresh = make_agent("ppo", agent.config, 4, policy.action_spec)
    assert fresh.update(batch) == {} and int(fresh.pending_count) == 1  # one step of a 48-step rollout, kept
