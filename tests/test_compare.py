"""pgmj compare: parallel seeds, resume, the table's statistics, the learning-curve figure."""

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from pgmj import cli
from pgmj.training.compare import parse_agents, plot_learning_curves, summarise, write_table


def fake_run(folder: Path, agent, seed, episodes_to_solve, wall=1.0, returns=(10.0, 20.0, 30.0), budget=300,
             greedy=None):
    folder.mkdir(parents=True)
    config = {"agent": agent, "preset": "p", "task": "cartpole/balance_v0", "criterion": "paper", "seed": seed,
              "episodes": budget}
    (folder / "config.json").write_text(json.dumps({"config": config}))
    solved = episodes_to_solve is not None
    summary = {"episodes_to_solve": episodes_to_solve, "solved": solved, "episodes": len(returns), "wall_time": wall,
               "wall_time_to_solve": wall if solved else None}
    if greedy is not None:
        summary["evaluation"] = {"episodes": 20, "mean": greedy, "ci": 1.0}
    (folder / "summary.json").write_text(json.dumps(summary))
    lines = ["episode,return,length,running_reward,mean100,wall_time"]
    running = 0.0
    for i, value in enumerate(returns, 1):
        running = 0.05 * value + 0.95 * running
        lines.append(f"{i},{value},{int(value)},{running},{value},{i * 0.1}")
    (folder / "metrics.csv").write_text("\n".join(lines) + "\n")
    return folder


def test_unsolved_seeds_are_censored_at_the_budget_never_nan(tmp_path):
    folders = [fake_run(tmp_path / f"a{i}", "x", i, e) for i, e in enumerate([100, 120, 140, None])]
    (row,) = summarise(folders)
    assert row["solved"] == 3 and row["seeds"] == 4 and row["budget"] == 300
    assert row["median_episodes_to_solve"] == "130" and row["median_ci_low"] == "100"
    assert row["median_ci_high"] == "> 300"  # resamples with two or more unsolved seeds
    folders = [fake_run(tmp_path / f"b{i}", "y", i, e) for i, e in enumerate([100, None, None])]
    (row,) = summarise(folders)
    assert row["median_episodes_to_solve"] == "> 300" and row["median_ci_high"] == "> 300"


def test_table_shows_the_median_ci_and_the_greedy_return_beside_it(tmp_path):
    folders = [fake_run(tmp_path / f"r{i}", "actor-critic", i, 100 + 10 * i, wall=2.0 + i, greedy=400.0 + 50 * i)
               for i in range(3)]
    csv_path, md_path = write_table(summarise(folders), tmp_path / "table")
    (row,) = list(csv.DictReader(open(csv_path)))
    assert row["median_episodes_to_solve"] == "110" and row["solved"] == "3"
    assert float(row["median_wall_time_to_solve"]) == 3.0
    assert float(row["greedy_return"]) == 450.0
    assert float(row["greedy_return_ci"]) == pytest.approx(4.303 * 50.0 / math.sqrt(3), rel=1e-3)  # t(2)·s/√n
    assert ("| actor-critic | p | cartpole/balance_v0 | paper | 110 [100, 120] | 3/3 | 450.0 ± 124.2 (3 seeds) | 3 |"
            in md_path.read_text())
    assert not list(tmp_path.glob("*.tmp"))


def test_learning_curves_png_draws_each_agent_with_a_t_band(tmp_path, monkeypatch):
    import imageio.v3 as iio
    from matplotlib.axes import Axes

    bands, real_fill = [], Axes.fill_between

    def recording_fill(self, x, low, high, **kwargs):
        bands.append((x, low, high))
        return real_fill(self, x, low, high, **kwargs)

    monkeypatch.setattr(Axes, "fill_between", recording_fill)
    groups = {"a": [fake_run(tmp_path / f"a{i}", "a", i, None, returns=(10.0 + i, 20.0, 30.0 + i)) for i in range(3)],
              "b": [fake_run(tmp_path / f"b{i}", "b", i, None, returns=(5.0, 6.0 + i)) for i in range(2)]}
    png = plot_learning_curves(groups, tmp_path / "curves.png", metric="return")
    image = iio.imread(png)
    assert image.shape[0] >= 400 and image.shape[1] >= 700 and image.shape[2] in (3, 4)
    assert image[..., :3].std() > 10  # not a blank canvas
    assert len(bands) == 2
    x, low, high = bands[0]  # agent a: returns (10, 11, 12), (20, 20, 20), (30, 31, 32) over 3 seeds
    assert list(x) == [1, 2, 3]
    t_se = 4.303 * 1.0 / math.sqrt(3)  # t(0.975, 2)·s/√n with s = 1
    np.testing.assert_allclose((np.asarray(high) - np.asarray(low)) / 2, [t_se, 0.0, t_se], rtol=1e-3)


def test_parse_agents_with_presets():
    assert parse_agents("reinforce,actor-critic:paper") == [("reinforce", "default"), ("actor-critic", "paper")]


def test_compare_runs_seeds_in_parallel_and_resumes_without_retraining(tmp_path, capsys):
    out = tmp_path / "cmp"
    argv = ["compare", "--task", "cartpole/balance_v0", "--agents", "actor-critic,linear-reinforce", "--seeds", "2",
            "--episodes", "4", "--workers", "2", "--out", str(out)]
    assert cli.main(argv) == 0
    assert {p.name for p in out.iterdir()} >= {"table.csv", "table.md", "curves.png"}
    rows = list(csv.DictReader(open(out / "table.csv")))
    assert [(r["agent"], r["seeds"]) for r in rows] == [("actor-critic", "2"), ("linear-reinforce", "2")]
    metrics = out / "actor-critic-tuned" / "seed1" / "metrics.csv"
    stamp = metrics.stat().st_mtime_ns
    assert cli.main(argv) == 0
    assert metrics.stat().st_mtime_ns == stamp  # finished runs are reused, not retrained


@pytest.mark.parametrize("bad", [["--agents", "dqn"], ["--seeds", "0"], ["--task", "nope/none"], ["--lr", "nan"]])
def test_compare_bad_input_writes_nothing(tmp_path, capsys, bad):
    out = tmp_path / "cmp"
    assert cli.main(["compare", "--episodes", "3", "--out", str(out), *bad]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.parametrize("argv", [["compare", "--help"], ["study", "-h"], ["compare", "--workers", "1"],
                                  ["compare", "--workers=1"], ["study", "--backend", "ray"]])
def test_no_worker_server_is_started_for_a_command_that_will_not_use_local_workers(argv, monkeypatch):
    from multiprocessing import forkserver

    from pgmj.training import pool

    started = []
    monkeypatch.setattr(forkserver, "ensure_running", lambda: started.append(True))
    assert not pool.start_worker_server(argv) and not started


def test_the_pool_forks_its_workers_from_a_server_that_imported_the_training_modules(monkeypatch):
    import multiprocessing
    from multiprocessing import forkserver

    from pgmj.training import pool

    if "forkserver" not in multiprocessing.get_all_start_methods():
        assert pool.pool_context().get_start_method() == "spawn"
        return
    started = []
    monkeypatch.setattr(forkserver, "ensure_running", lambda: started.append(True))
    assert pool.start_worker_server(["compare", "--task", "cartpole/balance", "--workers", "2"]) and started
    monkeypatch.undo()
    context = pool.pool_context()
    assert context.get_start_method() == "forkserver"
    # a worker has torch and the training loop imported before its task runs: forked from the preloaded server
    # (`eval` is a builtin: unpickling the task imports nothing of pgmj's)
    import concurrent.futures
    import functools

    probe = functools.partial(eval, "[name in __import__('sys').modules for name in ('torch', 'pgmj.training.loop')]")
    with concurrent.futures.ProcessPoolExecutor(1, mp_context=context) as executor:
        assert executor.submit(probe).result() == [True, True]
