"""The per-seed results behind every figure of the report: ``OUT/seeds.csv``, written and read here only.

| column            | meaning                                                                 |
|-------------------|-------------------------------------------------------------------------|
| task              | the training task (``domain/task`` or ``gym:ID``)                       |
| world             | the physics it trained in (`world_of`): ``mujoco`` (pgmj's MJCF models; the car's tyre beside it where the run named one), ``gym`` (Gymnasium's own equations), ``bicycle:MODEL`` (the reference models) |
| agent, preset     | the agent's name and its resolved preset (``pgmj.agents``)              |
| seed              | the run's seed                                                          |
| cap               | the run's episode cap: an unsolved seed needed more than this           |
| episodes_to_solve | the episode at which the run met its criterion; empty when unsolved     |
| solved            | 1 or 0                                                                  |
| greedy_return     | the final policy's greedy mean return (`pgmj.training.evaluation`); empty if not evaluated |
| run               | the run's folder under OUT: ``runs/train/...`` the plan's (and the MuJoCo–Gym comparison's), ``runs/race/...`` the race policies', ``runs/finetune/...``, ``runs/scratch/...`` the lane's transfer, ``runs/race-finetune/...``, ``runs/race-scratch/...`` the race's, ``runs/cross/...`` the cross matrix's |

The findings read their seeds from this file, so a reader who has only the report and this file can
recompute every median, IQM and verdict. Every training run of the study has a row: the plan's, the race
policies' (each world's), the transfers' and the cross matrix's (`add_runs`, once their sections have run).
`select` reads the plan's only (``runs/train``). A file written before the ``world`` column reads with each row's
world from its task, and one before the ``run`` column as the plan's.
"""

import csv
import io
from pathlib import Path

COLUMNS = ("task", "world", "agent", "preset", "seed", "cap", "episodes_to_solve", "solved", "greedy_return", "run")
PLAN_RUNS = "runs/train/"  # the run column's prefix of the plan's runs (`pgmj.study.plan.run_folder`'s kind "train")
FILE = "seeds.csv"


def world_of(task: str, task_kwargs=None) -> str:
    """The physics a run of `task` trains in: ``gym`` for a Gymnasium id, ``bicycle:MODEL`` for the reference models
    (`pgmj.tasks.bicycle`, ``model`` of `task_kwargs`, else its default), else ``mujoco`` (``mujoco:TYRE`` where
    `task_kwargs` names the car's ``tyre``)."""
    task_kwargs = task_kwargs or {}
    if task.startswith("gym:"):
        return "gym"
    if task.startswith("bicycle/"):
        if "model" not in task_kwargs:
            from pgmj.tasks.bicycle import DEFAULT_MODEL

            return f"bicycle:{DEFAULT_MODEL}"
        return f"bicycle:{task_kwargs['model']}"
    return f"mujoco:{task_kwargs['tyre']}" if "tyre" in task_kwargs else "mujoco"


def run_name(folder, out=None) -> str:
    """The run column: `folder` relative to `out` (where it lies under it), with forward slashes."""
    folder = Path(folder)
    if out is not None and folder.is_relative_to(out):
        folder = folder.relative_to(out)
    return folder.as_posix()


def rows_from_runs(jobs, summaries, out=None) -> list[dict]:
    """One row a finished run: `jobs` are the study's (TrainConfig, folder) pairs, `summaries` {folder: summary}."""
    rows = []
    for config, folder in jobs:
        summary = summaries.get(str(folder))
        if summary is None:
            continue  # failed: reported in the training table
        evaluation = summary.get("evaluation") or {}
        rows.append({"task": config.task, "world": world_of(config.task, config.task_kwargs), "agent": config.agent, "preset": config.preset, "seed": config.seed,
                     "cap": config.episodes,
                     "episodes_to_solve": summary["episodes_to_solve"] if summary["solved"] else "",
                     "solved": int(bool(summary["solved"])),
                     "greedy_return": "" if evaluation.get("mean") is None else repr(float(evaluation["mean"])),
                     "run": run_name(folder, out)})
    return rows


def add_runs(out: Path, jobs) -> Path:
    """OUT/seeds.csv with a row for each finished run of `jobs` (its summary.json read), replacing any row of the
    same run; the other rows kept as they are."""
    import json

    out = Path(out)
    summaries = {}
    for _, folder in jobs:
        path = Path(folder) / "summary.json"
        if path.is_file():
            summaries[str(folder)] = json.loads(path.read_text())
    new = rows_from_runs(jobs, summaries, out)
    names = {row["run"] for row in new}
    path = out / FILE
    kept = [dict(row) for row in csv.DictReader(io.StringIO(path.read_text()))] if path.is_file() else []
    return write(out, [row for row in kept if row.get("run") not in names] + new)


def write(out: Path, rows) -> Path:
    from pgmj.training.files import atomic_write_text

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, COLUMNS, lineterminator="\n", restval="")
    writer.writeheader()
    writer.writerows(rows)
    path = Path(out) / FILE
    atomic_write_text(path, buffer.getvalue())
    return path


def read(out: Path) -> list[dict]:
    """The rows of OUT/seeds.csv, typed (episodes_to_solve None when unsolved, greedy_return None when absent)."""
    path = Path(out) / FILE
    if not path.is_file():
        return []
    rows = []
    for row in csv.DictReader(io.StringIO(path.read_text())):
        rows.append({"task": row["task"], "world": row.get("world") or world_of(row["task"]), "agent": row["agent"], "preset": row["preset"], "seed": int(row["seed"]),
                     "cap": int(row["cap"]),
                     "episodes_to_solve": int(row["episodes_to_solve"]) if row["episodes_to_solve"] else None,
                     "solved": row["solved"] == "1",
                     "greedy_return": float(row["greedy_return"]) if row["greedy_return"] else None,
                     "run": row.get("run") or ""})
    return rows


def agent_preset(spec: str) -> tuple[str, str]:
    """(name, preset) of an agent written NAME or NAME:PRESET, the default preset resolved."""
    from pgmj.agents import agent_class

    name, _, preset = spec.partition(":")
    return name, preset or agent_class(name).DEFAULT_PRESET


def plan_rows(rows) -> list[dict]:
    """The rows of the plan's runs (``runs/train/``; a file from before the ``run`` column holds only those)."""
    return [r for r in rows if not r["run"] or r["run"].startswith(PLAN_RUNS)]


def select(rows, task: str, spec: str) -> list[dict]:
    """The rows of one (task, agent spec), by seed."""
    name, preset = agent_preset(spec)
    return sorted((r for r in plan_rows(rows) if r["task"] == task and r["agent"] == name and r["preset"] == preset),
                  key=lambda r: r["seed"])


__all__ = ["COLUMNS", "FILE", "add_runs", "agent_preset", "plan_rows", "read", "rows_from_runs", "select", "world_of", "write"]
