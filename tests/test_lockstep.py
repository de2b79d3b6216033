"""The one training loop: each seed an independent learner, whether alone or in a batch; deterministic,
resumable; every agent's Config field read."""

import csv
import dataclasses
import json

import pytest

from pgmj.training import loop
from pgmj.training.config import TrainConfig
from pgmj.training.loop import train, train_seeds
from pgmj.training.policy_io import load_policy
from pgmj.training.pool import chunks

AGENTS = ("reinforce:baseline", "reinforce:paper", "actor-critic:tuned", "actor-critic:paper", "ppo",
          "linear-reinforce:right", "linear-reinforce:as-written")


def _config(agent, seed, task="cartpole/balance", episodes=6, **kwargs):
    return TrainConfig(task=task, agent=agent, seed=seed, episodes=episodes, criterion="none", **kwargs)


def _metrics(folder):
    """metrics.csv without wall_time (the only column allowed to differ)."""
    with open(folder / "metrics.csv", newline="") as file:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(file)]


@pytest.mark.parametrize("agent,task", [(a, "cartpole/balance") for a in AGENTS]
                         + [("reinforce", "cartpole/balance_continuous"), ("ppo", "cartpole/balance_continuous"),
                            ("actor-critic", "cartpole/balance_continuous")])
def test_a_seed_alone_equals_that_seed_in_a_batch_of_4_bit_for_bit(tmp_path, agent, task):
    batch = train_seeds([(_config(agent, seed, task), tmp_path / f"batch{seed}") for seed in range(4)],
                        progress=False)
    alone = train_seeds([(_config(agent, 2, task), tmp_path / "alone")], progress=False)
    assert all(isinstance(s, dict) for s in batch + alone)
    assert _metrics(tmp_path / "alone") == _metrics(tmp_path / "batch2")
    assert _metrics(tmp_path / "batch1") != _metrics(tmp_path / "batch2")  # the seeds are different learners


def test_lockstep_same_seed_same_metrics_and_a_loadable_policy(tmp_path):
    for name in ("a", "b"):
        train(_config("ppo", 3), tmp_path / name, progress=False)
    assert _metrics(tmp_path / "a") == _metrics(tmp_path / "b")
    assert "engine" not in json.loads((tmp_path / "a" / "config.json").read_text())["config"]  # one loop
    policy = load_policy(tmp_path / "a")
    assert policy.act([0.0, 0.0, 0.01, 0.0]) in (0, 1)


@pytest.mark.parametrize("agent", ["actor-critic:tuned", "reinforce:paper"])
def test_lockstep_resume_after_a_kill_continues_exactly(tmp_path, agent, monkeypatch):
    jobs = lambda root: [(_config(agent, seed, episodes=9, checkpoint_every=3), root / f"s{seed}") for seed in (0, 1)]
    train_seeds(jobs(tmp_path / "straight"), progress=False)

    original = loop.SeedRun.end_episode

    def killed_after_five(self, *args):
        original(self, *args)
        if self.episode == 5:
            raise KeyboardInterrupt

    monkeypatch.setattr(loop.SeedRun, "end_episode", killed_after_five)
    with pytest.raises(KeyboardInterrupt):
        train_seeds(jobs(tmp_path / "killed"), progress=False)
    monkeypatch.setattr(loop.SeedRun, "end_episode", original)
    train_seeds(jobs(tmp_path / "killed"), progress=False)
    for seed in (0, 1):
        assert _metrics(tmp_path / "killed" / f"s{seed}") == _metrics(tmp_path / "straight" / f"s{seed}")


def test_the_pool_groups_split_seeds_over_the_workers():
    jobs = [(_config("ppo", seed), f"p{seed}") for seed in range(10)]
    assert [len(c) for c in chunks(jobs, 2)] == [2, 3, 3, 2]  # two chunks a worker, as even as they can be
    assert [len(c) for c in chunks(jobs, 1)] == [10]
    assert sorted(i for c in chunks(jobs, 2) for i in c) == list(range(10))
    many = [(_config(agent, seed), f"{agent}{seed}") for agent in ("ppo", "reinforce") for seed in range(3)]
    many += [(_config("ppo", s, task="cartpole/swingup"), f"q{s}") for s in range(2)]
    many += [(_config("ppo", s, hyper_parameters={"lr": 0.01}), f"r{s}") for s in range(2)]  # another hyper-parameter: another group
    assert sorted(len(c) for c in chunks(many, 2)) == [2, 2, 3, 3]  # four groups: no more splitting


def test_cli_train_and_resume_and_a_retired_flag_is_refused(tmp_path, capsys):
    from pgmj.cli import main

    out = tmp_path / "run"
    assert main(["train", "--task", "cartpole/balance", "--agent", "linear-reinforce", "--episodes", "3",
                 "--no-progress", "--out", str(out)]) == 0
    assert main(["train", "--resume", str(out), "--no-progress"]) == 0
    with pytest.raises(SystemExit) as exit_:
        main(["train", "--task", "cartpole/balance", "--sequential", "--out", str(tmp_path / "other")])
    assert exit_.value.code == 2 and "--sequential" in capsys.readouterr().err  # one engine: no flag


@pytest.mark.parametrize("engine,resumes", [("lockstep", True), ("sequential", False), ("gpu", False)])
def test_a_run_from_before_issue_23_with_an_engine_resumes_if_lockstep_else_one_sentence(tmp_path, capsys,
                                                                                          engine, resumes):
    """A lockstep run's config.json and checkpoint (engine "lockstep", its fingerprint) continue exactly in the
    one loop; a sequential one is refused, naming the engine, before anything is written."""
    from pgmj.cli import main

    straight, old = tmp_path / "straight", tmp_path / "old"
    train(_config("ppo", 1, episodes=6, checkpoint_every=3), straight, progress=False)
    train(_config("ppo", 1, episodes=3, checkpoint_every=3), old, progress=False)
    path = old / "config.json"
    stored = json.loads(path.read_text())
    stored["config"] = {**stored["config"], "engine": engine}  # as pgmj wrote it before issue 23
    path.write_text(json.dumps(stored))
    before = {p.name: p.read_bytes() for p in old.iterdir() if p.is_file()}
    status = main(["train", "--resume", str(old), "--episodes", "6", "--no-progress"])
    error = capsys.readouterr().err
    if resumes:
        assert status == 0 and _metrics(old) == _metrics(straight)
    else:
        assert status != 0 and ("sequential engine" in error if engine == "sequential" else repr(engine) in error)
        assert len(error.strip().splitlines()) == 1
        assert before == {p.name: p.read_bytes() for p in old.iterdir() if p.is_file()}


def test_a_diverging_seed_fails_alone_and_the_others_go_on(tmp_path, monkeypatch):
    from pgmj.agents.optim import Optimizer
    from pgmj.agents.policies import PolicyDiverged

    original, calls = Optimizer.step, [0]

    def step(self):
        original(self)
        calls[0] += 1
        if calls[0] == 3 and self.seeds == 2:
            self.param_groups[0]["params"][0].detach()[1].fill_(float("nan"))  # seed 1's weights

    monkeypatch.setattr(Optimizer, "step", step)
    results = train_seeds([(_config("ppo", seed), tmp_path / f"s{seed}") for seed in (0, 1)], progress=False)
    assert isinstance(results[1], PolicyDiverged) and "the policy diverged at episode" in str(results[1])
    assert isinstance(results[0], dict) and results[0]["episodes"] == 6
    monkeypatch.setattr(Optimizer, "step", original)
    train_seeds([(_config("ppo", 0), tmp_path / "alone")], progress=False)
    assert _metrics(tmp_path / "alone") == _metrics(tmp_path / "s0")


def test_the_same_seed_gives_the_same_metrics_by_train_compare_and_the_study_pool(tmp_path, capsys):
    """Seed 2 of reinforce:paper: `pgmj train`; `pgmj compare` of seeds 0-3 (batched, 1 and 2 workers); the
    study's path (`pool.run_jobs` of TrainConfigs, and `pool.run_job` alone): one metrics.csv."""
    from pgmj.cli import main
    from pgmj.training.pool import run_job, run_jobs

    flags = ["--task", "cartpole/balance", "--episodes", "5", "--criterion", "none"]
    assert main(["train", *flags, "--agent", "reinforce:paper", "--seed", "2", "--no-progress",
                 "--out", str(tmp_path / "train")]) == 0
    for workers in ("1", "2"):
        assert main(["compare", *flags, "--agents", "reinforce:paper", "--seeds", "4", "--workers", workers,
                     "--out", str(tmp_path / f"compare{workers}")]) == 0
    config = _config("reinforce:paper", 2, episodes=5)
    jobs = [(dataclasses.replace(config, seed=seed), tmp_path / "study" / f"seed{seed}") for seed in (3, 2, 0)]
    assert all(result["ok"] for result in run_jobs(jobs, workers=1, description=None, progress=False))
    assert run_job(dataclasses.asdict(config), str(tmp_path / "job"), progress=False)["ok"]
    expected = _metrics(tmp_path / "train")
    for folder in ("compare1/reinforce-paper/seed2", "compare2/reinforce-paper/seed2", "study/seed2", "job"):
        assert _metrics(tmp_path / folder) == expected, folder
    assert _metrics(tmp_path / "study" / "seed3") != expected


@pytest.mark.parametrize("agent,task", [(a, "cartpole/balance") for a in AGENTS]
                         + [("ppo", "cartpole/balance_continuous"), ("reinforce", "cartpole/balance_continuous"),
                            ("actor-critic:tuned", "f1tenth/lane"), ("ppo", "bicycle/lane_continuous"),
                            ("reinforce:paper", "gym:pgmj/CartPole-v1")])
def test_with_three_envs_a_seed_seed_alone_equals_that_seed_in_a_batch_of_3_bit_for_bit(tmp_path, agent, task):
    batch = train_seeds([(_config(agent, seed, task, envs=3), tmp_path / f"batch{seed}") for seed in range(3)],
                        progress=False)
    alone = train_seeds([(_config(agent, 1, task, envs=3), tmp_path / "alone")], progress=False)
    assert all(isinstance(s, dict) for s in batch + alone)
    assert _metrics(tmp_path / "alone") == _metrics(tmp_path / "batch1")
    assert len(_metrics(tmp_path / "alone")) == 6
    train_seeds([(_config(agent, 1, task), tmp_path / "one_env")], progress=False)
    assert _metrics(tmp_path / "one_env") != _metrics(tmp_path / "alone")  # three envs a seed: another learner


def test_three_envs_start_the_seeds_episodes_0_1_2_then_each_the_next_as_it_ends(tmp_path, monkeypatch):
    from pgmj.training import adapters

    seeds = []
    original = adapters.TaskRows.reset

    def reset(self, row, seed):
        seeds.append((row, seed))
        return original(self, row, seed)

    monkeypatch.setattr(adapters.TaskRows, "reset", reset)
    train_seeds([(_config("reinforce:paper", 4, envs=3), tmp_path / "run")], progress=False)
    episode_seeds = [adapters.episode_seed(4, episode) for episode in range(6)]
    assert [seed for _, seed in seeds[:6]] == episode_seeds  # (the greedy evaluation's 20 resets follow)
    assert [row for row, _ in seeds[:3]] == [0, 1, 2]


def test_envs_is_part_of_the_runs_identity_and_one_env_keeps_the_hash_of_runs_before_the_field():
    from pgmj.training.config import fingerprint

    one, three = dataclasses.asdict(_config("ppo", 0)), dataclasses.asdict(_config("ppo", 0, envs=3))
    assert fingerprint(one) != fingerprint(three)
    assert fingerprint({k: v for k, v in one.items() if k != "envs"}) == fingerprint(one)
    with pytest.raises(ValueError, match="envs"):
        _config("ppo", 0, envs=0)


def test_cli_envs_flag_trains_that_many_envs_a_seed_and_resume_keeps_it(tmp_path, capsys):
    from pgmj.cli import main

    out = tmp_path / "run"
    assert main(["train", "--task", "cartpole/balance", "--agent", "reinforce:paper", "--episodes", "4", "--envs", "2",
                 "--no-progress", "--out", str(out)]) == 0
    assert json.loads((out / "config.json").read_text())["config"]["envs"] == 2
    assert main(["train", "--resume", str(out), "--envs", "3", "--no-progress"]) != 0
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1 and "--envs" in error[0]
    assert main(["train", "--task", "cartpole/balance", "--envs", "0", "--out", str(tmp_path / "bad")]) != 0
    assert "--envs" in capsys.readouterr().err


def test_a_checkpoint_that_cannot_be_written_ends_the_run_with_its_error(tmp_path, monkeypatch):
    """Checkpoints on the way are written by a background thread (`loop.SeedRun`): a failed write is not lost but
    raised (its OSError) at the run's next save, and the checkpoint before it stays as it was."""
    original, written = loop.atomic_write_bytes, []

    def disk_full_after_the_first(path, data):
        if path.name == "checkpoint.pt" and written:
            raise OSError(28, "No space left on device", str(path))
        written.append(path)
        original(path, data)

    monkeypatch.setattr(loop, "atomic_write_bytes", disk_full_after_the_first)
    out = tmp_path / "s0"
    with pytest.raises(OSError, match="No space left"):
        train_seeds([(_config("reinforce:paper", 0, episodes=9, checkpoint_every=3), out)], progress=False)
    import torch

    checkpoint = torch.load(out / "checkpoint.pt", weights_only=True)
    assert len(checkpoint["metrics"]) == 3 and not checkpoint["finished"]
    assert not (out / "policy.pt").exists() and _lock_free(out)


def _lock_free(out) -> bool:
    """The run folder's lock is released: a new run lock can be taken."""
    from pgmj.training.files import RunLock

    with RunLock(out):
        return True
