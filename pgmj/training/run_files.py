"""A run folder's files, as the training loop writes them: ``metrics.csv`` (written, repaired and read
here only), ``summary.json``'s content, and the verdict on a folder: empty, or this very run."""

import csv
import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import torch

from pgmj.agents import make_agent
from pgmj.agents.policies import spec_from_dict
from pgmj.training.config import TrainConfig, race_task, read_config_json
from pgmj.training.files import TEMP_SUFFIX, atomic_write_text, load_pgmj_file, remove_stale_temp_files
from pgmj.training import tensorboard_scalars
from pgmj.training.adapters import make_environment, steps_as_one_batch, task_shape
from pgmj.training.policy_io import CHECKPOINT_KEYS, agent_from_file, check_checkpoint, load_agent_state, require_keys

METRIC_COLUMNS = ("episode", "return", "length", "running_reward", "mean100", "wall_time")
# A race's episode, from its last step's info (`pgmj.tasks.race.Race.step_info`): the laps completed, the first
# lap's time (from rest) and the best lap's (s; 0 where no lap was completed), finished (1: every lap driven, the
# info's is_success), off_track (1: it ended off the track) and the progress along the centreline (m).
RACE_COLUMNS = ("laps", "first_lap_time", "best_lap_time", "finished", "off_track", "progress")


def task_columns(task: str) -> tuple:
    """The metrics columns that `task`'s episodes add (after `METRIC_COLUMNS`, before the agent's losses)."""
    return RACE_COLUMNS if race_task(task) else ()


def metric_columns(config, agent) -> tuple:
    """metrics.csv's columns for run `config` with `agent`."""
    return METRIC_COLUMNS + task_columns(config.task) + tuple(agent.LOSS_NAMES)


def task_values(columns, info: dict) -> list:
    """The `task_columns` of an episode whose last step's info is `info`, as finite numbers."""
    if not columns:
        return []
    lap_times = list(info.get("lap_times", ()))
    values = {"laps": int(info.get("laps", 0)), "first_lap_time": float(lap_times[0]) if lap_times else 0.0,
              "best_lap_time": float(min(lap_times)) if lap_times else 0.0,
              "finished": float(bool(info.get("is_success", False))), "off_track": float(bool(info.get("off_track"))),
              "progress": float(info.get("progress", 0.0))}
    return [values[name] for name in columns]


def run_summary(config, rows, solved_at, wall_time) -> dict:
    last = rows[-1] if rows else None
    return {"task": config.task, "agent": config.agent, "preset": config.preset, "seed": config.seed,
            "criterion": config.criterion, "episodes_to_solve": solved_at, "solved": solved_at is not None,
            "episodes": len(rows), "wall_time": wall_time,
            "wall_time_to_solve": rows[solved_at - 1][5] if solved_at is not None else None,
            "final_mean100": last[4] if last else None, "final_running_reward": last[3] if last else None}


RUN_FILES = ("config.json", "metrics.csv", "checkpoint.pt", "policy.pt", "summary.json", "evaluation.csv")


def judge_folder(config: TrainConfig, out: Path, extend: bool = False, owned: bool = False) -> dict | None:
    """What `out` holds, for run `config`: None when it is absent or empty (a new run), else the fields of its
    config.json, which must be this run's (`extend`: its episodes may differ). Raises FileExistsError, one
    sentence, for a file, another run, or a folder of other things; ValueError for a run file that is a folder.

    `owned`: the caller holds ``out``'s `RunLock`, so that the verdict cannot change before it writes; it
    judges once without it first, to refuse a foreign folder before putting a lock file into it. Owned,
    it also removes the temp files a killed writer left (nobody else writes there)."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out} is a file, not a run folder; choose another output folder")
    if owned:
        remove_stale_temp_files(out, RUN_FILES)
    config_path = out / "config.json"
    if not config_path.exists():
        others = [p.name for p in out.iterdir() if p.name != ".lock"
                  and not (p.name.startswith(".") and p.name.endswith(TEMP_SUFFIX))] if out.is_dir() else []
        if others:
            raise FileExistsError(f"{out} exists and is not an empty folder or a pgmj run (it holds {others[0]}); "
                                  "choose another output folder")
        return None
    stored = read_config_json(config_path)
    current = dataclasses.asdict(config)
    differing = sorted(k for k in set(stored) | set(current) if stored.get(k) != current.get(k))
    if extend:
        differing = [k for k in differing if k != "episodes"]
    if differing == ["episodes"]:
        raise FileExistsError(f"{out} already holds this run with {stored['episodes']} episodes; give it "
                              f"{config.episodes} with `pgmj train --resume {out} --episodes {config.episodes}`, "
                              "or choose another output folder")
    if differing:
        raise FileExistsError(f"{out} already holds a different run (config differs in {', '.join(differing)}); "
                              f"choose another output folder")
    for name in RUN_FILES:
        if (out / name).is_dir():
            raise ValueError(f"{out / name} is a folder where the run's {name} belongs; move it away, "
                             "then run the same command again")
    return stored


def record_episodes(out: Path, config: TrainConfig, stored: dict):
    """config.json with `config`'s episodes, when ``--resume --episodes N`` changed them; each change is kept
    under "episodes_changed" ([from, to] pairs). Call it holding the folder's lock."""
    if stored["episodes"] == config.episodes:
        return
    path = Path(out) / "config.json"
    document = json.loads(path.read_text())
    document["config"] = dataclasses.asdict(config)
    document.setdefault("episodes_changed", []).append([stored["episodes"], config.episodes])
    atomic_write_text(path, json.dumps(document, indent=2) + "\n")


def run_done(config: TrainConfig, rows, solved_at) -> bool:
    """The run has trained its episodes, or met its criterion with until_solved: from the config, so that a
    finished run whose episodes were raised goes on."""
    return len(rows) >= config.episodes or (config.until_solved and solved_at is not None)


def metrics_text(columns, rows) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([repr(value) if isinstance(value, float) else value for value in row])
    return buffer.getvalue()


def write_metrics(path: Path, columns, rows):
    atomic_write_text(path, metrics_text(columns, rows))


def repair_metrics(path: Path, columns, rows) -> bool:
    """Rewrites ``metrics.csv`` from the checkpoint's `rows` when it disagrees with them (cut mid-line or
    mid-number, edited, missing); returns whether it did. Call it holding the folder's lock."""
    path = Path(path)
    text = metrics_text(columns, rows)
    try:
        if path.read_text() == text:
            return False
    except (FileNotFoundError, UnicodeDecodeError):
        pass
    atomic_write_text(path, text)
    return True


def open_run(config: TrainConfig, out: Path, extra_keys=(), extend: bool = False,
             check=None) -> tuple[dict | None, dict | None]:
    """Call holding ``out``'s `RunLock`: judges the folder (`judge_folder`, owned), and returns (its checkpoint,
    checked to be this run's and whole by `check_checkpoint`, or None for a new run or one that never reached
    a checkpoint; its config.json's fields, or None for a new run). A metrics.csv that disagrees with the
    checkpoint is rebuilt from it (`repair_metrics`), once the checkpoint has passed the engine's own
    `check(checkpoint, agent, path)` too (its optimiser, its random states). The engine records ``--resume --episodes``
    (`record_episodes`) once it has restored the checkpoint."""
    out = Path(out)
    stored = judge_folder(config, out, extend, owned=True)
    if stored is None:
        return None, None
    checkpoint, path = None, out / "checkpoint.pt"
    if path.exists():
        checkpoint = load_pgmj_file(path, "pgmj-checkpoint")
        require_keys(checkpoint, CHECKPOINT_KEYS + tuple(extra_keys), path)
        agent = saved_agent(config, checkpoint, path)
        columns = metric_columns(config, agent)
        check_checkpoint(checkpoint, config, columns, path)
        if check is not None:
            check(checkpoint, agent, path)
        if extend and len(checkpoint["metrics"]) > config.episodes:
            raise ValueError(f"{out} has trained {len(checkpoint['metrics'])} episodes already; "
                             f"--episodes must be at least that")
        repair_metrics(out / "metrics.csv", columns, checkpoint["metrics"])
    return checkpoint, stored


def build_run(config: TrainConfig, tensorboard=None, resuming: bool = False):
    """(environment, agent) of run `config`, as the loop starts it: torch seeded with the seed before the
    agent draws its weights; `config.init_from`'s weights copied in unless `resuming` (the checkpoint's
    replace them). Every bad input of a new run (a wrapper, an init_from file, TensorBoard) fails here. The
    environment is the run's own adapter where the loop steps adapters, else its task's `TaskShape` (the batch
    builds the envs)."""
    env = task_shape(config) if steps_as_one_batch(config) else make_environment(config, config.seed)
    torch.manual_seed(config.seed)
    agent = make_agent(config.agent, config.agent_config, env.observation_size, env.action_spec)
    if config.init_from is not None and not resuming:
        source, _, _ = agent_from_file(config.init_from)
        load_agent_state(agent, source.state_dict(), config.init_from, f"{config.agent}:{config.preset} agent")
    agent.fit_envs(config.envs)  # buffers that hold one entry an env, or N envs' steps (PPO's rollouts)
    if tensorboard is not None:
        tensorboard_scalars.check_available()
    return env, agent


def saved_agent(config: TrainConfig, checkpoint: dict, path):
    """The agent of `config` with `checkpoint`'s weights (their fit and finiteness checked), torch's RNG untouched."""
    try:
        observation_size, action_spec = int(checkpoint["observation_size"]), spec_from_dict(checkpoint["action_spec"])
    except (TypeError, KeyError, ValueError, AttributeError):
        raise ValueError(f"{path}: its observation size or action spec is not valid") from None
    with torch.random.fork_rng(devices=[]):
        try:
            agent = make_agent(config.agent, config.agent_config, observation_size, action_spec)
        except ValueError as error:
            raise ValueError(f"{path}: its observation size or action spec does not fit {config.agent} ({error})") \
                from None
        load_agent_state(agent, checkpoint["agent"], path, f"{config.agent}:{config.preset} agent")
    return agent


def finished_summary(config: TrainConfig, out: Path, checkpoint: dict,
                     evaluate_checkpoints: bool = False) -> dict:
    """A finished run's summary.json, or, where it is missing or disagrees with the checkpoint, the summary made
    again from the checkpoint (with the greedy evaluation of its policy) and written; `evaluate_checkpoints`: with
    the final checkpoint's row of evaluation.csv where it is missing. Call it holding the lock."""
    from pgmj.training import evaluation  # lazy: evaluation loads policies through pgmj.training.policy_io

    out, rows = Path(out), checkpoint["metrics"]
    expected = run_summary(config, rows, checkpoint["solved_at"], rows[-1][5] if rows else checkpoint["wall_time"])
    try:
        summary = json.loads((out / "summary.json").read_text())
        if isinstance(summary, dict) and all(summary.get(key) == value for key, value in expected.items()) \
                and isinstance(summary.get("evaluation"), dict):
            return summary
    except (OSError, ValueError):
        pass
    episode = len(rows)
    if evaluate_checkpoints and not any(row["episode"] == episode for row in evaluation.read_checkpoints(out)):
        # stopped between its final checkpoint and that checkpoint's row of evaluation.csv: the row too, as the
        # run would have written it (the same policy and starts as the summary's, so played once)
        expected["evaluation"] = evaluation.record_checkpoint(out, config, episode, source=out / "checkpoint.pt")
    else:
        expected["evaluation"] = evaluation.evaluate_run(out, config, source=out / "checkpoint.pt")
    atomic_write_text(out / "summary.json", json.dumps(expected, indent=2) + "\n")
    return expected


def read_metrics(folder, column: str) -> np.ndarray:
    """One column of a run folder's ``metrics.csv``, as floats (one value an episode); a ValueError naming the
    file and its line for one that is cut or corrupt, never a partial column."""
    path = Path(folder) / "metrics.csv"
    if path.is_dir():
        raise ValueError(f"{path} is a folder where the run's metrics.csv belongs; move it away")
    with open(path, newline="") as file:
        text = file.read()
    cut = f"{path} is cut or corrupt at line {{}}; `pgmj train --resume {folder}` rebuilds it from the run's checkpoint"
    if text and not text.endswith("\n"):  # every line pgmj writes ends in one: the last number may be cut short
        raise ValueError(cut.format(text.count("\n") + 1))
    with io.StringIO(text, newline="") as file:
        reader = csv.DictReader(file)
        if reader.fieldnames is None or column not in reader.fieldnames:
            raise ValueError(f"{path} has no {column} column: it is cut or is not a pgmj metrics.csv; "
                             f"`pgmj train --resume {folder}` rebuilds it from the run's checkpoint")
        values = []
        for row in reader:
            try:
                if None in row or any(value is None for value in row.values()):
                    raise ValueError
                values.append(float(row[column]))
                int(row["episode"])
            except (ValueError, KeyError, TypeError):
                raise ValueError(cut.format(reader.line_num)) from None
    return np.array(values)
