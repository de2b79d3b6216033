"""A run's configuration: `TrainConfig` (the run's settings and the agent's hyper-parameters), the
task-name check, and the criteria, the one home of "solved".

`TrainConfig` is what ``config.json`` holds; ``pgmj train``'s flags (`pgmj.training.train_command`)
and the study's plans build one.
"""

import contextlib
import dataclasses
import hashlib
import json
import math
from pathlib import Path

from pgmj.agents import AGENTS, agent_class, resolve
from pgmj.agents.hyper import flag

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
    task_kwargs: dict = dataclasses.field(default_factory=dict)  # `pgmj.load(..., task_kwargs=)`, e.g. {"speed": 4.0}
    envs: int = 1  # envs a seed, stepped together; each update on all N envs' segments (`pgmj.training.loop`)
    keep_policies: bool = False  # each checkpoint's policy kept as policies/episode-N.pt, for checkpoint selection

    def __post_init__(self):
        if not isinstance(self.agent, str):
            raise ConfigError("agent", f"must be a name, got {self.agent!r}")
        if not isinstance(self.preset, str):
            raise ConfigError("preset", f"must be a name, got {self.preset!r}")
        name, _, preset = self.agent.partition(":")
        if preset:
            if self.preset not in ("default", preset):
                raise ConfigError("agent", f"{self.agent} names preset {preset!r} but preset {self.preset!r} was given")
            self.agent, self.preset = name, preset
        with naming_field("agent"):
            agent = agent_class(self.agent)
        if self.preset == "default":
            self.preset = agent.DEFAULT_PRESET
        if not isinstance(self.hyper_parameters, dict):
            raise ConfigError("hyper_parameters", f"must be a mapping of name to value, got {self.hyper_parameters!r}")
        with naming_field("preset" if self.preset not in agent.PRESETS else "hyper_parameters"):
            self.agent_config = resolve(agent, self.preset, self.hyper_parameters)
        self.hyper_parameters = self.agent_config.used()
        self._check()

    def _check(self):
        with naming_field("task"):
            check_task_name(self.task)
        with naming_field("criterion"):
            criterion = parse_criterion(self.criterion)
        if criterion is not None and criterion[0] == "finished_streak" and not race_task(self.task):
            raise ConfigError("criterion", f"{self.criterion} counts finished races, and {self.task} is not a race; "
                                           "use paper, gym, none or a running_reward/mean100 threshold")
        for name in ("episodes", "checkpoint_every", "envs"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ConfigError(name, f"must be a positive integer, got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed < SEED_LIMIT:
            raise ConfigError("seed", f"must be an integer from 0 to 2**32 - 1 (a RandomState's seeds), "
                                      f"got {self.seed!r}")
        for name in ("until_solved", "keep_policies"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(name, f"must be true or false, got {getattr(self, name)!r}")
        if self.env_wrapper is not None and (not isinstance(self.env_wrapper, str) or ":" not in self.env_wrapper):
            raise ConfigError("env_wrapper", f"must be written 'module:function', got {self.env_wrapper!r}")
        if not isinstance(self.task_kwargs, dict) or not all(
                isinstance(k, str) and k != "random" and (v is None or isinstance(v, (bool, int, float, str)))
                for k, v in self.task_kwargs.items()):
            raise ConfigError("task_kwargs", "must map names (not 'random': the seed sets it) to numbers, strings or"
                                             f" booleans, got {self.task_kwargs!r}")
        if self.task_kwargs and self.task.startswith("gym:"):
            raise ConfigError("task_kwargs", f"are a dm_control task's; {self.task} takes none")
        if self.init_from is not None and (not isinstance(self.init_from, str) or not self.init_from):
            raise ConfigError("init_from", f"must be a run folder or a policy file, got {self.init_from!r}")


class ConfigError(ValueError):
    """A `TrainConfig` field that is out of range or of the wrong type: `field` names it, the message says what
    it must be. ``pgmj train`` names the flag (`as_flag`), a run's config.json the field (`load_config`)."""

    def __init__(self, field: str, requirement: str):
        super().__init__(f"{field}: {requirement}")
        self.field, self.requirement = field, requirement

    def as_flag(self) -> str:
        if self.field == "hyper_parameters":  # the message names the hyper-parameter's own flag
            return self.requirement
        return f"{'--agent' if self.field == 'preset' else flag(self.field)}: {self.requirement}"


@contextlib.contextmanager
def naming_field(field: str):
    """A ValueError raised inside (an unknown task, agent, criterion, a bad hyper-parameter) as a ConfigError
    of `field`."""
    try:
        yield
    except ConfigError:
        raise
    except ValueError as error:
        raise ConfigError(field, str(error)) from None


SEED_LIMIT = 2**32  # the task's RandomState (dm_control) takes seeds below this; torch's range is wider
IDENTITY_FIELDS = ("task", "agent", "preset", "seed", "hyper_parameters", "env_wrapper", "init_from")
# Until issue 23 a run named its engine; every run since is the one loop's, which was the "lockstep" engine's
# (the same noise draws, the same checkpoints), so the hash keeps that value and those runs resume.
FINGERPRINT_ENGINE = "lockstep"


def fingerprint(fields: dict) -> str:
    """What makes a run the run it is (`IDENTITY_FIELDS` of `dataclasses.asdict(config)`), hashed: a
    checkpoint carries it, and resume refuses one of another run. The episodes, criterion and checkpoint
    interval are left out: they say when a run stops, not what it learns, and ``--resume --episodes`` extends a run."""
    identity = {name: fields.get(name) for name in IDENTITY_FIELDS} | {"engine": FINGERPRINT_ENGINE}
    if fields.get("task_kwargs"):  # hashed only when given: runs without (all before it existed) keep their hash
        identity["task_kwargs"] = fields["task_kwargs"]
    if fields.get("envs", 1) != 1:  # likewise: one env a seed, as every run before the field, keeps its hash
        identity["envs"] = fields["envs"]
    return hashlib.sha256(json.dumps(identity, sort_keys=True, default=repr).encode()).hexdigest()[:16]


def identity_differences(stored: dict, current: dict) -> list[str]:
    """'seed 1, not 0': the identity fields in which `stored` differs from `current`."""
    differences = [f"{name} {stored.get(name)!r}, not {current.get(name)!r}" for name in IDENTITY_FIELDS
                   if stored.get(name) != current.get(name)]
    if stored.get("envs", 1) != current.get("envs", 1):
        differences.append(f"envs {stored.get('envs', 1)!r}, not {current.get('envs', 1)!r}")
    if (stored.get("task_kwargs") or {}) != (current.get("task_kwargs") or {}):
        differences.append(f"task_kwargs {stored.get('task_kwargs') or {}!r}, not {current.get('task_kwargs') or {}!r}")
    return differences


def without_engine(fields: dict, path) -> dict:
    """A stored run's config fields without the "engine" that runs made before issue 23 name: "lockstep" (the
    one loop since: the same noise draws and checkpoints) is dropped; "sequential" is refused in one sentence,
    since its actions were drawn by another loop and its checkpoint cannot continue in this one."""
    if "engine" not in fields:
        return fields
    engine = fields["engine"]
    if engine == FINGERPRINT_ENGINE:
        return {k: v for k, v in fields.items() if k != "engine"}
    if engine == RETIRED_ENGINE:
        raise ValueError(f"{path} was trained by the sequential engine, which issue 23 removed (one training loop "
                         "remains, whose action noise differs); train the run again in a new folder")
    raise ValueError(f"{path}: field 'engine' is {engine!r}; runs have had no engine since issue 23 (one loop), "
                     "and those before it were 'lockstep' or 'sequential'")


RETIRED_ENGINE = "sequential"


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
RACE_STREAK = 12  # the "laps" criterion: this many races in a row finished (each train track twice, on average)
CRITERIA = {  # name -> (statistic, comparison, threshold)
    "paper": ("running_reward", ">", 195.0),
    "gym": ("mean100", ">=", 475.0),
    "laps": ("finished_streak", ">=", float(RACE_STREAK)),  # the race's: every lap of the last 12 episodes driven
}
STATISTICS = ("running_reward", "mean100", "finished_streak")
CRITERIA_HELP = ("paper, gym, laps (a race: the last 12 episodes each finished every lap), none, or a threshold "
                 "such as running_reward>195, mean100>=475 or finished_streak>=20")


def race_task(task: str) -> bool:
    """`task` is a race (``domain/race``, or the Gymnasium id of one): its episodes have laps."""
    if task.startswith("gym:"):
        from pgmj.tasks.gym_ids import GYM_IDS

        entry = GYM_IDS.get(task[4:])
        return entry is not None and entry[1] == "race"
    return task.partition("/")[2] == "race"


def parse_criterion(text: str):
    """A name of `CRITERIA`, 'none', or a threshold form 'running_reward>195' / 'mean100>=475' /
    'finished_streak>=20'."""
    if not isinstance(text, str):
        raise ValueError(f"a criterion is a string, got {text!r}; use {CRITERIA_HELP}")
    if text == "none":
        return None
    if text in CRITERIA:
        return CRITERIA[text]
    for statistic in STATISTICS:
        for comparison in (">=", ">"):
            prefix = statistic + comparison
            if isinstance(text, str) and text.startswith(prefix):
                try:
                    threshold = float(text[len(prefix):])
                except ValueError:
                    break
                if math.isfinite(threshold):
                    return statistic, comparison, threshold
    raise ValueError(f"unknown criterion {text!r}; use {CRITERIA_HELP}")


def criterion_met(criterion, running_reward: float, mean100: float, episodes: int, finished_streak: int = 0) -> bool:
    """`finished_streak`: the episodes in a row, up to this one, that finished the race (`finished_streak`)."""
    if criterion is None:
        return False
    statistic, comparison, threshold = criterion
    if statistic == "mean100" and episodes < 100:
        return False  # Gym's criterion is over 100 consecutive episodes
    value = {"running_reward": running_reward, "mean100": mean100, "finished_streak": finished_streak}[statistic]
    return value > threshold if comparison == ">" else value >= threshold


def finished_streak(rows, columns) -> int:
    """How many of the last metrics `rows` in a row have ``finished`` 1 (0 without that column)."""
    if "finished" not in columns:
        return 0
    column, streak = list(columns).index("finished"), 0
    for row in reversed(rows):
        if row[column] != 1:
            break
        streak += 1
    return streak


def run_name(config: TrainConfig) -> str:
    """The run's name under a --tensorboard folder: TASK/AGENT-PRESET/seedN."""
    return f"{config.task.replace('/', '-').replace(':', '-')}/{config.agent}-{config.preset}/seed{config.seed}"


def read_config_json(path: Path) -> dict:
    """The "config" entry of a run's config.json; a ValueError naming the file (and the field) for one that
    is cut, not JSON, or has an unknown field."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{path} is a folder where a run's config.json belongs; move it away")
    try:
        stored = json.loads(path.read_text())
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not text: it is not a pgmj run's config.json") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is not valid JSON (line {error.lineno}, column {error.colno}: {error.msg}); "
                         "restore it or start the run again in a new folder") from None
    if not isinstance(stored, dict) or not isinstance(stored.get("config"), dict):
        raise ValueError(f"{path} has no \"config\" mapping: it is not a pgmj run's config.json")
    fields = stored["config"]
    fields = without_engine(fields, path)
    known = {field.name for field in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(fields) - known)
    if unknown:
        raise ValueError(f"{path}: unknown field {unknown[0]!r} in \"config\" (the fields: {', '.join(sorted(known))})")
    return {**ADDED_FIELDS, **fields}


# TrainConfig fields added after runs were made, with the value every run from before them had: a config.json that
# lacks one reads as that run (`pgmj.training.run_files.judge_folder` then finds it the same run, as it is)
ADDED_FIELDS = {"envs": 1, "keep_policies": False}


def config_from_json(path: Path) -> TrainConfig:
    """The TrainConfig a run's config.json holds; one sentence naming the file and the field otherwise."""
    fields = read_config_json(path)
    try:
        return TrainConfig(**fields)
    except ConfigError as error:
        raise ValueError(f"{path}: field {error.field!r}: {error.requirement}") from None


def load_config(run: Path) -> TrainConfig:
    path = Path(run) / "config.json"
    if not path.exists():
        raise FileNotFoundError(f"{run} holds no pgmj run (no config.json)")
    return config_from_json(path)
