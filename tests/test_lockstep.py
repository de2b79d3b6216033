"""The lockstep engine: each seed an independent learner, deterministic, resumable, the run files of pgmj.training.loop."""

import csv
import json

import pytest

from pgmj.training.lockstep import engine, train_lanes
from pgmj.training.lockstep.groups import chunks
from pgmj.training.config import TrainConfig
from pgmj.training.loop import train
from pgmj.training.policy_io import load_policy

AGENTS = ("reinforce:baseline", "reinforce:paper", "actor-critic:tuned", "actor-critic:paper", "ppo",
          "linear-reinforce:right", "linear-reinforce:as-written")


def _config(agent, seed, task="cartpole/balance", episodes=6, **kwargs):
    return TrainConfig(task=task, agent=agent, seed=seed, episodes=episodes, criterion="none", engine="lockstep",
                       **kwargs)


def _metrics(folder):
    """metrics.csv without wall_time (the only column allowed to differ)."""
    with open(folder / "metrics.csv", newline="") as file:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(file)]


@pytest.mark.parametrize("agent,task", [(a, "cartpole/balance") for a in AGENTS]
                         + [("reinforce", "cartpole/balance_continuous"), ("ppo", "cartpole/balance_continuous")])
def test_lockstep_seed_metrics_bit_identical_alone_and_in_a_batch_of_4(tmp_path, agent, task):
    batch = train_lanes([(_config(agent, seed, task), tmp_path / f"batch{seed}") for seed in range(4)],
                        progress=False)
    alone = train_lanes([(_config(agent, 2, task), tmp_path / "alone")], progress=False)
    assert all(isinstance(s, dict) for s in batch + alone)
    assert _metrics(tmp_path / "alone") == _metrics(tmp_path / "batch2")
    assert _metrics(tmp_path / "batch1") != _metrics(tmp_path / "batch2")  # the seeds are different learners


def test_lockstep_same_seed_same_metrics_and_a_loadable_policy(tmp_path):
    for name in ("a", "b"):
        train(_config("ppo", 3), tmp_path / name, progress=False)
    assert _metrics(tmp_path / "a") == _metrics(tmp_path / "b")
    assert json.loads((tmp_path / "a" / "config.json").read_text())["config"]["engine"] == "lockstep"
    policy = load_policy(tmp_path / "a")
    assert policy.act([0.0, 0.0, 0.01, 0.0]) in (0, 1)


@pytest.mark.parametrize("agent", ["actor-critic:tuned", "reinforce:paper"])
def test_lockstep_resume_after_a_kill_continues_exactly(tmp_path, agent, monkeypatch):
    jobs = lambda root: [(_config(agent, seed, episodes=9, checkpoint_every=3), root / f"s{seed}") for seed in (0, 1)]
    train_lanes(jobs(tmp_path / "straight"), progress=False)

    original = engine.Lane.end_episode

    def killed_after_five(self, *args):
        original(self, *args)
        if self.episode == 5:
            raise KeyboardInterrupt

    monkeypatch.setattr(engine.Lane, "end_episode", killed_after_five)
    with pytest.raises(KeyboardInterrupt):
        train_lanes(jobs(tmp_path / "killed"), progress=False)
    monkeypatch.setattr(engine.Lane, "end_episode", original)
    train_lanes(jobs(tmp_path / "killed"), progress=False)
    for seed in (0, 1):
        assert _metrics(tmp_path / "killed" / f"s{seed}") == _metrics(tmp_path / "straight" / f"s{seed}")


def test_lockstep_groups_split_seeds_over_the_workers_and_keep_sequential_jobs_alone():
    jobs = [(_config("ppo", seed), f"p{seed}") for seed in range(10)]
    assert [len(c) for c in chunks(jobs, 2)] == [2, 3, 3, 2]  # two chunks a worker, as even as they can be
    assert [len(c) for c in chunks(jobs, 1)] == [10]
    assert sorted(i for c in chunks(jobs, 2) for i in c) == list(range(10))
    jobs += [(TrainConfig(task="cartpole/balance", agent="ppo", seed=0), "seq")]
    assert sorted(len(c) for c in chunks(jobs, 2)) == [1, 5, 5]
    many = [(_config(agent, seed), f"{agent}{seed}") for agent in ("ppo", "reinforce") for seed in range(3)]
    many += [(TrainConfig(task="cartpole/balance", agent="ppo", seed=s, engine="sequential"), f"q{s}") for s in range(2)]
    assert sorted(len(c) for c in chunks(many, 2)) == [1, 1, 3, 3]  # four groups: no more splitting


def test_cli_train_is_lockstep_unless_sequential(tmp_path):
    from pgmj.cli import main

    for flag, expected in (([], "lockstep"), (["--sequential"], "sequential")):
        out = tmp_path / expected
        assert main(["train", "--task", "cartpole/balance", "--agent", "linear-reinforce", "--episodes", "3",
                     "--no-progress", "--out", str(out)] + flag) == 0
        assert json.loads((out / "config.json").read_text())["config"]["engine"] == expected
        assert main(["train", "--resume", str(out), "--no-progress"]) == 0


def test_lockstep_linear_as_written_replays_the_sequential_run_exactly(tmp_path):
    """The listing's policy is deterministic, so both engines must give the same episodes."""
    for engine_name in ("sequential", "lockstep"):
        train(TrainConfig(task="cartpole/balance", agent="linear-reinforce:as-written", seed=0, episodes=12,
                          criterion="none", engine=engine_name), tmp_path / engine_name, progress=False)
    assert _metrics(tmp_path / "sequential") == _metrics(tmp_path / "lockstep")


def test_lockstep_a_diverging_seed_fails_alone_and_the_others_go_on(tmp_path, monkeypatch):
    from pgmj.agents.policies import PolicyDiverged
    from pgmj.training.lockstep import learners

    original, calls = learners.BatchedOptimizer.step, [0]

    def step(self):
        original(self)
        calls[0] += 1
        if calls[0] == 3 and len(self.stack) == 2:
            next(iter(self.stack.params.values())).detach()[1].fill_(float("nan"))  # seed 1's weights

    monkeypatch.setattr(learners.BatchedOptimizer, "step", step)
    results = train_lanes([(_config("ppo", seed), tmp_path / f"s{seed}") for seed in (0, 1)], progress=False)
    assert isinstance(results[1], PolicyDiverged) and "the policy diverged at episode" in str(results[1])
    assert isinstance(results[0], dict) and results[0]["episodes"] == 6
    monkeypatch.setattr(learners.BatchedOptimizer, "step", original)
    train_lanes([(_config("ppo", 0), tmp_path / "alone")], progress=False)
    assert _metrics(tmp_path / "alone") == _metrics(tmp_path / "s0")


@pytest.mark.parametrize("agent_name,task", [(a, "cartpole/balance") for a in AGENTS]
                         + [("reinforce", "cartpole/balance_continuous"), ("ppo", "cartpole/balance_continuous"),
                            ("actor-critic", "cartpole/balance_continuous")])
def test_lockstep_batched_update_equals_the_agents_own_update(agent_name, task):
    """Three updates on the same segments: the agent's `update` and the lockstep learner give the same weights."""
    import copy

    import numpy as np
    import torch

    from pgmj.agents import make_agent
    from pgmj.agents.policies import Batch
    from pgmj.training.adapters import make_environment
    from pgmj.training.lockstep.learners import Segments, make_learner
    from pgmj.training.lockstep.nets import Stack

    config = _config(agent_name, 0, task)
    env = make_environment(config)
    torch.manual_seed(0)
    agent = make_agent(config.agent, config.agent_config, env.observation_size, env.action_spec)
    twin = copy.deepcopy(agent)
    learner = make_learner(Stack([twin]), twin)
    rng = np.random.default_rng(0)
    T = agent.update_every or 500
    discrete = not hasattr(agent, "head") or agent.head.discrete
    for length, discount in ((T if agent.update_every else 37, 1.0), (13, 0.0), (9, 1.0)):
        observations = rng.normal(0, 0.1, (length, env.observation_size)).astype(np.float32)
        actions = rng.integers(0, 2, length) if discrete else rng.normal(0, 0.5, (length, 1)).astype(np.float32)
        rewards = np.ones(length, np.float32)
        next_observation = rng.normal(0, 0.1, env.observation_size).astype(np.float32)
        action_tensor = torch.as_tensor(actions)
        if config.agent == "linear-reinforce":
            action_tensor = action_tensor.float()
        agent.update(Batch(observations, action_tensor, rewards, next_observation, discount, True))
        padded = lambda a: np.concatenate([a, np.zeros((T - length,) + a.shape[1:], a.dtype)])[None]
        learner.update(Segments(padded(observations), padded(np.asarray(actions)), padded(rewards),
                                np.array([length]), next_observation[None], np.array([discount]), discrete))
    for (name, mine), (_, theirs) in zip(agent.named_parameters(), twin.named_parameters()):
        np.testing.assert_allclose(theirs.detach().numpy(), mine.detach().numpy(), rtol=2e-4, atol=2e-6,
                                   err_msg=name)
        assert not np.array_equal(theirs.detach().numpy(), make_agent_weights(config, env, name)), name


def make_agent_weights(config, env, name):
    """The weights `name` at initialisation (seed 0), to check that the updates moved them."""
    import torch

    from pgmj.agents import make_agent

    torch.manual_seed(0)
    return make_agent(config.agent, config.agent_config, env.observation_size, env.action_spec) \
        .get_parameter(name).detach().numpy()
