"""``pgmj train``: train one agent on one task, with metrics, checkpoints and exact resume.

    pgmj train --task cartpole/balance_v0 --agent ppo --seed 0 --episodes 1000 --out runs/ppo0
    pgmj train --agent actor-critic:paper --help     # that agent's own flags
    pgmj train --resume runs/ppo0

A run is a folder: ``config.json`` (the run's settings, the agent's
hyper-parameters that it uses and only those, and the package versions),
``metrics.csv`` (one row an episode), ``checkpoint.pt`` (model, optimiser,
torch RNG, metrics; every `checkpoint_every` episodes, written atomically),
``policy.pt`` (the weights, for `load_policy`) and ``summary.json``.

Bad input is one sentence (ValueError) before anything is written: a flag the
agent does not use, a meaningless combination, a checkpoint with missing or
misfitting entries. A policy whose outputs or weights stop being finite ends the
run with "the policy diverged at episode N" (`PolicyDiverged`, a ValueError),
leaving the last checkpoint written, which was finite, in place.

Determinism: torch is seeded once from `seed`; episode i's start state is drawn
from a seed derived from (seed, i), so a resumed run replays the same starts.
On CPU the same config gives bit-identical metrics (wall_time aside).

A task is ``domain/task`` (`pgmj.tasks.load`) or ``gym:ID`` (`gymnasium.make`,
e.g. ``gym:CartPole-v1`` for Gym's analytic original, ``gym:pgmj/CartPole-v1``).
"""

import argparse
import csv
import dataclasses
import io
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from pgmj.training import evaluation
from pgmj.training import tensorboard_scalars
from pgmj.agents import AGENTS, agent_class, make_agent, resolve
from pgmj.agents.hyper import field_help, flag
from pgmj.agents.policies import Batch, PolicyDiverged, observation_vector, spec_from_dict, spec_to_dict
from pgmj.training.adapters import episode_seed, make_environment
from pgmj.training.files import RunLock, atomic_torch_save, atomic_write_bytes, atomic_write_text, load_pgmj_file, versions
from pgmj.training.progress import progress_bar

__all__ = ["TrainConfig", "train", "load_policy", "Policy", "PolicyDiverged", "make_environment", "atomic_write_bytes",
           "atomic_write_text", "atomic_torch_save", "load_pgmj_file", "versions"]

# ---------------------------------------------------------------------------------------------------------------------
# The run's configuration: the run's own settings and the agent's hyper-parameters
# ---------------------------------------------------------------------------------------------------------------------

@dataclasses.dataclass
class TrainConfig:
    """Everything that defines a run.

    `agent` is NAME or NAME:PRESET; `hyper_parameters` overrides the preset's
    values (`pgmj.agents.hyper.resolve` checks them). Once built, it holds every
    value the agent uses, and only those, and `agent_config` is the agent's own
    Config dataclass.
    """

    task: str = "cartpole/balance_v0"
    agent: str = "ppo"
    preset: str = "default"
    seed: int = 0
    episodes: int = 1000
    criterion: str = "paper"
    until_solved: bool = False
    checkpoint_every: int = 10
    env_wrapper: str | None = None
    init_from: str | None = None
    hyper_parameters: dict = dataclasses.field(default_factory=dict)
    engine: str = "sequential"  # "lockstep": pgmj.training.lockstep (seeds batched); a folder without it is sequential

    def __post_init__(self):
        if not isinstance(self.agent, str):
            raise ValueError(f"an agent is a name, got {self.agent!r}")
        name, _, preset = self.agent.partition(":")
        if preset:
            if self.preset not in ("default", preset):
                raise ValueError(f"--agent {self.agent} names preset {preset!r} but preset {self.preset!r} was given")
            self.agent, self.preset = name, preset
        agent = agent_class(self.agent)
        if self.preset == "default":
            self.preset = agent.DEFAULT_PRESET
        if not isinstance(self.hyper_parameters, dict):
            raise ValueError(f"hyper_parameters is a mapping of name to value, got {self.hyper_parameters!r}")
        self.agent_config = resolve(agent, self.preset, self.hyper_parameters)
        self.hyper_parameters = self.agent_config.used()
        self._check()

    def _check(self):
        check_task_name(self.task)
        parse_criterion(self.criterion)
        for name in ("episodes", "checkpoint_every"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if self.engine not in ENGINES:
            raise ValueError(f"engine is one of {', '.join(ENGINES)}, got {self.engine!r}")
        if self.env_wrapper is not None and ":" not in self.env_wrapper:
            raise ValueError(f"env_wrapper is written 'module:function', got {self.env_wrapper!r}")


ENGINES = ("sequential", "lockstep")


def hyper_parameter_fields() -> dict:
    """{name: dataclasses.Field} over every agent's Config (one flag a name)."""
    fields = {}
    for agent in AGENTS.values():
        for field in dataclasses.fields(agent.Config):
            fields.setdefault(field.name, field)
    return fields


HYPER_PARAMETERS = tuple(hyper_parameter_fields())


def check_task_name(task: str):
    if not isinstance(task, str):
        raise ValueError(f"a task is a string, got {task!r}")
    if task.startswith("gym:"):
        import gymnasium

        import pgmj.tasks.gym_ids  # noqa: F401  (registers pgmj/...)

        if task[4:] not in gymnasium.registry:
            raise ValueError(f"unknown Gymnasium id {task[4:]!r} (from task {task!r})")
    else:
        from pgmj.tasks import parse_task

        parse_task(task)


# ---------------------------------------------------------------------------------------------------------------------
# Criteria: the one home of "solved"
# ---------------------------------------------------------------------------------------------------------------------

RUNNING_REWARD_ALPHA = 0.05  # the paper's EMA: r ← 0.05·R + 0.95·r, from 0
CRITERIA = {  # name -> (statistic, comparison, threshold)
    "paper": ("running_reward", ">", 195.0),
    "gym": ("mean100", ">=", 475.0),
}


def parse_criterion(text: str):
    """'paper', 'gym', 'none', or a threshold form 'running_reward>195' / 'mean100>=475'."""
    if text == "none":
        return None
    if text in CRITERIA:
        return CRITERIA[text]
    for statistic in ("running_reward", "mean100"):
        for comparison in (">=", ">"):
            prefix = statistic + comparison
            if isinstance(text, str) and text.startswith(prefix):
                try:
                    threshold = float(text[len(prefix):])
                except ValueError:
                    break
                if math.isfinite(threshold):
                    return statistic, comparison, threshold
    raise ValueError(f"unknown criterion {text!r}; use paper, gym, none, or e.g. running_reward>195 or mean100>=475")


def criterion_met(criterion, running_reward: float, mean100: float, episodes: int) -> bool:
    if criterion is None:
        return False
    statistic, comparison, threshold = criterion
    if statistic == "mean100" and episodes < 100:
        return False  # Gym's criterion is over 100 consecutive episodes
    value = running_reward if statistic == "running_reward" else mean100
    return value > threshold if comparison == ">" else value >= threshold


# ---------------------------------------------------------------------------------------------------------------------
# Policies: load_policy
# ---------------------------------------------------------------------------------------------------------------------

class Policy:
    """A trained agent's policy: `act(observation, greedy=True)` gives an action valid for `task`'s spec."""

    def __init__(self, agent, config: dict, observation_size: int, action_spec):
        self.agent = agent
        self.config = config
        self.task = config["task"]
        self.observation_size = observation_size
        self.action_spec = action_spec

    def act(self, observation, greedy: bool = True):
        vector = observation_vector(observation)
        if vector.shape != (self.observation_size,):
            raise ValueError(f"the policy expects {self.observation_size} observation values, got {vector.size}")
        action, _ = self.agent.act(vector, greedy=greedy)
        return action


def _policy_file(path) -> Path:
    path = Path(path)
    return path / "policy.pt" if path.is_dir() else path


POLICY_KEYS = ("agent", "config", "observation_size", "action_spec")
CHECKPOINT_KEYS = POLICY_KEYS + ("optimizer", "torch_rng", "metrics", "running_reward", "solved_at", "wall_time",
                                 "finished")


def _require_keys(saved: dict, keys, path):
    missing = [key for key in keys if key not in saved]
    if missing:
        raise ValueError(f"{path} lacks {', '.join(missing)}: it is not a complete pgmj file")


def _load_agent_state(agent, state, path, what="agent"):
    """agent.load_state_dict, with one sentence for missing, unexpected or misshapen weights."""
    try:
        agent.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError, KeyError) as error:
        detail = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ValueError(f"{path}: the saved weights do not fit this {what} ({detail.rstrip('.:')})") from None


def _agent_from_file(path):
    path = _policy_file(path)
    saved = load_pgmj_file(path, "pgmj-policy|pgmj-checkpoint")
    _require_keys(saved, POLICY_KEYS, path)
    try:
        config = TrainConfig(**saved["config"])
        action_spec = spec_from_dict(saved["action_spec"])
        observation_size = int(saved["observation_size"])
    except (TypeError, KeyError, ValueError) as error:
        raise ValueError(f"{path} holds an invalid run configuration ({error})") from None
    agent = make_agent(config.agent, config.agent_config, observation_size, action_spec)
    _load_agent_state(agent, saved["agent"], path, f"{config.agent}:{config.preset} agent")
    return agent, saved, config


def load_policy(path) -> Policy:
    """The policy in a run folder, a policy.pt or a checkpoint.pt."""
    agent, saved, config = _agent_from_file(path)
    return Policy(agent, dataclasses.asdict(config), int(saved["observation_size"]),
                  spec_from_dict(saved["action_spec"]))


# ---------------------------------------------------------------------------------------------------------------------
# The training loop
# ---------------------------------------------------------------------------------------------------------------------

METRIC_COLUMNS = ("episode", "return", "length", "running_reward", "mean100", "wall_time")


def _write_metrics(path: Path, columns, rows):
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow([repr(value) if isinstance(value, float) else value for value in row])
    atomic_write_text(path, buffer.getvalue())


def _summary(config, rows, solved_at, wall_time) -> dict:
    last = rows[-1] if rows else None
    return {"task": config.task, "agent": config.agent, "preset": config.preset, "seed": config.seed,
            "criterion": config.criterion, "episodes_to_solve": solved_at, "solved": solved_at is not None,
            "episodes": len(rows), "wall_time": wall_time,
            "wall_time_to_solve": rows[solved_at - 1][5] if solved_at is not None else None,
            "final_mean100": last[4] if last else None, "final_running_reward": last[3] if last else None}


def _prepare_folder(config: TrainConfig, out: Path) -> bool:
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
    if out.exists() and (not out.is_dir() or any(p.name != ".lock" for p in out.iterdir())):
        raise FileExistsError(f"{out} exists and is not an empty folder or a pgmj run; choose another output folder")
    return False


def check_weights_finite(agent):
    for name, parameter in agent.named_parameters():
        if not bool(torch.isfinite(parameter).all()):
            raise PolicyDiverged(f"its weights {name} are not finite after an update")


def _restore(agent, checkpoint: dict, path, what: str):
    """The agent, its optimiser and torch's RNG as the checkpoint saved them; one sentence if they do not fit."""
    _load_agent_state(agent, checkpoint["agent"], path, what)
    try:
        if agent.optimizer is not None:
            agent.optimizer.load_state_dict(checkpoint["optimizer"])
        torch.set_rng_state(checkpoint["torch_rng"])
    except (RuntimeError, TypeError, ValueError, KeyError, AttributeError) as error:
        raise ValueError(f"{path}: the saved optimiser or random state does not fit this {what} "
                         f"({type(error).__name__})") from None
    metrics = checkpoint["metrics"]
    if not isinstance(metrics, list) or any(not isinstance(row, (list, tuple)) for row in metrics):
        raise ValueError(f"{path}: its metrics are not a list of rows")


def run_name(config: TrainConfig) -> str:
    """The run's name under a --tensorboard folder: TASK/AGENT-PRESET/seedN."""
    return f"{config.task.replace('/', '-').replace(':', '-')}/{config.agent}-{config.preset}/seed{config.seed}"


def train(config: TrainConfig, out, progress: bool = True, position: int | None = None,
          evaluate_checkpoints: bool = False, tensorboard=None) -> dict:
    """Trains (or resumes) the run `config` in folder `out`; returns its summary.

    `position` puts the progress bar on that terminal line (one per parallel
    worker) and clears it when the run ends; when stderr is not a terminal,
    progress is one line every >= 10 s instead (`pgmj.training.progress`). The summary
    holds the final policy's greedy evaluation (`pgmj.training.evaluation`);
    `evaluate_checkpoints` evaluates it at every checkpoint too, into
    ``evaluation.csv``. `tensorboard`, a folder, gets the metrics of every
    episode as TensorBoard scalars (`pgmj.training.tensorboard_scalars`). While it
    writes, the run holds ``out/.lock``: a second process on the same folder
    is refused with one sentence (FileExistsError)."""
    out = Path(out)
    if config.engine == "lockstep":  # pgmj.training.lockstep: the same run files, seeds batched
        from pgmj.training.lockstep import train_lanes

        (result,) = train_lanes([(config, out)], progress=progress, position=position,
                                evaluate_checkpoints=evaluate_checkpoints, tensorboard=tensorboard)
        if isinstance(result, Exception):
            raise result
        return result
    torch.set_num_threads(1)
    existing = _prepare_folder(config, out)
    checkpoint = None
    if existing and (out / "checkpoint.pt").is_file():
        checkpoint = load_pgmj_file(out / "checkpoint.pt", "pgmj-checkpoint")
        _require_keys(checkpoint, CHECKPOINT_KEYS, out / "checkpoint.pt")
        if checkpoint["finished"]:
            return json.loads((out / "summary.json").read_text()) if (out / "summary.json").is_file() else \
                _summary(config, checkpoint["metrics"], checkpoint["solved_at"], checkpoint["wall_time"])

    # Everything that can fail on bad input happens before the first file is written.
    env = make_environment(config, config.seed)
    torch.manual_seed(config.seed)
    agent = make_agent(config.agent, config.agent_config, env.observation_size, env.action_spec)
    if config.init_from is not None and checkpoint is None:
        source, _, _ = _agent_from_file(config.init_from)
        _load_agent_state(agent, source.state_dict(), config.init_from, f"{config.agent}:{config.preset} agent")
    criterion = parse_criterion(config.criterion)
    columns = METRIC_COLUMNS + agent.LOSS_NAMES

    if tensorboard is not None:
        tensorboard_scalars.check_available()
    with RunLock(out):
        rows, running_reward, solved_at, start, wall_before = [], 0.0, None, 0, 0.0
        if checkpoint is not None:
            _restore(agent, checkpoint, out / "checkpoint.pt", f"{config.agent}:{config.preset} agent")
            rows = [list(row) for row in checkpoint["metrics"]]
            running_reward = checkpoint["running_reward"]
            solved_at = checkpoint["solved_at"]
            start, wall_before = len(rows), checkpoint["wall_time"]
        else:
            out.mkdir(parents=True, exist_ok=True)
            atomic_write_text(out / "config.json", json.dumps(
                {"config": dataclasses.asdict(config), "versions": versions()}, indent=2) + "\n")

        def save(finished: bool, wall_time: float):
            state = {"agent": agent.state_dict(), "config": dataclasses.asdict(config),
                     "observation_size": env.observation_size, "action_spec": spec_to_dict(env.action_spec)}
            atomic_torch_save({"format": "pgmj-policy", **state}, out / "policy.pt")
            _write_metrics(out / "metrics.csv", columns, rows)
            optimizer = agent.optimizer.state_dict() if agent.optimizer is not None else {}
            atomic_torch_save({"format": "pgmj-checkpoint", **state, "optimizer": optimizer,
                               "torch_rng": torch.get_rng_state(), "metrics": rows, "running_reward": running_reward,
                               "solved_at": solved_at, "wall_time": wall_time, "finished": finished},
                              out / "checkpoint.pt")
            if evaluate_checkpoints:
                evaluation.record_checkpoint(out, config, len(rows))

        returns = [row[1] for row in rows]
        checkpointed = list(rows)  # the rows of the last checkpoint written
        clock = time.perf_counter()
        bar = progress_bar(total=config.episodes, initial=start, disable=not progress, unit="ep", position=position,
                           desc=f"{config.agent}:{config.preset} {config.task} s{config.seed}")
        scalars = tensorboard_scalars.EpisodeScalars(tensorboard, run_name(config))
        finished = solved_at is not None and config.until_solved
        episode = start
        while not finished and episode < config.episodes:
            # Roll out one episode; update every `agent.update_every` steps and at its end.
            observation = env.reset(episode_seed(config.seed, episode))
            segment_obs, segment_actions, segment_rewards = [], [], []
            episode_return, length, losses = 0.0, 0, {name: [] for name in agent.LOSS_NAMES}
            try:
                while True:
                    env_action, action = agent.act(observation)
                    next_observation, reward, discount, last = env.step(env_action)
                    segment_obs.append(observation)
                    segment_actions.append(action)
                    segment_rewards.append(reward)
                    episode_return += reward
                    length += 1
                    if last or (agent.update_every and len(segment_rewards) >= agent.update_every):
                        batch = Batch(segment_obs, segment_actions, segment_rewards, next_observation,
                                      discount, last)
                        for name, value in agent.update(batch).items():
                            losses[name].append(value)
                        check_weights_finite(agent)
                        segment_obs, segment_actions, segment_rewards = [], [], []
                    if last:
                        break
                    observation = next_observation
            except PolicyDiverged as error:
                bar.close()
                scalars.close()
                kept = f"the last good checkpoint, episode {len(checkpointed)}, is kept" if checkpointed \
                    else "no checkpoint was written"
                raise PolicyDiverged(f"the policy diverged at episode {episode + 1} ({error}); {kept} in {out}") from None

            episode += 1
            returns.append(episode_return)
            running_reward = RUNNING_REWARD_ALPHA * episode_return + (1 - RUNNING_REWARD_ALPHA) * running_reward
            mean100 = float(np.mean(returns[-100:]))
            wall_time = wall_before + time.perf_counter() - clock
            rows.append([episode, episode_return, length, running_reward, mean100, wall_time]
                        + [float(np.mean(losses[name])) if losses[name] else 0.0 for name in agent.LOSS_NAMES])
            if solved_at is None and criterion_met(criterion, running_reward, mean100, episode):
                solved_at = episode
                finished = config.until_solved
            finished = finished or episode >= config.episodes
            bar.update(1)
            bar.set_postfix(running_reward=f"{running_reward:.1f}", mean100=f"{mean100:.1f}")
            scalars.write(dict(zip(columns, rows[-1])))
            if finished or episode % config.checkpoint_every == 0:
                save(finished, wall_time)
                checkpointed[:] = rows
        bar.close()
        scalars.close()
        wall_time = wall_before + time.perf_counter() - clock
        summary = _summary(config, rows, solved_at, rows[-1][5] if rows else wall_time)
        summary["evaluation"] = evaluation.evaluate_run(out, config)
        atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
        return summary


# ---------------------------------------------------------------------------------------------------------------------
# The command line
# ---------------------------------------------------------------------------------------------------------------------

class _AgentHelp(argparse.Action):
    """-h/--help: shown by `run` once the whole line is parsed, for the --agent given (in any order)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=False, help="show the flags of --agent and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, True)


def add_hyper_parameter_arguments(parser, agent_name: str | None = None):
    """The hyper-parameter flags: those of `agent_name`, with each preset's value, or (None) every agent's,
    hidden from the help, checked against the chosen agent by `TrainConfig`."""
    if agent_name is None:
        for name in HYPER_PARAMETERS:
            parser.add_argument(flag(name), dest=name, default=None, help=argparse.SUPPRESS)
        return
    agent = agent_class(agent_name)
    group = parser.add_argument_group(f"{agent_name} hyper-parameters (default: the preset's; presets "
                                      f"{', '.join(agent.PRESETS)}, default {agent.DEFAULT_PRESET})")
    for field in dataclasses.fields(agent.Config):
        choices = field.metadata["choices"]
        metavar = "{" + ",".join(choices) + "}" if choices else "BOOL" if field.type is bool else field.type.__name__.upper()
        group.add_argument(flag(field.name), dest=field.name, default=None, metavar=metavar,
                           help=field_help(agent, field))


def _agent_help_text() -> str:
    def presets(agent):
        return [agent.DEFAULT_PRESET] + [p for p in agent.PRESETS if p != agent.DEFAULT_PRESET]

    return "; ".join(f"{name}[:{'|'.join(presets(agent))}]" for name, agent in AGENTS.items())


def add_arguments(parser, agent_name: str | None = None):
    # -h/--help replaced: it lists the chosen agent's flags, which argparse cannot know when it builds the parser.
    for container in (parser, parser._optionals):
        container.conflict_handler = "resolve"
    parser.add_argument("-h", "--help", action=_AgentHelp, dest="show_help")
    parser.add_argument("--task", "--env", dest="task", default=TrainConfig.task,
                        help="domain/task (e.g. cartpole/balance_v0) or gym:ID (e.g. gym:CartPole-v1)")
    parser.add_argument("--agent", default=TrainConfig.agent,
                        help=f"NAME or NAME:PRESET (the first preset is the default): {_agent_help_text()}")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=TrainConfig.episodes)
    parser.add_argument("--criterion", default="paper", help="paper, gym, none, or e.g. running_reward>195")
    parser.add_argument("--until-solved", action="store_true", help="stop at the criterion")
    parser.add_argument("--checkpoint-every", type=int, default=10, metavar="K")
    parser.add_argument("--env-wrapper", default=None, metavar="MODULE:FUNCTION")
    parser.add_argument("--init-from", default=None, metavar="RUN_OR_POLICY")
    parser.add_argument("--out", default=None, help="the run folder (e.g. runs/NAME)")
    parser.add_argument("--resume", default=None, metavar="DIR", help="continue the run in DIR")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--tensorboard", metavar="DIR",
                        help="also write each episode's metrics as TensorBoard scalars under DIR (pgmj[tensorboard])")
    parser.add_argument("--sequential", action="store_true",
                        help="the one-seed loop of pgmj.training.loop (default: the lockstep engine, pgmj.training.lockstep)")
    add_hyper_parameter_arguments(parser, agent_name)


def agent_help(prog: str, agent: str) -> str:
    """`pgmj train --agent NAME --help`: the run's flags and that agent's own."""
    name = agent.partition(":")[0]
    agent_class(name)
    parser = argparse.ArgumentParser(prog=prog, description=f"train one agent; the flags of {name}")
    add_arguments(parser, name)
    return parser.format_help()


def hyper_parameters_from_args(args) -> dict:
    return {name: getattr(args, name) for name in HYPER_PARAMETERS if getattr(args, name, None) is not None}


def config_from_args(args) -> TrainConfig:
    fields = {name: getattr(args, name) for name in ("task", "agent", "seed", "episodes", "criterion",
                                                      "until_solved", "checkpoint_every", "env_wrapper",
                                                      "init_from")}
    return TrainConfig(**fields, hyper_parameters=hyper_parameters_from_args(args),
                       engine="sequential" if getattr(args, "sequential", False) else "lockstep")


def load_config(run: Path) -> TrainConfig:
    path = Path(run) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run} holds no pgmj run (no config.json)")
    try:
        return TrainConfig(**json.loads(path.read_text())["config"])
    except (ValueError, KeyError, TypeError):
        raise ValueError(f"{path} is not a valid pgmj run configuration") from None


def run(args) -> int:
    if getattr(args, "show_help", False):
        print(agent_help(getattr(args, "_prog", "pgmj train"), args.agent), end="")
        return 0
    if args.resume is not None:
        given = [flag(name) for name in hyper_parameters_from_args(args)]
        if given:
            raise ValueError(f"--resume continues a run as it was configured; drop {', '.join(given)}")
        config, out = load_config(Path(args.resume)), Path(args.resume)
    elif args.out is None:
        raise ValueError("give --out DIR for a new run, or --resume DIR")
    else:
        config, out = config_from_args(args), Path(args.out)
    summary = train(config, out, progress=not args.no_progress, tensorboard=args.tensorboard)
    solved = (f"solved at episode {summary['episodes_to_solve']} ({config.criterion})" if summary["solved"]
              else f"not solved ({config.criterion})")
    print(f"{config.agent}:{config.preset} on {config.task}, seed {config.seed}: {solved}; "
          f"{summary['episodes']} episodes, running_reward {summary['final_running_reward']:.1f}, "
          f"mean100 {summary['final_mean100']:.1f}, {summary['wall_time']:.1f} s -> {out}")
    return 0
