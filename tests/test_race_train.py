"""`pgmj train` on the race (issues 30 and 33): its train tracks only, the laps criterion, laps and lap times in
metrics.csv and TensorBoard, the return on the progress bar; resumable, the same seed the same metrics."""

import csv
import types

import numpy as np
import pytest

from pgmj import cli
from pgmj.tasks import load
from pgmj.tasks.race import TRAIN_TRACKS, race_track
from pgmj.training.adapters import DmEnvironment, episode_seed
from pgmj.training.config import ConfigError, TrainConfig, criterion_met, finished_streak, parse_criterion
from pgmj.training.progress import progress_postfix
from pgmj.training.run_files import RACE_COLUMNS, task_columns, task_values

# A race run small enough for a test: 64-step rollouts in 4 parts, 2 epochs (ppo:race's own are 2048, 32, 10)
# and races of 4 s (the untrained greedy policy stands still: each of the final evaluation's 20 episodes runs out)
SMALL = ["--update-every", "64", "--rollout-steps", "64", "--minibatches", "4", "--epochs", "2",
         "--task-kwargs", '{"time_limit": 4.0}']


def test_the_laps_criterion_counts_races_finished_in_a_row_and_fits_races_only():
    assert parse_criterion("laps") == ("finished_streak", ">=", 12.0)
    assert parse_criterion("finished_streak>=3") == ("finished_streak", ">=", 3.0)
    assert criterion_met(parse_criterion("laps"), 0.0, 0.0, 50, finished_streak=12)
    assert not criterion_met(parse_criterion("laps"), 1e9, 1e9, 50, finished_streak=11)
    columns = ("episode", "finished")
    assert finished_streak([[1, 1.0], [2, 0.0], [3, 1.0], [4, 1.0]], columns) == 2
    assert finished_streak([[1, 1.0]], ("episode", "return")) == 0
    TrainConfig(task="f1tenth/race", criterion="laps")
    TrainConfig(task="gym:pgmj/F1TenthRace-v0", criterion="laps")
    with pytest.raises(ConfigError, match="laps counts finished races, and cartpole/balance is not a race"):
        TrainConfig(task="cartpole/balance", criterion="laps")


def test_a_races_episode_gives_its_laps_lap_times_and_whether_it_finished():
    info = {"laps": 2, "lap_times": [8.1, 7.6], "progress": 132.0, "time": 15.7, "off_track": False,
            "is_success": True}
    assert task_columns("f1tenth/race") == RACE_COLUMNS and task_columns("cartpole/balance") == ()
    assert task_values(RACE_COLUMNS, info) == [2, 8.1, 7.6, 1.0, 0.0, 132.0]
    assert task_values(RACE_COLUMNS, {"laps": 0, "lap_times": [], "progress": 3.0, "off_track": True}) == \
        [0, 0.0, 0.0, 0.0, 1.0, 3.0]  # no lap: 0 s, so that every metric is a finite number
    env = DmEnvironment(load("f1tenth", "race", task_kwargs={"laps": 1, "random": 0}))
    env.reset(0)
    env.step(np.zeros(2))
    assert env.info()["is_success"] is False and env.info()["laps"] == 0


def test_the_train_tracks_are_drawn_from_each_episodes_seed_and_are_train_tracks_only():
    """`pgmj train`'s race (``track="train"``): the loop's adapter reseeds the task with the episode's seed, so the
    same run draws the same tracks, and only train tracks."""
    env = load("f1tenth", "race", task_kwargs={"track": "train", "random": 0})
    lengths = {race_track(name).length: name for name in TRAIN_TRACKS}
    adapter = DmEnvironment(env)

    def drawn(seed, episode):
        adapter.reset(episode_seed(seed, episode))
        return lengths[env.task.track.length]  # a KeyError for any other track

    first = [drawn(0, episode) for episode in range(60)]
    assert set(first) == set(TRAIN_TRACKS) and first == [drawn(0, episode) for episode in range(60)]
    assert first != [drawn(1, episode) for episode in range(60)]
    with pytest.raises(ValueError, match="lidar"):
        load("f1tenth", "race", task_kwargs={"track": "train", "lidar": 4, "random": 0})


def _rows(folder):
    with open(folder / "metrics.csv", newline="") as file:
        return [{k: v for k, v in row.items() if k != "wall_time"} for row in csv.DictReader(file)]


def test_pgmj_train_trains_the_race_on_its_train_tracks_resumably_and_the_same_seed_twice_alike(tmp_path, capsys):
    args = ["train", "--task", "f1tenth/race", "--agent", "ppo:race", *SMALL, "--no-progress"]
    assert cli.main([*args, "--episodes", "6", "--out", str(tmp_path / "a")]) == 0
    assert "not solved (laps)" in capsys.readouterr().out
    assert cli.main([*args, "--episodes", "6", "--out", str(tmp_path / "b")]) == 0
    assert cli.main([*args, "--episodes", "3", "--out", str(tmp_path / "c")]) == 0
    assert cli.main(["train", "--resume", str(tmp_path / "c"), "--episodes", "6", "--no-progress"]) == 0
    rows = _rows(tmp_path / "a")
    assert rows == _rows(tmp_path / "b") == _rows(tmp_path / "c")
    assert set(RACE_COLUMNS) | {"approx_kl", "clip_fraction", "explained_variance"} <= set(rows[0])
    assert any(float(row["approx_kl"]) != 0 for row in rows)  # it learnt in these 6 episodes
    config = TrainConfig(**{k: v for k, v in __import__("json").loads(
        (tmp_path / "a" / "config.json").read_text())["config"].items()})
    assert config.task_kwargs["track"] == "train" and config.env_wrapper is None and config.criterion == "laps"
    # a named track is trained on as asked, not the train tracks
    named = [*args[:-3], "--task-kwargs", '{"time_limit": 4.0, "track": "birch"}', "--no-progress"]
    assert cli.main([*named, "--episodes", "1", "--out", str(tmp_path / "d")]) == 0
    assert '"track": "birch"' in (tmp_path / "d" / "config.json").read_text()


def test_the_progress_bar_shows_the_return_and_the_laps():
    race = types.SimpleNamespace(columns=("episode", "return", "laps"), rows=[[1, 12.5, 1], [2, 30.25, 2]])
    other = types.SimpleNamespace(columns=("episode", "return", "laps"), rows=[[1, 3.0, 0]])
    assert progress_postfix([race], 0, 1) == {"solved": "0/1", "return": "30.2", "laps": "2"}
    assert progress_postfix([race, other], 1, 2)["return"] == "30.2"  # the median of the seeds' last returns
    assert progress_postfix([], 1, 1) == {"solved": "1/1"}


def test_tensorboard_gets_the_races_columns(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    assert cli.main(["train", "--task", "f1tenth/race", "--agent", "ppo:race", *SMALL, "--episodes", "2",
                     "--no-progress", "--out", str(tmp_path / "run"), "--tensorboard", str(tmp_path / "tb")]) == 0
    (folder,) = [p for p in (tmp_path / "tb").rglob("*") if p.is_dir() and any(p.glob("events.*"))]
    events = EventAccumulator(str(folder))
    events.Reload()
    assert set(RACE_COLUMNS) | {"approx_kl", "explained_variance", "return"} <= set(events.Tags()["scalars"])
