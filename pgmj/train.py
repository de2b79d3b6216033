"""``pgmj train``: train one agent on one task, with metrics, checkpoints and exact resume.

    pgmj train --task cartpole/balance_v0 --agent actor-critic --seed 0 --episodes 1000 --out runs/ac0
    pgmj train --resume runs/ac0

A run is a folder: ``config.json`` (the full `TrainConfig` and the package
versions), ``metrics.csv`` (one row an episode), ``checkpoint.pt`` (model,
optimiser, torch RNG, episode index, metrics; every `checkpoint_every`
episodes, written atomically), ``policy.pt`` (the weights, for `load_policy`)
and ``summary.json``.

Determinism: torch is seeded once from `seed`; episode i's start state is drawn
from a seed derived from (seed, i), so a resumed run replays the same starts.
On CPU the same config gives bit-identical metrics (wall_time aside).

A task is ``domain/task`` (`pgmj.tasks.load`) or ``gym:ID`` (`gymnasium.make`,
e.g. ``gym:CartPole-v1`` for Gym's analytic original, ``gym:pgmj/CartPole-v1``).
"""

import csv
import dataclasses
import io
import json
import math
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from pgmj import evaluation
from pgmj.agents import AGENTS, make_agent
from pgmj.agents.policies import Batch, observation_vector, spec_from_dict, spec_to_dict
from pgmj.environments import episode_seed, make_environment
from pgmj.files import atomic_torch_save, atomic_write_bytes, atomic_write_text, load_pgmj_file, versions

__all__ = ["TrainConfig", "train", "load_policy", "Policy", "make_environment", "atomic_write_bytes",
           "atomic_write_text", "atomic_torch_save", "load_pgmj_file", "versions"]

# ---------------------------------------------------------------------------------------------------------------------
# Hyper-parameters and presets
# ---------------------------------------------------------------------------------------------------------------------

# Every hyper-parameter's value when a preset does not set it.
BASE = dict(hidden=128, layers=1, activation="relu", shared_trunk=True, lr=0.01, critic_lr=0.01, gamma=0.99,
            advantage="mc", gae_lambda=0.95, normalise_returns=True, normalise_advantages=False, baseline="none",
            update_every=0, epochs=1, clip_ratio=0.2, entropy_coef=0.0, value_coef=1.0, critic_loss="huber",
            loss_reduction="sum", max_grad_norm=0.0)

PRESETS = {
    "actor-critic": {
        # shared/REFERENCE.md: the seed's Keras example, exactly.
        "paper": dict(),
        # pgmj's own: separate critic, GAE(λ), an update every 20 steps with 4 clipped epochs.
        "tuned": dict(shared_trunk=False, hidden=64, activation="tanh", lr=3e-3, critic_lr=1e-2,
                      advantage="gae", gae_lambda=0.95, normalise_advantages=False, update_every=20, epochs=4,
                      clip_ratio=0.2, critic_loss="mse", loss_reduction="mean", value_coef=1.0, max_grad_norm=0.5),
    },
    "reinforce": {
        # The Keras network with Monte-Carlo returns and no critic.
        "paper": dict(),
        "tuned": dict(lr=0.01, baseline="value", critic_lr=0.01, loss_reduction="mean", value_coef=1.0),
    },
    "linear-reinforce": {
        "paper": dict(lr=0.1, normalise_returns=True, loss_reduction="sum"),  # lr measured: 0.01 too slow, 1.0 unstable
    },
}
DEFAULT_PRESET = {"actor-critic": "tuned", "reinforce": "tuned", "linear-reinforce": "paper"}

CHOICES = dict(activation=("relu", "tanh"), advantage=("mc", "gae"), baseline=("none", "running", "value"),
               critic_loss=("huber", "mse"), loss_reduction=("sum", "mean"))


@dataclasses.dataclass
class TrainConfig:
    """Everything that defines a run. Hyper-parameters left None come from the (agent, preset) preset."""

    task: str = "cartpole/balance_v0"
    agent: str = "actor-critic"
    preset: str = "default"
    seed: int = 0
    episodes: int = 1000
    criterion: str = "paper"
    until_solved: bool = False
    checkpoint_every: int = 10
    env_wrapper: str | None = None
    init_from: str | None = None
    hidden: int | None = None
    layers: int | None = None
    activation: str | None = None
    shared_trunk: bool | None = None
    lr: float | None = None
    critic_lr: float | None = None
    gamma: float | None = None
    advantage: str | None = None
    gae_lambda: float | None = None
    normalise_returns: bool | None = None
    normalise_advantages: bool | None = None
    baseline: str | None = None
    update_every: int | None = None
    epochs: int | None = None
    clip_ratio: float | None = None
    entropy_coef: float | None = None
    value_coef: float | None = None
    critic_loss: str | None = None
    loss_reduction: str | None = None
    max_grad_norm: float | None = None

    def __post_init__(self):
        if self.agent not in AGENTS:
            raise ValueError(f"unknown agent {self.agent!r}; valid agents: {', '.join(AGENTS)}")
        if self.preset == "default":
            self.preset = DEFAULT_PRESET[self.agent]
        if self.preset not in PRESETS[self.agent]:
            raise ValueError(f"unknown preset {self.preset!r} for agent {self.agent!r}; "
                             f"valid presets: {', '.join(PRESETS[self.agent])}")
        values = {**BASE, **PRESETS[self.agent][self.preset]}
        for name, value in values.items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        self._check()

    def _check(self):
        check_task_name(self.task)
        parse_criterion(self.criterion)
        for name in ("episodes", "checkpoint_every", "hidden", "layers", "epochs"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if isinstance(self.update_every, bool) or not isinstance(self.update_every, int) or self.update_every < 0:
            raise ValueError(f"update_every must be an integer ≥ 0 (0: at each episode's end), got {self.update_every!r}")
        for name in ("lr", "critic_lr"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        for name in ("gamma", "gae_lambda"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 <= value <= 1):
                raise ValueError(f"{name} must be in [0, 1], got {value!r}")
        for name in ("clip_ratio", "entropy_coef", "value_coef", "max_grad_norm"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number ≥ 0, got {value!r}")
        for name, choices in CHOICES.items():
            if getattr(self, name) not in choices:
                raise ValueError(f"{name} must be one of {', '.join(choices)}, got {getattr(self, name)!r}")
        if self.env_wrapper is not None and ":" not in self.env_wrapper:
            raise ValueError(f"env_wrapper is written 'module:function', got {self.env_wrapper!r}")


HYPER_PARAMETERS = tuple(BASE)


def check_task_name(task: str):
    if not isinstance(task, str):
        raise ValueError(f"a task is a string, got {task!r}")
    if task.startswith("gym:"):
        import gymnasium

        import pgmj.envs  # noqa: F401  (registers pgmj/...)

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


def _agent_from_file(path):
    saved = load_pgmj_file(_policy_file(path), "pgmj-policy|pgmj-checkpoint")
    config = TrainConfig(**saved["config"])
    action_spec = spec_from_dict(saved["action_spec"])
    agent = make_agent(config, int(saved["observation_size"]), action_spec)
    try:
        agent.load_state_dict(saved["agent"])
    except RuntimeError:
        raise ValueError(f"{path}: the saved weights do not fit a {config.agent} agent") from None
    return agent, saved


def load_policy(path) -> Policy:
    """The policy in a run folder, a policy.pt or a checkpoint.pt."""
    agent, saved = _agent_from_file(path)
    return Policy(agent, saved["config"], int(saved["observation_size"]), spec_from_dict(saved["action_spec"]))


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
        current = dataclasses.asdict(config)
        if stored != current:
            differing = sorted(k for k in set(stored) | set(current) if stored.get(k) != current.get(k))
            raise FileExistsError(f"{out} already holds a different run (config differs in {', '.join(differing)}); "
                                  f"choose another output folder")
        return True
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(f"{out} exists and is not an empty folder or a pgmj run; choose another output folder")
    return False


def train(config: TrainConfig, out, progress: bool = True, position: int | None = None,
          evaluate_checkpoints: bool = False) -> dict:
    """Trains (or resumes) the run `config` in folder `out`; returns its summary.

    `position` puts the progress bar on that terminal line (one per parallel
    worker) and clears it when the run ends. The summary holds the final policy's
    greedy evaluation (`pgmj.evaluation`); `evaluate_checkpoints` evaluates it at
    every checkpoint too, into ``evaluation.csv``."""
    out = Path(out)
    torch.set_num_threads(1)
    existing = _prepare_folder(config, out)
    checkpoint = None
    if existing and (out / "checkpoint.pt").is_file():
        checkpoint = load_pgmj_file(out / "checkpoint.pt", "pgmj-checkpoint")
        if checkpoint["finished"]:
            return json.loads((out / "summary.json").read_text()) if (out / "summary.json").is_file() else \
                _summary(config, checkpoint["metrics"], checkpoint["solved_at"], checkpoint["wall_time"])

    # Everything that can fail on bad input happens before the first file is written.
    env = make_environment(config, config.seed)
    torch.manual_seed(config.seed)
    agent = make_agent(config, env.observation_size, env.action_spec)
    if config.init_from is not None and checkpoint is None:
        source, _ = _agent_from_file(config.init_from)
        try:
            agent.load_state_dict(source.state_dict())
        except RuntimeError:
            raise ValueError(f"the weights in {config.init_from} do not fit this {config.agent} agent "
                             f"(different network shape)") from None
    criterion = parse_criterion(config.criterion)
    columns = METRIC_COLUMNS + agent.LOSS_NAMES

    rows, running_reward, solved_at, start, wall_before = [], 0.0, None, 0, 0.0
    if checkpoint is not None:
        agent.load_state_dict(checkpoint["agent"])
        agent.optimizer.load_state_dict(checkpoint["optimizer"])
        torch.set_rng_state(checkpoint["torch_rng"])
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
        atomic_torch_save({"format": "pgmj-checkpoint", **state, "optimizer": agent.optimizer.state_dict(),
                           "torch_rng": torch.get_rng_state(), "metrics": rows, "running_reward": running_reward,
                           "solved_at": solved_at, "wall_time": wall_time, "finished": finished},
                          out / "checkpoint.pt")
        if evaluate_checkpoints:
            evaluation.record_checkpoint(out, config, len(rows))

    returns = [row[1] for row in rows]
    clock = time.perf_counter()
    bar = tqdm(total=config.episodes, initial=start, disable=not progress, unit="ep", dynamic_ncols=True,
               position=position, leave=position is None,
               desc=None if position is None else f"{config.agent} {config.task} s{config.seed}")
    finished = solved_at is not None and config.until_solved
    episode = start
    while not finished and episode < config.episodes:
        # Roll out one episode; update every `agent.update_every` steps and at its end.
        observation = env.reset(episode_seed(config.seed, episode))
        segment_obs, segment_actions, segment_rewards = [], [], []
        episode_return, length, losses = 0.0, 0, {name: [] for name in agent.LOSS_NAMES}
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
                segment_obs, segment_actions, segment_rewards = [], [], []
            if last:
                break
            observation = next_observation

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
        if finished or episode % config.checkpoint_every == 0:
            save(finished, wall_time)
    bar.close()
    wall_time = wall_before + time.perf_counter() - clock
    summary = _summary(config, rows, solved_at, rows[-1][5] if rows else wall_time)
    summary["evaluation"] = evaluation.evaluate_run(out, config)
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return summary


# ---------------------------------------------------------------------------------------------------------------------
# The command line
# ---------------------------------------------------------------------------------------------------------------------

def _bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"expected true or false, got {text!r}")


def add_hyper_parameter_arguments(parser):
    group = parser.add_argument_group("hyper-parameters (default: the preset's)")
    for name, value in BASE.items():
        kind = _bool if isinstance(value, bool) else type(value)
        choices = CHOICES.get(name)
        group.add_argument("--" + name.replace("_", "-"), type=kind, default=None, choices=choices,
                           metavar=None if choices else kind.__name__.upper().lstrip("_"))


def add_arguments(parser):
    parser.add_argument("--task", "--env", dest="task", default=TrainConfig.task,
                        help="domain/task (e.g. cartpole/balance_v0) or gym:ID (e.g. gym:CartPole-v1)")
    parser.add_argument("--agent", default=TrainConfig.agent, help=f"one of {', '.join(AGENTS)}")
    parser.add_argument("--preset", default="default",
                        help="; ".join(f"{a}: {', '.join(p)} (default {DEFAULT_PRESET[a]})" for a, p in PRESETS.items()))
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
    add_hyper_parameter_arguments(parser)


def config_from_args(args) -> TrainConfig:
    fields = {name: getattr(args, name) for name in ("task", "agent", "preset", "seed", "episodes", "criterion",
                                                      "until_solved", "checkpoint_every", "env_wrapper",
                                                      "init_from")}
    fields.update({name: getattr(args, name) for name in HYPER_PARAMETERS if getattr(args, name) is not None})
    return TrainConfig(**fields)


def load_config(run: Path) -> TrainConfig:
    path = Path(run) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run} holds no pgmj run (no config.json)")
    try:
        return TrainConfig(**json.loads(path.read_text())["config"])
    except (ValueError, KeyError, TypeError):
        raise ValueError(f"{path} is not a valid pgmj run configuration") from None


def run(args) -> int:
    if args.resume is not None:
        config, out = load_config(Path(args.resume)), Path(args.resume)
    elif args.out is None:
        raise ValueError("give --out DIR for a new run, or --resume DIR")
    else:
        config, out = config_from_args(args), Path(args.out)
    summary = train(config, out, progress=not args.no_progress)
    solved = (f"solved at episode {summary['episodes_to_solve']} ({config.criterion})" if summary["solved"]
              else f"not solved ({config.criterion})")
    print(f"{config.agent}/{config.preset} on {config.task}, seed {config.seed}: {solved}; "
          f"{summary['episodes']} episodes, running_reward {summary['final_running_reward']:.1f}, "
          f"mean100 {summary['final_mean100']:.1f}, {summary['wall_time']:.1f} s -> {out}")
    return 0
