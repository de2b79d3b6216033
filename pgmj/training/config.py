"""A run's configuration: `TrainConfig` (the run's settings and the agent's hyper-parameters), the
task-name check, and the criteria, the one home of "solved".

`TrainConfig` is what ``config.json`` holds; ``pgmj train``'s flags (`pgmj.training.train_command`)
and the study's plans build one.
"""

import dataclasses
import json
import math
from pathlib import Path

from pgmj.agents import AGENTS, agent_class, resolve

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


def run_name(config: TrainConfig) -> str:
    """The run's name under a --tensorboard folder: TASK/AGENT-PRESET/seedN."""
    return f"{config.task.replace('/', '-').replace(':', '-')}/{config.agent}-{config.preset}/seed{config.seed}"


def load_config(run: Path) -> TrainConfig:
    path = Path(run) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"{run} holds no pgmj run (no config.json)")
    try:
        return TrainConfig(**json.loads(path.read_text())["config"])
    except (ValueError, KeyError, TypeError):
        raise ValueError(f"{path} is not a valid pgmj run configuration") from None
