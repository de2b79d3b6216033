"""pgmj train: determinism, exact resume after SIGKILL, policies, bad input, a short training run."""

import csv
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from pgmj import cli
from pgmj.tasks import load
from pgmj.training.config import TrainConfig, criterion_met, parse_criterion
from pgmj.training.loop import train
from pgmj.training.policy_io import load_policy

REPO = Path(__file__).resolve().parents[1]


def metrics_without_wall_time(folder):
    with open(Path(folder) / "metrics.csv", newline="") as file:
        rows = list(csv.DictReader(file))
    for row in rows:
        del row["wall_time"]
    return rows


def identity_wrapper(env):
    """An env_wrapper for the tests (``test_train:identity_wrapper``)."""
    return env


def test_same_seed_gives_bit_identical_metrics(tmp_path):
    config = TrainConfig(episodes=15, seed=3)
    train(config, tmp_path / "a", progress=False)
    train(config, tmp_path / "b", progress=False)
    first, second = metrics_without_wall_time(tmp_path / "a"), metrics_without_wall_time(tmp_path / "b")
    assert len(first) == 15 and first == second
    train(TrainConfig(episodes=15, seed=4), tmp_path / "c", progress=False)
    assert metrics_without_wall_time(tmp_path / "c") != first


def test_sigkill_mid_run_then_resume_writes_the_same_metrics_as_an_uninterrupted_run(tmp_path):
    args = ["--task", "cartpole/balance_v0", "--agent", "actor-critic:paper", "--seed", "1",
            "--episodes", "60", "--checkpoint-every", "5", "--no-progress"]
    killed = tmp_path / "killed"
    process = subprocess.Popen([sys.executable, "-m", "pgmj.cli", "train", *args, "--out", str(killed)], cwd=REPO,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not (killed / "checkpoint.pt").exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.005)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert process.returncode == -signal.SIGKILL, "the run ended before it could be killed"
    checkpoint = torch.load(killed / "checkpoint.pt", weights_only=True)
    assert not checkpoint["finished"] and len(checkpoint["metrics"]) < 60
    resumed = subprocess.run([sys.executable, "-m", "pgmj.cli", "train", "--resume", str(killed), "--no-progress"],
                             cwd=REPO, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    straight = tmp_path / "straight"
    assert cli.main(["train", *args, "--out", str(straight)]) == 0
    assert metrics_without_wall_time(killed) == metrics_without_wall_time(straight)
    assert len(metrics_without_wall_time(straight)) == 60


def test_a_finished_run_returns_at_once_and_resume_continues_a_partial_one(tmp_path, monkeypatch):
    import pgmj.training.loop

    config = TrainConfig(episodes=12, checkpoint_every=4)
    summary = train(config, tmp_path / "run", progress=False)
    metrics_time = (tmp_path / "run" / "metrics.csv").stat().st_mtime_ns
    again = train(config, tmp_path / "run", progress=False)
    assert again == summary and (tmp_path / "run" / "metrics.csv").stat().st_mtime_ns == metrics_time
    assert summary["episodes"] == 12 and set(summary) >= {"episodes_to_solve", "solved", "episodes", "wall_time",
                                                          "final_mean100", "final_running_reward"}

    # A partial run: interrupted in episode 10, after the checkpoint of episode 8.
    real_criterion_met = pgmj.training.loop.criterion_met

    def interrupted_in_episode_10(criterion, running_reward, mean100, episodes, **statistics):
        if episodes == 10:
            raise KeyboardInterrupt
        return real_criterion_met(criterion, running_reward, mean100, episodes, **statistics)

    monkeypatch.setattr(pgmj.training.loop, "criterion_met", interrupted_in_episode_10)
    with pytest.raises(KeyboardInterrupt):
        train(config, tmp_path / "partial", progress=False)
    monkeypatch.undo()
    checkpoint = torch.load(tmp_path / "partial" / "checkpoint.pt", weights_only=True)
    assert not checkpoint["finished"] and len(checkpoint["metrics"]) == 8
    # mid-run only checkpoint.pt is written (it holds the metrics); metrics.csv comes at the end
    assert not (tmp_path / "partial" / "metrics.csv").exists()
    assert not (tmp_path / "partial" / "summary.json").exists()
    def wall_times(folder):
        with open(folder / "metrics.csv", newline="") as file:
            return [row["wall_time"] for row in csv.DictReader(file)]

    before = [row[5] for row in checkpoint["metrics"]]  # wall_time
    resumed = train(config, tmp_path / "partial", progress=False)
    assert resumed["episodes"] == 12
    assert [float(w) for w in wall_times(tmp_path / "partial")[:8]] == before  # episodes 1-8 kept from the checkpoint, not retrained
    assert metrics_without_wall_time(tmp_path / "partial") == metrics_without_wall_time(tmp_path / "run")


def test_short_training_reaches_running_reward_100_within_the_measured_bound(tmp_path):
    # Measured: seed 0 of the default preset crosses 100 at episode 113 (the one loop's noise draws, since
    # issue 23; the sequential engine's draws crossed at 52). The budget is well past
    # the bound, so a slower learner shows as a failure rather than as the budget running out.
    start = time.monotonic()
    summary = train(TrainConfig(seed=0, episodes=200, criterion="running_reward>100", until_solved=True),
                    tmp_path / "run", progress=False)
    assert summary["solved"] and summary["episodes_to_solve"] <= 125, summary["episodes_to_solve"]
    assert time.monotonic() - start < 60


def test_load_policy_acts_validly_on_discrete_and_continuous_tasks(tmp_path):
    for task in ("cartpole/balance_v0", "cartpole/balance_continuous"):
        folder = tmp_path / task.replace("/", "_")
        train(TrainConfig(task=task, episodes=3), folder, progress=False)
        domain, name = task.split("/")
        env = load(domain, name, task_kwargs={"random": 0})
        spec = env.action_spec()
        for path in (folder, folder / "policy.pt", folder / "checkpoint.pt"):
            policy = load_policy(path)
            assert policy.task == task and policy.config["agent"] == "ppo"
            timestep = env.reset()
            for greedy in (True, False):
                action = policy.act(timestep.observation, greedy=greedy)
                if name == "balance_continuous":
                    assert action.dtype == np.float64 and action.shape == (1,)
                    assert spec.minimum <= action[0] <= spec.maximum
                else:
                    assert isinstance(action, int) and 0 <= action < spec.num_values
                env.step(action)


@pytest.mark.parametrize("name", ["policy.pt", "checkpoint.pt"])
def test_truncated_or_corrupt_files_give_one_clear_sentence(tmp_path, name):
    folder = tmp_path / "run"
    train(TrainConfig(episodes=2), folder, progress=False)
    data = (folder / name).read_bytes()
    (folder / name).write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="corrupt or truncated") as error:
        load_policy(folder / name)
    assert "\n" not in str(error.value)
    (folder / name).write_bytes(b"not a torch file at all")
    with pytest.raises(ValueError, match="corrupt or truncated"):
        load_policy(folder / name)


def test_resume_with_a_truncated_checkpoint_is_a_one_line_cli_error(tmp_path, capsys):
    folder = tmp_path / "run"
    train(TrainConfig(episodes=20, checkpoint_every=5), folder, progress=False)
    state = torch.load(folder / "checkpoint.pt", weights_only=True)
    state["finished"] = False
    torch.save(state, folder / "checkpoint.pt")
    data = (folder / "checkpoint.pt").read_bytes()
    (folder / "checkpoint.pt").write_bytes(data[:100])
    assert cli.main(["train", "--resume", str(folder)]) == 2
    message = capsys.readouterr().err.strip()
    assert "corrupt or truncated" in message and len(message.splitlines()) == 1


@pytest.mark.parametrize("bad", [["--agent", "dqn"], ["--task", "cartpole/juggle"], ["--task", "gym:NoSuchEnv-v9"],
                                 ["--episodes", "0"], ["--episodes", "-3"], ["--lr", "nan"], ["--lr", "0"],
                                 ["--lr", "-0.1"], ["--criterion", "fastest"], ["--agent", "ppo:nonsense"],
                                 ["--hidden", "1.5"], ["--normalise-advantages", "maybe"]])
def test_bad_input_is_one_clear_error_and_writes_nothing(tmp_path, capsys, bad):
    out = tmp_path / "run"
    defaults = [] if "--episodes" in bad else ["--episodes", "5"]
    assert cli.main(["train", "--no-progress", "--out", str(out), *defaults, *bad]) == 2
    message = capsys.readouterr().err.strip().splitlines()
    assert len(message) == 1 and "error" in message[0]
    assert not out.exists()


def test_an_output_folder_holding_a_different_run_is_refused_and_left_untouched(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["train", "--episodes", "3", "--no-progress", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert cli.main(["train", "--episodes", "3", "--seed", "7", "--no-progress", "--out", str(out)]) == 2
    assert "different run" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    stranger = tmp_path / "stranger"
    stranger.mkdir()
    (stranger / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError):
        train(TrainConfig(episodes=3), stranger, progress=False)
    assert sorted(p.name for p in stranger.iterdir()) == ["notes.txt"]


def test_run_folder_holds_config_metrics_checkpoint_and_policy(tmp_path):
    train(TrainConfig(episodes=4), tmp_path / "run", progress=False)
    names = {p.name for p in (tmp_path / "run").iterdir()}
    assert {"config.json", "metrics.csv", "checkpoint.pt", "policy.pt", "summary.json"} <= names
    stored = json.loads((tmp_path / "run" / "config.json").read_text())
    assert stored["config"]["hyper_parameters"]["lr"] == TrainConfig().agent_config.lr and "torch" in stored["versions"]
    header = (tmp_path / "run" / "metrics.csv").read_text().splitlines()[0].split(",")
    assert header[:6] == ["episode", "return", "length", "running_reward", "mean100", "wall_time"]
    assert {"policy_loss", "value_loss", "entropy"} <= set(header)


def test_keep_policies_keeps_each_checkpoints_policy_and_changes_nothing_the_run_learns(tmp_path):
    from pgmj.training.config import fingerprint
    from pgmj.training.loop import kept_policies

    kept = TrainConfig(episodes=9, seed=2, checkpoint_every=4, keep_policies=True)
    plain = dataclasses.replace(kept, keep_policies=False)
    train(kept, tmp_path / "kept", progress=False)
    train(plain, tmp_path / "plain", progress=False)
    assert metrics_without_wall_time(tmp_path / "kept") == metrics_without_wall_time(tmp_path / "plain")
    assert fingerprint(dataclasses.asdict(kept)) == fingerprint(dataclasses.asdict(plain))
    assert not (tmp_path / "plain" / "policies").exists()
    files = kept_policies(tmp_path / "kept")
    assert sorted(files) == [4, 8, 9]  # every checkpoint's, the last one's at the run's end
    observation = {"position": np.zeros(1), "velocity": np.zeros(3)}
    final = load_policy(tmp_path / "kept")
    for episode, path in files.items():
        policy = load_policy(path)
        assert policy.task == kept.task
        same = all(torch.equal(a, b) for a, b in zip(policy.agent.state_dict().values(),
                                                     final.agent.state_dict().values()))
        assert same == (episode == 9), episode
    assert final.act(observation, greedy=True) in (0, 1)


def test_a_run_made_before_keep_policies_existed_is_still_the_same_run(tmp_path):
    config = TrainConfig(episodes=3, seed=1)
    train(config, tmp_path / "run", progress=False)
    path = tmp_path / "run" / "config.json"
    stored = json.loads(path.read_text())
    del stored["config"]["keep_policies"], stored["config"]["envs"]  # as a run of an earlier pgmj wrote it
    path.write_text(json.dumps(stored))
    before = metrics_without_wall_time(tmp_path / "run")
    assert train(config, tmp_path / "run", progress=False)["episodes"] == 3  # finished: read, not refused
    assert metrics_without_wall_time(tmp_path / "run") == before
    with pytest.raises(FileExistsError, match="keep_policies"):  # but asked to keep policies it never kept: refused
        train(dataclasses.replace(config, keep_policies=True), tmp_path / "run", progress=False)


def test_criteria_live_in_one_place():
    paper, gym = parse_criterion("paper"), parse_criterion("gym")
    assert criterion_met(paper, 195.01, 0, 1) and not criterion_met(paper, 195.0, 0, 1)
    assert criterion_met(gym, 0, 475.0, 100) and not criterion_met(gym, 0, 500.0, 99)
    assert parse_criterion("none") is None and parse_criterion("mean100>=300") == ("mean100", ">=", 300.0)


def test_gymnasium_ids_train_too(tmp_path):
    for task in ("gym:CartPole-v1", "gym:pgmj/CartPole-v0"):
        summary = train(TrainConfig(task=task, episodes=3), tmp_path / task.replace("/", "_").replace(":", "_"),
                        progress=False)
        assert summary["episodes"] == 3


def test_init_from_copies_weights_and_env_wrapper_is_applied(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    source = tmp_path / "source"
    train(TrainConfig(episodes=3, seed=5), source, progress=False)
    target = tmp_path / "target"
    train(TrainConfig(episodes=1, seed=6, init_from=str(source), env_wrapper="test_train:identity_wrapper",
                      checkpoint_every=1), target, progress=False)
    source_weights = torch.load(source / "policy.pt", weights_only=True)["agent"]
    # One episode of updates moves the weights a little from the source, far less than a fresh init would.
    train(TrainConfig(episodes=1, seed=6), tmp_path / "fresh", progress=False)
    fresh = torch.load(tmp_path / "fresh" / "policy.pt", weights_only=True)["agent"]
    target_weights = torch.load(target / "policy.pt", weights_only=True)["agent"]
    key = "actor_trunk.0.weight"
    assert (target_weights[key] - source_weights[key]).abs().mean() < (fresh[key] - source_weights[key]).abs().mean()
    with pytest.raises(ValueError, match="cannot import env_wrapper"):
        train(TrainConfig(episodes=1, env_wrapper="no_such_module:f"), tmp_path / "bad", progress=False)
    assert not (tmp_path / "bad").exists()


@pytest.mark.slow
def test_default_agent_ppo_solves_balance_v0_under_the_paper_criterion_within_190_episodes(tmp_path):
    """The median of 5 seeds against the paper's 190: one seed alone is one draw (seed 0 solves at 211 with
    constraints.txt's versions; the study's 50 seeds a median 134.5, reports/full)."""
    from pgmj.training.loop import train_seeds

    runs = [(TrainConfig(seed=seed, episodes=400, until_solved=True), tmp_path / f"seed{seed}") for seed in range(5)]
    summaries = train_seeds(runs, progress=False)
    print("episodes to solve:", [s["episodes_to_solve"] for s in summaries])
    assert all(s["solved"] for s in summaries)
    assert np.median([s["episodes_to_solve"] for s in summaries]) <= 190


@pytest.mark.parametrize("task", ["f1tenth/lane", "f1tenth/lane_continuous"])
def test_agents_train_unchanged_on_the_car_tasks(tmp_path, task):
    from pgmj.tasks import ALL_TASKS

    if tuple(task.split("/")) not in ALL_TASKS:
        pytest.skip(f"{task} is not built yet")
    for agent in ("ppo", "actor-critic", "reinforce"):
        train(TrainConfig(task=task, agent=agent, episodes=2), tmp_path / agent, progress=False)
        policy = load_policy(tmp_path / agent)
        env = load(*task.split("/"), task_kwargs={"random": 0})
        env.step(policy.act(env.reset().observation))


# ---------------------------------------------------------------------------------------------------------------------
# Per-agent flags and config.json
# ---------------------------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("bad,named", [
    (["--agent", "actor-critic:paper", "--update-every", "20"], "--update-every"),  # unbootstrapped segments
    (["--agent", "actor-critic:paper", "--critic-lr", "0.1"], "--critic-lr"),  # one shared network
    (["--agent", "actor-critic:paper", "--gae-lambda", "0.9"], "--gae-lambda"),
    (["--agent", "actor-critic", "--normalise-returns", "false"], "--normalise-returns"),  # A2C: GAE advantages
    (["--agent", "ppo", "--baseline", "value"], "--baseline"),
    (["--agent", "ppo", "--init", "keras"], "--init"),
    (["--agent", "reinforce:paper", "--baseline", "running"], "--baseline"),  # a no-op on normalised returns
    (["--agent", "reinforce:paper", "--critic-lr", "0.1"], "--critic-lr"),  # no value network
    (["--agent", "reinforce", "--epochs", "4"], "--epochs"),
    (["--agent", "linear-reinforce:as-written", "--gamma", "0.9"], "--gamma"),
    (["--agent", "linear-reinforce", "--hidden", "64"], "--hidden"),
])
def test_a_flag_the_agent_does_not_use_is_one_sentence_naming_it_and_writes_nothing(tmp_path, capsys, bad, named):
    out = tmp_path / "run"
    assert cli.main(["train", "--no-progress", "--episodes", "3", "--out", str(out), *bad]) == 2
    message = capsys.readouterr().err.strip().splitlines()
    assert len(message) == 1 and named in message[0]
    assert not out.exists()


@pytest.mark.parametrize("agent,listed,absent", [
    ("ppo", ["--clip-ratio", "--epochs", "--gae-lambda", "--minibatches"], ["--baseline", "--rule", "--shared-trunk"]),
    ("actor-critic:paper", ["--value-in-actor-loss", "--init", "--adam-eps"], ["--epochs", "--baseline"]),
    ("reinforce", ["--baseline", "--normalise-returns"], ["--clip-ratio", "--gae-lambda"]),
    ("linear-reinforce", ["--rule", "--lr"], ["--hidden", "--epochs"]),
])
def test_train_help_lists_the_chosen_agents_flags_only(capsys, agent, listed, absent):
    for argv in (["train", "--agent", agent, "--help"], ["train", "--help", "--agent", agent]):
        assert cli.main(argv) == 0
        text = capsys.readouterr().out
        assert all(f in text for f in listed) and not any(f + " " in text for f in absent)


@pytest.mark.parametrize("agent,unused", [("actor-critic:paper", {"gae_lambda", "update_every", "critic_lr", "epochs"}),
                                          ("actor-critic:tuned", {"normalise_returns", "value_in_actor_loss"}),
                                          ("ppo:default", {"baseline", "normalise_returns", "shared_trunk"}),
                                          ("reinforce:paper", {"critic_lr", "value_coef", "epochs"}),
                                          ("linear-reinforce:as-written", {"gamma", "normalise_returns", "hidden"})])
def test_config_json_holds_only_what_the_agent_uses(tmp_path, agent, unused):
    out = tmp_path / "run"
    train(TrainConfig(agent=agent, episodes=1), out, progress=False)
    stored = json.loads((out / "config.json").read_text())["config"]
    assert stored["agent"] + ":" + stored["preset"] == agent
    assert not unused & set(stored["hyper_parameters"]) and "lr" in stored["hyper_parameters"]
    assert TrainConfig(**stored) == TrainConfig(agent=agent, episodes=1)  # it round-trips


def test_resume_refuses_new_hyper_parameters(tmp_path, capsys):
    out = tmp_path / "run"
    train(TrainConfig(episodes=2), out, progress=False)
    assert cli.main(["train", "--resume", str(out), "--lr", "0.1"]) == 2
    assert "--lr" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------------------------------
# Exact resume for every agent, discrete and continuous, after a kill in the middle of an update cycle
# ---------------------------------------------------------------------------------------------------------------------

class Killed(BaseException):
    """Stands for SIGKILL: nothing after it runs, no handler catches it."""


def _optimizer_steps(monkeypatch, kill_at=None):
    """Counts every optimiser step (the one optimiser: torch's Adam, Keras's Adam, SGD); raises Killed at step
    `kill_at`."""
    from pgmj.agents.optim import Optimizer

    count = [0]
    for cls in (Optimizer,):
        original = cls.step

        def step(self, *args, _original=original, **kwargs):
            count[0] += 1
            if count[0] == kill_at:
                raise Killed
            return _original(self, *args, **kwargs)

        monkeypatch.setattr(cls, "step", step)
    return count


def _updates(monkeypatch, kill_at=None):
    from pgmj.agents.linear import LinearReinforce

    count, original = [0], LinearReinforce.update

    def update(self, batch):
        count[0] += 1
        if count[0] == kill_at:
            raise Killed
        return original(self, batch)

    monkeypatch.setattr(LinearReinforce, "update", update)
    return count


RESUME_CASES = [(f"{name}:{preset}", task) for name, agent in __import__("pgmj.agents").agents.AGENTS.items()
                for preset in agent.PRESETS
                for task in (("cartpole/balance_v0", "cartpole/balance_continuous") if name != "linear-reinforce"
                             else ("cartpole/balance_v0",))]


@pytest.mark.parametrize("agent,task", RESUME_CASES)
def test_a_run_killed_mid_update_cycle_resumes_bit_identically(tmp_path, monkeypatch, agent, task):
    # a preset that learns from rollouts (ppo:race's 2048 steps) gets 48-step ones: updates within five
    # episodes, and steps pending in every checkpoint
    rollout = {"rollout_steps": 48, "update_every": 32} if getattr(
        TrainConfig(agent=agent).agent_config, "rollout_steps", 0) else {}

    def config(episodes):
        return TrainConfig(task=task, agent=agent, seed=2, episodes=episodes, checkpoint_every=4,
                           hyper_parameters=rollout)

    counter = _updates if agent == "linear-reinforce:as-written" else _optimizer_steps
    with monkeypatch.context() as patch:  # how many steps five episodes take
        steps = counter(patch)
        train(config(5), tmp_path / "five", progress=False)
        # the 2nd step of episode 6: inside PPO's epochs, between A2C's segment updates
        kill_at = steps[0] + 2
    with monkeypatch.context() as patch:
        counter(patch, kill_at)
        with pytest.raises(Killed):
            train(config(12), tmp_path / "killed", progress=False)
    checkpoint = torch.load(tmp_path / "killed" / "checkpoint.pt", weights_only=True)
    assert len(checkpoint["metrics"]) == 4 and not checkpoint["finished"]  # the kill came after episode 4's save
    train(config(12), tmp_path / "killed", progress=False)
    train(config(12), tmp_path / "straight", progress=False)
    assert metrics_without_wall_time(tmp_path / "killed") == metrics_without_wall_time(tmp_path / "straight")
    killed = torch.load(tmp_path / "killed" / "policy.pt", weights_only=True)["agent"]
    straight = torch.load(tmp_path / "straight" / "policy.pt", weights_only=True)["agent"]
    assert killed.keys() == straight.keys() and all(torch.equal(killed[k], straight[k]) for k in killed)


# ---------------------------------------------------------------------------------------------------------------------
# Damaged checkpoints and diverging policies: one sentence
# ---------------------------------------------------------------------------------------------------------------------

def _unfinished_run(folder):
    train(TrainConfig(episodes=8, checkpoint_every=4), folder, progress=False)
    state = torch.load(folder / "checkpoint.pt", weights_only=True)
    # Unfinished as its config sees it: 4 of 8 episodes (a run is done when its rows reach config.episodes).
    state["finished"], state["metrics"], state["solved_at"] = False, state["metrics"][:4], None
    return state


@pytest.mark.parametrize("damage,expected", [
    (lambda s: s.pop("optimizer"), "lacks optimizer"),
    (lambda s: s.pop("torch_rng"), "lacks torch_rng"),
    (lambda s: s["agent"].pop("head.logits.bias"), "do not fit"),
    (lambda s: s["agent"].__setitem__("extra.weight", torch.zeros(2)), "do not fit"),
    (lambda s: s["agent"].__setitem__("value.weight", torch.zeros(3, 3)), "do not fit"),
    (lambda s: s.__setitem__("optimizer", {"state": {}, "param_groups": []}), "optimiser"),
    (lambda s: s.__setitem__("torch_rng", torch.zeros(3)), "random state"),
])
def test_resume_from_a_checkpoint_with_missing_or_wrong_keys_is_one_sentence(tmp_path, capsys, damage, expected):
    folder = tmp_path / "run"
    state = _unfinished_run(folder)
    damage(state)
    torch.save(state, folder / "checkpoint.pt")
    with pytest.raises(ValueError, match=expected) as error:
        train(TrainConfig(episodes=8, checkpoint_every=4), folder, progress=False)
    assert "\n" not in str(error.value)
    assert cli.main(["train", "--resume", str(folder), "--no-progress"]) == 2
    message = capsys.readouterr().err.strip().splitlines()
    assert len(message) == 1 and expected in message[0]


def test_a_policy_file_with_missing_or_wrong_keys_is_one_sentence(tmp_path):
    folder = tmp_path / "run"
    train(TrainConfig(episodes=2), folder, progress=False)
    state = torch.load(folder / "policy.pt", weights_only=True)
    for damage, expected in ((lambda s: s.pop("action_spec"), "lacks action_spec"),
                             (lambda s: s["agent"].pop("value.bias"), "do not fit"),
                             (lambda s: s.__setitem__("config", {"agent": "dqn"}), "invalid run configuration")):
        broken = {**state, "agent": dict(state["agent"]), "config": dict(state["config"])}
        damage(broken)
        torch.save(broken, tmp_path / "policy.pt")
        with pytest.raises(ValueError, match=expected) as error:
            load_policy(tmp_path / "policy.pt")
        assert "\n" not in str(error.value)


@pytest.mark.parametrize("how", ["nan weights after an update", "finite weights, overflowing outputs"])
def test_a_diverging_policy_ends_the_run_in_one_sentence_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch,
                                                                                          capsys, how):
    from pgmj.agents.ppo import PPO
    from pgmj.training.loop import SeedRun

    original_end, original_update = SeedRun.end_episode, PPO.update

    def end_episode(self, *args):  # after episode 5 (and its checkpoint) the weights break
        original_end(self, *args)
        if self.episode == 5:
            with torch.no_grad():
                if how.startswith("nan"):
                    self.agent._break_at_next_update = True
                else:
                    self.agent.head.logits.weight.fill_(3e38)  # finite; the logits overflow to inf

    def update(self, batch):
        result = original_update(self, batch)
        if getattr(self, "_break_at_next_update", False):
            with torch.no_grad():
                self.actor_trunk[0].weight.fill_(float("nan"))
        return result

    monkeypatch.setattr(SeedRun, "end_episode", end_episode)
    monkeypatch.setattr(PPO, "update", update)
    out = tmp_path / "run"
    assert cli.main(["train", "--seed", "1", "--episodes", "20", "--checkpoint-every", "5", "--no-progress",
                     "--out", str(out)]) == 2
    message = capsys.readouterr().err.strip().splitlines()
    assert len(message) == 1 and "the policy diverged at episode 6" in message[0]
    checkpoint = torch.load(out / "checkpoint.pt", weights_only=True)
    assert len(checkpoint["metrics"]) == 5 and not checkpoint["finished"]
    assert all(torch.isfinite(w).all() for w in checkpoint["agent"].values())
    assert len(metrics_without_wall_time(out)) == 5


def _pgmj_train(*args, **kwargs):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "pgmj.cli", "train", *map(str, args)], capture_output=True,
                          text=True, timeout=300, **kwargs)


def test_tensorboard_scalars_have_the_csv_columns(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    result = _pgmj_train("--task", "cartpole/balance", "--agent", "ppo", "--episodes", 3, "--seed", 0,
                         "--out", tmp_path / "run", "--tensorboard", tmp_path / "tb")
    assert result.returncode == 0, result.stderr
    (events_folder,) = [p.parent for p in (tmp_path / "tb").rglob("events.out.tfevents.*")]
    assert events_folder.relative_to(tmp_path / "tb").as_posix() == "cartpole-balance/ppo-default/seed0"
    events = EventAccumulator(str(events_folder))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    import csv

    with open(tmp_path / "run" / "metrics.csv") as file:
        rows = list(csv.DictReader(file))
    assert {"return", "length", "running_reward", "mean100", "wall_time", "env_steps_per_s"} <= tags
    assert [s.value for s in events.Scalars("return")] == [float(row["return"]) for row in rows]


def test_progress_in_a_log_is_a_few_lines_not_one_per_episode(tmp_path):
    result = _pgmj_train("--task", "cartpole/balance", "--agent", "ppo", "--episodes", 30, "--seed", 0,
                         "--out", tmp_path / "run")
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert 1 <= len(lines) <= 3, result.stderr  # 30 episodes in a few seconds: the closing line, maybe one more
    assert "\r" not in result.stderr
    assert lines[-1].startswith("ppo:default cartpole/balance s0: 30/30 ep in")


def test_a_second_train_on_a_folder_being_written_is_refused(tmp_path):
    import subprocess
    import sys
    import time as clock

    out = tmp_path / "run"
    first = subprocess.Popen([sys.executable, "-m", "pgmj.cli", "train", "--task", "cartpole/balance",
                              "--agent", "ppo", "--episodes", "100000", "--out", str(out)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = clock.monotonic() + 120
        while not (out / "config.json").is_file() and clock.monotonic() < deadline:
            clock.sleep(0.2)
        assert (out / "config.json").is_file()
        second = _pgmj_train("--resume", out)
        assert second.returncode == 2, second.stderr
        assert f"being written by another process (pid {first.pid})" in second.stderr
        assert len(second.stderr.strip().splitlines()) == 1
    finally:
        first.kill()
        first.wait()


def test_task_kwargs_reach_the_task_and_are_part_of_the_runs_identity(tmp_path):
    from pgmj.training.adapters import make_environment
    from pgmj.training.config import ConfigError, TrainConfig, fingerprint

    config = TrainConfig(task="f1tenth/lane", agent="ppo", task_kwargs={"speed": 4.0})
    assert make_environment(config, 0).env.task.speed == 4.0
    plain = dataclasses.asdict(TrainConfig(task="f1tenth/lane", agent="ppo"))
    assert fingerprint(dataclasses.asdict(config)) != fingerprint(plain)
    assert fingerprint({k: v for k, v in plain.items() if k != "task_kwargs"}) == fingerprint(plain)  # old runs' hash
    for bad in ({"random": 3}, {"speed": [4]}, [("speed", 4)]):
        with pytest.raises(ConfigError, match="task_kwargs"):
            TrainConfig(task="f1tenth/lane", task_kwargs=bad)
    with pytest.raises(ConfigError, match="takes none"):
        TrainConfig(task="gym:CartPole-v1", task_kwargs={"speed": 4.0})
