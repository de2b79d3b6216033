"""pgmj compare: parallel seeds, resume, the table's statistics, the learning-curve figure."""

import csv
import json
import math
from pathlib import Path

import pytest

from pgmj import cli
from pgmj.compare import parse_agents, plot_learning_curves, summarise, write_table


def fake_run(folder: Path, agent, seed, episodes_to_solve, wall=1.0, returns=(10.0, 20.0, 30.0)):
    folder.mkdir(parents=True)
    config = {"agent": agent, "preset": "p", "task": "cartpole/balance_v0", "criterion": "paper", "seed": seed}
    (folder / "config.json").write_text(json.dumps({"config": config}))
    solved = episodes_to_solve is not None
    (folder / "summary.json").write_text(json.dumps({
        "episodes_to_solve": episodes_to_solve, "solved": solved, "episodes": len(returns), "wall_time": wall,
        "wall_time_to_solve": wall if solved else None}))
    lines = ["episode,return,length,running_reward,mean100,wall_time"]
    running = 0.0
    for i, value in enumerate(returns, 1):
        running = 0.05 * value + 0.95 * running
        lines.append(f"{i},{value},{int(value)},{running},{value},{i * 0.1}")
    (folder / "metrics.csv").write_text("\n".join(lines) + "\n")
    return folder


def test_unsolved_seeds_count_as_never_in_the_median_and_iqr(tmp_path):
    folders = [fake_run(tmp_path / f"a{i}", "x", i, e) for i, e in enumerate([100, 120, 140, None])]
    (row,) = summarise(folders)
    assert row["solved"] == 3 and row["seeds"] == 4
    assert row["median_episodes_to_solve"] == 130 and row["iqr_low"] == 115 and math.isinf(row["iqr_high"])
    folders = [fake_run(tmp_path / f"b{i}", "y", i, e) for i, e in enumerate([100, None, None])]
    (row,) = summarise(folders)
    assert math.isinf(row["median_episodes_to_solve"])


def test_table_is_written_as_csv_and_markdown(tmp_path):
    folders = [fake_run(tmp_path / f"r{i}", "actor-critic", i, 100 + 10 * i, wall=2.0 + i) for i in range(3)]
    csv_path, md_path = write_table(summarise(folders), tmp_path / "table")
    (row,) = list(csv.DictReader(open(csv_path)))
    assert float(row["median_episodes_to_solve"]) == 110 and row["solved"] == "3"
    assert float(row["median_wall_time_to_solve"]) == 3.0
    assert "| actor-critic | p | cartpole/balance_v0 | paper | 110 | 105–115 | 3/3 | 3 |" in md_path.read_text()
    assert not list(tmp_path.glob("*.tmp"))


def test_learning_curves_png(tmp_path):
    groups = {"a": [fake_run(tmp_path / f"a{i}", "a", i, None, returns=(10.0 + i, 20.0, 30.0 + i)) for i in range(3)],
              "b": [fake_run(tmp_path / f"b{i}", "b", i, None, returns=(5.0, 6.0 + i)) for i in range(2)]}
    png = plot_learning_curves(groups, tmp_path / "curves.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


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
