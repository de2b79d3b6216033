"""``pgmj compare``: several agents over several seeds, episodes-to-solve table and learning curves.

    pgmj compare --task cartpole/balance_v0 --agents actor-critic:paper,ppo,linear-reinforce:as-written --seeds 10 --out runs/cmp

Each (agent, seed) is one `pgmj.training.loop` run in ``OUT/AGENT-PRESET/seedS``, run in
parallel processes (`pgmj.training.pool`); running the same command again resumes unfinished
runs and reuses finished ones. An agent may name its preset: ``actor-critic:paper``.
It writes ``OUT/table.csv``, ``OUT/table.md`` and ``OUT/curves.png``.

The table's statistics (`pgmj.training.stats`): the median of episodes-to-solve with a 95%
bootstrap interval, an unsolved seed censored at the budget (it reads "> 500": a
failure cannot make an agent look faster, and nothing is NaN); beside it the
greedy return (`pgmj.training.evaluation`, 20 episodes a seed) as mean ± Student-t 95% CI
over seeds. The curves' bands are Student-t 95% CIs over seeds.
"""

import csv
import io
import json
import math
import os
from pathlib import Path

import numpy as np

from pgmj.training.config import TrainConfig
from pgmj.training.files import atomic_save_figure, atomic_write_text
from pgmj.training.run_files import read_metrics
from pgmj.training import pool
from pgmj.training.stats import censored_median_ci, mean_ci, mean_ci_columns
from pgmj.training.train_command import add_hyper_parameter_arguments, hyper_parameters_from_args

TABLE_COLUMNS = ("agent", "preset", "task", "criterion", "budget", "median_episodes_to_solve", "median_ci_low",
                 "median_ci_high", "solved", "seeds", "greedy_return", "greedy_return_ci", "greedy_seeds",
                 "median_wall_time_to_solve", "median_wall_time")


def parse_agents(text: str) -> list[tuple[str, str]]:
    """'reinforce,actor-critic:paper' -> [('reinforce', 'default'), ('actor-critic', 'paper')]."""
    pairs = []
    for item in text.split(","):
        agent, _, preset = item.strip().partition(":")
        pairs.append((agent, preset or "default"))
    return pairs


def run_seeds(configs_and_folders, workers: int = 2, log=print, tensorboard=None) -> list[dict]:
    """Runs (TrainConfig, folder) jobs in `workers` processes (`pgmj.training.pool`); returns their
    summaries in order, and raises the first failure's error.

    `tensorboard`: a folder for every run's TensorBoard scalars (`pgmj.training.tensorboard_scalars`)."""
    def report(result):
        if log and result["ok"]:
            summary = result["summary"]
            solved = summary["episodes_to_solve"] if summary["solved"] else "not solved"
            log(f"  {result['folder']}: {solved} ({summary['wall_time']:.1f} s)")

    results = pool.run_jobs(configs_and_folders, workers=workers, description=None, tensorboard=tensorboard,
                            progress=False, report=report)
    for result in results:
        if not result["ok"]:
            raise result["exception"]
    return [result["summary"] for result in results]


def read_run(folder) -> dict:
    """A run folder's config and summary."""
    folder = Path(folder)
    config = json.loads((folder / "config.json").read_text())["config"]
    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        raise FileNotFoundError(f"{folder} has not finished (no summary.json)")
    return {"config": config, "summary": json.loads(summary_path.read_text()), "folder": str(folder)}


def _budget(run) -> int:
    """The run's episode cap: an unsolved seed needed more than this."""
    return int(run["config"].get("episodes") or run["summary"]["episodes"])


def greedy_means(summaries) -> list[float]:
    """Each run's greedy-evaluation mean (`pgmj.training.evaluation`), for the runs that have one."""
    evaluations = [s.get("evaluation") or {} for s in summaries]
    return [e["mean"] for e in evaluations if e.get("mean") is not None]


def summarise(run_folders) -> list[dict]:
    """One table row per (agent, preset, task, criterion) over the given run folders."""
    groups = {}
    for folder in run_folders:
        run = read_run(folder)
        config = run["config"]
        key = (config["agent"], config["preset"], config["task"], config["criterion"])
        groups.setdefault(key, []).append(run)
    rows = []
    for (agent, preset, task, criterion), runs in groups.items():
        summaries = [run["summary"] for run in runs]
        budget = max(_budget(run) for run in runs)
        median = censored_median_ci([s["episodes_to_solve"] if s["solved"] else None for s in summaries], budget)
        greedy = mean_ci(greedy_means(summaries))
        solved_walls = [s["wall_time_to_solve"] for s in summaries if s["solved"]]
        rows.append({
            "agent": agent, "preset": preset, "task": task, "criterion": criterion, "budget": budget,
            "median_episodes_to_solve": str(median.median), "median_ci_low": str(median.low),
            "median_ci_high": str(median.high), "solved": median.solved, "seeds": median.n,
            "greedy_return": greedy.mean, "greedy_return_ci": greedy.half_width, "greedy_seeds": greedy.n,
            "median_wall_time_to_solve": float(np.median(solved_walls)) if solved_walls else math.inf,
            "median_wall_time": float(np.median([s["wall_time"] for s in summaries])),
        })
    return rows


def _format(value):
    if isinstance(value, float):
        if math.isnan(value):
            return "–"
        return "none solved" if math.isinf(value) else f"{value:.1f}" if value != int(value) else f"{int(value)}"
    return str(value)


def format_greedy(row) -> str:
    """The greedy return of a table row: "mean ± CI (n seeds)", "mean (1 seed)", or "–" when none was evaluated."""
    if not row.get("greedy_seeds"):
        return "–"
    if row["greedy_seeds"] == 1 or not math.isfinite(row["greedy_return_ci"]):
        return f"{row['greedy_return']:.1f} (1 seed)"
    return f"{row['greedy_return']:.1f} ± {row['greedy_return_ci']:.1f} ({row['greedy_seeds']} seeds)"


def write_table(rows, stem) -> tuple[Path, Path]:
    """`stem`.csv and `stem`.md, each written atomically."""
    stem = Path(stem)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, TABLE_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    csv_path, md_path = stem.with_suffix(".csv"), stem.with_suffix(".md")
    atomic_write_text(csv_path, buffer.getvalue())
    lines = ["| agent | preset | task | criterion | median episodes to solve [95% CI] | solved |"
             " greedy return, mean ± 95% CI over seeds | median wall-clock to solve, solved seeds (s) |",
             "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(f"| {row['agent']} | {row['preset']} | {row['task']} | {row['criterion']} | "
                     f"{row['median_episodes_to_solve']} [{row['median_ci_low']}, {row['median_ci_high']}] | "
                     f"{row['solved']}/{row['seeds']} | {format_greedy(row)} | "
                     f"{_format(row['median_wall_time_to_solve'])} |")
    atomic_write_text(md_path, "\n".join(lines) + "\n")
    return csv_path, md_path


def _stopped_at_criterion(folder) -> bool:
    try:
        run = read_run(folder)
    except (FileNotFoundError, ValueError, KeyError):
        return False
    return bool(run["config"].get("until_solved")) and bool(run["summary"].get("solved"))


def plot_learning_curves(curves: dict, png, metric: str = "running_reward", title: str | None = None) -> Path:
    """`curves` maps a label to run folders; draws mean ± Student-t 95% CI over seeds per episode to `png` (Agg).

    A run that stopped at its criterion (--until-solved) is held at its last value
    afterwards, so that the seeds that solved first do not drop out of the mean;
    any other shorter run leaves the mean where it ends, and the line ends where
    fewer than two seeds remain.
    """
    from pgmj.rendering.figures import subplots

    figure, axes = subplots(figsize=(7, 4.2), dpi=120)
    for label, folders in curves.items():
        series = [read_metrics(folder, metric) for folder in folders]
        length = max(len(s) for s in series)
        table = np.full((len(series), length), np.nan)
        for i, (folder, s) in enumerate(zip(folders, series)):
            table[i, :len(s)] = s
            if len(s) and _stopped_at_criterion(folder):
                table[i, len(s):] = s[-1]
        mean, half_width, count = mean_ci_columns(table)  # Student-t 95% over the seeds present
        keep = count >= min(2, len(series))
        mean, half_width = mean[keep], half_width[keep]
        episodes = np.arange(1, length + 1)[keep]
        axes.plot(episodes, mean, label=f"{label} (n={len(series)})")
        axes.fill_between(episodes, mean - half_width, mean + half_width, alpha=0.25)
    axes.set_xlabel("episode")
    axes.set_ylabel(metric)
    if metric == "running_reward":
        axes.axhline(195, color="grey", lw=0.8, ls="--")
    axes.set_title(title or f"{metric}: mean ± 95% CI over seeds")
    axes.legend(loc="lower right", fontsize=8)
    figure.tight_layout()
    return atomic_save_figure(figure, png)


def compare(task: str, agents, seeds: int, out, episodes: int = 500, criterion: str = "paper",
            until_solved: bool = False, workers: int = 2, overrides: dict | None = None, first_seed: int = 0,
            log=print, tensorboard=None) -> list[dict]:
    """Trains every (agent, preset) over `seeds` seeds in `out`, writes the table and curves, returns the rows."""
    out = Path(out)
    if seeds <= 0:
        raise ValueError(f"seeds must be a positive integer, got {seeds}")
    if workers <= 0:
        raise ValueError(f"workers must be a positive integer, got {workers}")
    jobs, groups = [], {}
    for agent, preset in agents:  # build every config first: bad input fails before anything is written
        for seed in range(first_seed, first_seed + seeds):
            config = TrainConfig(task=task, agent=agent, preset=preset, seed=seed, episodes=episodes,
                                 criterion=criterion, until_solved=until_solved,
                                 hyper_parameters=dict(overrides or {}))
            folder = out / f"{config.agent}-{config.preset}" / f"seed{seed}"
            jobs.append((config, folder))
            groups.setdefault(f"{config.agent} ({config.preset})", []).append(folder)
    out.mkdir(parents=True, exist_ok=True)
    if tensorboard is not None:
        from pgmj.training.tensorboard_scalars import check_available

        check_available()
    run_seeds(jobs, workers=workers, log=log, tensorboard=tensorboard)
    rows = summarise([folder for _, folder in jobs])
    write_table(rows, out / "table")
    plot_learning_curves(groups, out / "curves.png", title=f"{task}: running reward, mean ± 95% CI")
    return rows


def add_arguments(parser):
    parser.add_argument("--task", "--env", dest="task", default="cartpole/balance_v0")
    parser.add_argument("--agents", default="reinforce,actor-critic,ppo,linear-reinforce",
                        help="comma-separated agents, each optionally AGENT:PRESET; a hyper-parameter flag applies "
                             "to every one of them and must be one each uses (see pgmj train --agent NAME --help)")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--criterion", default="paper")
    parser.add_argument("--until-solved", action="store_true")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: the cores)")
    parser.add_argument("--out", required=True)
    parser.add_argument("--tensorboard", metavar="DIR", help="every run's metrics as TensorBoard scalars under DIR")
    add_hyper_parameter_arguments(parser)


def run(args) -> int:
    overrides = hyper_parameters_from_args(args)
    rows = compare(args.task, parse_agents(args.agents), args.seeds, args.out, episodes=args.episodes,
                   criterion=args.criterion, until_solved=args.until_solved, workers=args.workers,
                   overrides=overrides, first_seed=args.first_seed, tensorboard=args.tensorboard)
    print((Path(args.out) / "table.md").read_text(), end="")
    return 0
