"""Greedy evaluation after training and at checkpoints: fixed starts disjoint from training, no effect on training."""

import csv
import json
import math

import pytest

from pgmj.training import evaluation
from pgmj.training.adapters import episode_seed
from pgmj.training.config import TrainConfig
from pgmj.training.loop import train
from pgmj.training.policy_io import load_policy


def metrics_without_wall_time(folder):
    with open(folder / "metrics.csv", newline="") as file:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(file)]


def test_summary_holds_20_greedy_episodes_from_seeds_disjoint_from_training(tmp_path):
    config = TrainConfig(episodes=6, seed=2)
    summary = train(config, tmp_path / "run", progress=False)
    result = json.loads((tmp_path / "run" / "summary.json").read_text())["evaluation"]
    assert result == summary["evaluation"]
    assert result["episodes"] == 20 and len(result["returns"]) == 20 and len(set(result["seeds"])) == 20
    assert result["mean"] == pytest.approx(sum(result["returns"]) / 20) and result["ci"] > 0
    training = {episode_seed(config.seed, i) for i in range(config.episodes)}
    assert not training & set(result["seeds"])
    assert result["seeds"] == evaluation.evaluation_seeds(TrainConfig(episodes=6, seed=3))  # fixed across runs
    # the same policy evaluated again gives the same returns: greedy acts are deterministic
    assert evaluation.evaluate(load_policy(tmp_path / "run"), config)["returns"] == result["returns"]


def test_a_colliding_training_seed_is_left_out_of_the_evaluation_seeds(monkeypatch):
    first = episode_seed(evaluation.EVALUATION_STREAM, 0)
    monkeypatch.setattr(evaluation, "training_seeds", lambda seed, episodes: {first % evaluation.GYM_SEED_MODULUS})
    evaluation._evaluation_seeds.cache_clear()
    try:
        seeds = evaluation.evaluation_seeds(TrainConfig(episodes=5), 3)
    finally:
        evaluation._evaluation_seeds.cache_clear()
    assert first not in seeds and seeds[0] == episode_seed(evaluation.EVALUATION_STREAM, 1) and len(seeds) == 3


def test_the_policy_is_asked_for_greedy_actions_only():
    calls = []

    class Recording:
        def act(self, observation, greedy=False):
            calls.append(greedy)
            return 1

    returns = evaluation.greedy_returns(Recording(), TrainConfig(task="cartpole/balance_v0"), [1, 2])
    assert len(returns) == 2 and all(r >= 1 for r in returns) and calls and all(calls)


def test_checkpoint_evaluation_leaves_training_unchanged_and_writes_a_row_per_checkpoint(tmp_path):
    config = TrainConfig(episodes=9, checkpoint_every=3, seed=1)
    train(config, tmp_path / "plain", progress=False)
    train(config, tmp_path / "evaluated", progress=False, evaluate_checkpoints=True)
    assert metrics_without_wall_time(tmp_path / "plain") == metrics_without_wall_time(tmp_path / "evaluated")
    rows = evaluation.read_checkpoints(tmp_path / "evaluated")
    assert [row["episode"] for row in rows] == [3, 6, 9] and all(row["n"] == 20 for row in rows)
    assert all(math.isfinite(row["mean"]) and row["mean"] >= 1 for row in rows)
    assert not list((tmp_path / "evaluated").glob("*.tmp"))
    assert not (tmp_path / "plain" / evaluation.CSV_NAME).exists()
    final = json.loads((tmp_path / "evaluated" / "summary.json").read_text())["evaluation"]
    assert rows[-1]["mean"] == pytest.approx(final["mean"])


def test_a_resumed_run_replaces_the_rows_from_its_checkpoint_on(tmp_path):
    config = TrainConfig(episodes=6, checkpoint_every=3)
    train(config, tmp_path / "run", progress=False, evaluate_checkpoints=True)
    evaluation.record_checkpoint(tmp_path / "run", config, 3, episodes=2)
    assert [(row["episode"], row["n"]) for row in evaluation.read_checkpoints(tmp_path / "run")] == [(3, 2)]


@pytest.mark.parametrize("agent", ["ppo", "reinforce:paper", "linear-reinforce:right"])
def test_a_policys_greedy_action_is_the_argmax_of_its_own_logits(tmp_path, agent):
    """The one sampler's greedy action (`ActionSampler`, numpy) against the policy's torch distribution."""
    import numpy as np
    import torch

    from pgmj.agents.stacked import own_params

    config = TrainConfig(task="cartpole/balance", agent=agent, episodes=3, seed=1)
    train(config, tmp_path / "run", progress=False)
    policy = load_policy(tmp_path / "run")
    agent_ = policy.agent
    observations = np.random.default_rng(0).normal(0, 0.5, (50, policy.observation_size)).astype(np.float32)
    for observation in observations:
        action, _ = agent_.act(observation, greedy=True)
        assert policy.act(observation, greedy=True) == action  # the policy's own sampler, built once
        if hasattr(agent_, "head"):
            logits = agent_.policy_distribution(own_params(agent_), torch.from_numpy(observation)[None, None]).logits
            assert action == int(logits.argmax())
        else:
            assert action == int(float(torch.from_numpy(observation) @ agent_.theta) >= 0)


def test_a_policy_builds_its_greedy_sampler_once(tmp_path, monkeypatch):
    """`Policy.act(greedy=True)` builds its agent's sampler at the first call only (the video's and the closed loop's
    inner loop), and gives the agent's own greedy action on a continuous head too."""
    import numpy as np

    from pgmj.agents import stacked

    config = TrainConfig(task="cartpole/balance_continuous", agent="ppo", episodes=2, seed=0)
    train(config, tmp_path / "run", progress=False)
    policy = load_policy(tmp_path / "run")
    built = []
    original = stacked.ActionSampler.__init__
    monkeypatch.setattr(stacked.ActionSampler, "__init__", lambda self, *a: (built.append(1), original(self, *a))[1])
    for observation in np.random.default_rng(1).normal(0, 0.5, (20, policy.observation_size)).astype(np.float32):
        assert np.array_equal(policy.act(observation), policy.agent.act(observation, greedy=True)[0])
    assert len(built) == 1 + 20  # the policy's one, and one in each of the agent's own calls


@pytest.mark.parametrize("task,agent,hyper", [("cartpole/balance", "reinforce:paper", {}),
                                              ("cartpole/balance_continuous", "ppo", {"normalise_observations": True})])
def test_runs_evaluated_as_one_batch_get_each_the_returns_it_gets_alone(tmp_path, task, agent, hyper):
    from pgmj.training.loop import train_seeds

    jobs = [(TrainConfig(task=task, agent=agent, seed=seed, episodes=3 + seed, criterion="none",
                         hyper_parameters=hyper), tmp_path / f"s{seed}") for seed in range(3)]
    train_seeds(jobs, progress=False)
    together = evaluation.evaluate_runs([(folder, config) for config, folder in jobs], episodes=5)
    alone = [evaluation.evaluate_run(folder, config, episodes=5) for config, folder in jobs]
    print("returns together:", [r["returns"] for r in together])
    assert together == alone
    assert len({tuple(result["returns"]) for result in together}) > 1  # three policies, not one
    summaries = [json.loads((folder / "summary.json").read_text())["evaluation"] for _, folder in jobs]
    assert summaries == [evaluation.evaluate_run(folder, config) for config, folder in jobs]  # the loop's batch


def test_a_batch_of_seeds_on_a_pgmj_task_builds_one_env_to_learn_its_shape(tmp_path, monkeypatch):
    from pgmj.training import adapters, run_files
    from pgmj.training.loop import train_seeds

    built = []
    monkeypatch.setattr(run_files, "make_environment", lambda *args: built.append(args) or 1 / 0)
    adapters._task_shape.cache_clear()
    loads = []
    real = adapters.DmEnvironment
    monkeypatch.setattr(adapters, "DmEnvironment", lambda env: loads.append(env) or real(env))
    jobs = [(TrainConfig(task="cartpole/balance", agent="reinforce:paper", seed=seed, episodes=2, criterion="none",
                         task_kwargs={"force_mag": 9.0}), tmp_path / f"s{seed}") for seed in range(4)]
    assert all(isinstance(result, dict) for result in train_seeds(jobs, progress=False))
    assert built == [] and len(loads) == 1  # the seeds' and the evaluations' shape: one env, built once
