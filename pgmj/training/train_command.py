"""``pgmj train``: the command line of one training run (`pgmj.training.loop.train`).

    pgmj train --task cartpole/balance_v0 --agent ppo --seed 0 --episodes 1000 --out runs/ppo0
    pgmj train --agent actor-critic:paper --help     # that agent's own flags
    pgmj train --resume runs/ppo0
    pgmj train --task f1tenth/race --agent ppo:race --out runs/race   # its train tracks, until it laps (--criterion laps)
"""

import argparse
import dataclasses
from pathlib import Path

from pgmj.agents import AGENTS, agent_class
from pgmj.tasks import task_kwargs_argument
from pgmj.agents.hyper import field_help, flag
from pgmj.training.config import CRITERIA_HELP, HYPER_PARAMETERS, ConfigError, TrainConfig, load_config, race_task
from pgmj.training.loop import train

SIGTERM_INTERRUPTS = True  # pgmj.cli: SIGTERM ends a run as Ctrl-C does, its temp files removed, its checkpoint kept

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
    # The run's flags default to None, so that `--resume` can tell a flag given from one left out (`RUN_FLAGS`).
    parser.add_argument("--task", "--env", dest="task", default=None,
                        help="domain/task (e.g. cartpole/balance_v0) or gym:ID (e.g. gym:CartPole-v1); "
                             f"default {TrainConfig.task}")
    parser.add_argument("--agent", default=None,
                        help=f"NAME or NAME:PRESET (the first preset is the default): {_agent_help_text()}; "
                             f"default {TrainConfig.agent}")
    parser.add_argument("--seed", type=int, default=None, help=f"default {TrainConfig.seed}")
    parser.add_argument("--episodes", type=int, default=None,
                        help=f"default {TrainConfig.episodes}; with --resume, the run's new budget")
    parser.add_argument("--criterion", default=None, help=f"{CRITERIA_HELP}; default paper (laps on a race)")
    parser.add_argument("--until-solved", action="store_true", default=None, help="stop at the criterion")
    parser.add_argument("--checkpoint-every", type=int, default=None, metavar="K",
                        help=f"default {TrainConfig.checkpoint_every}")
    parser.add_argument("--keep-policies", action="store_true", default=None,
                        help="keep each checkpoint's policy as OUT/policies/episode-N.pt (for checkpoint selection)")
    parser.add_argument("--env-wrapper", default=None, metavar="MODULE:FUNCTION")
    parser.add_argument("--task-kwargs", type=task_kwargs_argument, default=None, metavar="JSON",
                        help='the task\'s keyword arguments as a JSON object, e.g. \'{"speed": 4.0}\'')
    parser.add_argument("--envs", type=int, default=None, metavar="N",
                        help=f"envs a seed, stepped together, each update on all N; default {TrainConfig.envs}")
    parser.add_argument("--init-from", default=None, metavar="RUN_OR_POLICY")
    parser.add_argument("--out", default=None, help="the run folder (e.g. runs/NAME)")
    parser.add_argument("--resume", default=None, metavar="DIR", help="continue the run in DIR")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--tensorboard", metavar="DIR",
                        help="also write each episode's metrics as TensorBoard scalars under DIR (pgmj[tensorboard])")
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


RUN_FLAGS = ("task", "agent", "seed", "episodes", "criterion", "until_solved", "checkpoint_every", "env_wrapper",
             "init_from", "task_kwargs", "envs", "keep_policies")


def race_defaults(fields: dict) -> dict:
    """A race's own defaults: the "laps" criterion (the cart-pole's 195 cannot be met), and its train tracks (the
    task's ``track="train"``: one of `pgmj.tasks.race.TRAIN_TRACKS` drawn at each reset from the RandomState the
    loop seeds with the episode's seed) unless a track is named."""
    task = fields.get("task", TrainConfig.task)
    if not race_task(task):
        return fields
    fields = {"criterion": "laps", **fields}
    task_kwargs = fields.get("task_kwargs") or {}
    if not task.startswith("gym:") and "track" not in task_kwargs and fields.get("env_wrapper") is None:
        fields["task_kwargs"] = {**task_kwargs, "track": "train"}
    return fields


def config_from_args(args) -> TrainConfig:
    fields = {name: getattr(args, name) for name in RUN_FLAGS if getattr(args, name, None) is not None}
    fields = race_defaults(fields)
    try:
        return TrainConfig(**fields, hyper_parameters=hyper_parameters_from_args(args))
    except ConfigError as error:
        raise ValueError(error.as_flag()) from None


def resumed_config(args) -> TrainConfig:
    """`--resume RUN`'s config: the run's own. A flag that agrees with it is harmless; `--episodes` changes the
    run's budget (recorded in its config.json, at least the episodes it has trained); any other is refused."""
    run = Path(args.resume)
    config = load_config(run)
    given = [flag(name) for name in hyper_parameters_from_args(args)]
    if given:
        raise ValueError(f"--resume continues a run as it was configured; drop {', '.join(given)}")
    if args.out is not None and Path(args.out).resolve() != run.resolve():
        raise ValueError(f"--resume {run} writes that run's folder; drop --out {args.out}")
    stored = dataclasses.asdict(config)
    for name in RUN_FLAGS:
        value = getattr(args, name, None)
        if value is None or name == "episodes":
            continue
        if name == "agent":
            agent, _, preset = value.partition(":")
            agrees, its = agent == config.agent and preset in ("", config.preset), f"{config.agent}:{config.preset}"
        else:
            agrees, its = value == stored[name], stored[name]
        if not agrees:
            raise ValueError(f"{run} is a run with {flag(name)} {its}; --resume continues it as it was configured, "
                             f"so drop {flag(name)} {value} (or train a new run with --out)")
    if args.episodes is not None and args.episodes != config.episodes:
        try:
            config = dataclasses.replace(config, episodes=args.episodes, agent=config.agent, preset=config.preset)
        except ConfigError as error:
            raise ValueError(error.as_flag()) from None
    return config


def run(args) -> int:
    if getattr(args, "show_help", False):
        print(agent_help(getattr(args, "_prog", "pgmj train"), args.agent or TrainConfig.agent), end="")
        return 0
    if args.resume is not None:
        config, out = resumed_config(args), Path(args.resume)
    elif args.out is None:
        raise ValueError("give --out DIR for a new run, or --resume DIR")
    else:
        config, out = config_from_args(args), Path(args.out)
    summary = train(config, out, progress=not args.no_progress, tensorboard=args.tensorboard,
                    extend=args.resume is not None)
    solved = (f"solved at episode {summary['episodes_to_solve']} ({config.criterion})" if summary["solved"]
              else f"not solved ({config.criterion})")
    print(f"{config.agent}:{config.preset} on {config.task}, seed {config.seed}: {solved}; "
          f"{summary['episodes']} episodes, running_reward {summary['final_running_reward']:.1f}, "
          f"mean100 {summary['final_mean100']:.1f}, {summary['wall_time']:.1f} s -> {out}")
    return 0
