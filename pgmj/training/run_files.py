"""A run folder's files, as both training engines write them: ``metrics.csv`` (written and read here
only), ``summary.json``'s content, and the check that a folder is empty or holds this very run."""

import csv
import dataclasses
import io
import json
from pathlib import Path

import numpy as np

from pgmj.training.config import TrainConfig
from pgmj.training.files import atomic_write_text, is_temp_file

METRIC_COLUMNS = ("episode", "return", "length", "running_reward", "mean100", "wall_time")


def write_metrics(path: Path, columns, rows):
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([repr(value) if isinstance(value, float) else value for value in row])
    atomic_write_text(path, buffer.getvalue())


def run_summary(config, rows, solved_at, wall_time) -> dict:
    last = rows[-1] if rows else None
    return {"task": config.task, "agent": config.agent, "preset": config.preset, "seed": config.seed,
            "criterion": config.criterion, "episodes_to_solve": solved_at, "solved": solved_at is not None,
            "episodes": len(rows), "wall_time": wall_time,
            "wall_time_to_solve": rows[solved_at - 1][5] if solved_at is not None else None,
            "final_mean100": last[4] if last else None, "final_running_reward": last[3] if last else None}


def prepare_folder(config: TrainConfig, out: Path) -> bool:
    """Returns True when `out` holds this run already; raises FileExistsError for a different one."""
    config_path = out / "config.json"
    if config_path.is_file():
        try:
            stored = json.loads(config_path.read_text())["config"]
        except (ValueError, KeyError):
            raise ValueError(f"{config_path} is not a pgmj run's config.json") from None
        stored.setdefault("engine", "sequential")  # folders from before the lockstep engine
        current = dataclasses.asdict(config)
        if stored != current:
            differing = sorted(k for k in set(stored) | set(current) if stored.get(k) != current.get(k))
            raise FileExistsError(f"{out} already holds a different run (config differs in {', '.join(differing)}); "
                                  f"choose another output folder")
        return True
    # A run killed before its config.json landed leaves only its lock and temp files: nothing of a run yet.
    if out.exists() and (not out.is_dir() or any(p.name != ".lock" and not is_temp_file(p) for p in out.iterdir())):
        raise FileExistsError(f"{out} exists and is not an empty folder or a pgmj run; choose another output folder")
    return False


def read_metrics(folder, column: str) -> np.ndarray:
    """One column of a run folder's ``metrics.csv``, as floats (one value an episode)."""
    with open(Path(folder) / "metrics.csv", newline="") as file:
        return np.array([float(row[column]) for row in csv.DictReader(file)])
