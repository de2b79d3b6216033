"""``pgmj study``: the comparison study, end to end, written up as ``OUT/report.md``.

    pgmj study [--quick] [--seeds N] [--backend local|ray] [--ray-address ADDR] [--workers W] --out reports/NAME

| section     | what it does                                                                      |
|-------------|-----------------------------------------------------------------------------------|
| training    | REINFORCE, A2C, PPO and the linear baseline on the cart-pole and the car, discrete and continuous, and the seed's three agents as written on balance_v0, over N seeds (`PLAN`) |
| validation  | ``pgmj validate cartpole``, ``car`` and ``video``, their tables and plots          |
| videos      | the best policy of each system exported to ``OUT/videos/``                        |
| analogy     | both models linearised through MuJoCo beside the analytic ones; the same impulse  |
| transfer    | cart-pole policies zero-shot on the lane; fine-tuning against training from scratch |

Everything lands under ``OUT``: ``runs/`` (one `pgmj.training.loop` run folder per (task,
agent, seed)), ``sections/`` (each finished section's results as JSON), the
figures and ``report.md``. Started again with the same ``OUT``, the study
resumes: finished runs and sections are not redone. A failing run is reported
in the table and the others go on. The command exits 1 when any validation
check fails a goal (the report is written all the same).
"""

import argparse
import contextlib
import dataclasses
import importlib
import io
import json
import os
import time
from pathlib import Path

from pgmj.study import runner

# Each name says what it runs (pgmj.agents): REINFORCE with a value baseline, A2C, PPO, the linear policy done right.
DISCRETE_AGENTS = ("reinforce", "actor-critic", "ppo", "linear-reinforce")
CONTINUOUS_AGENTS = ("reinforce", "actor-critic", "ppo")  # Gaussian heads; the linear baseline is Bernoulli
PAPER_AGENTS = ("actor-critic:paper", "reinforce:paper", "linear-reinforce:as-written")  # the seed's, as it wrote them
TRANSFER_AGENTS = ("ppo", "linear-reinforce")


@dataclasses.dataclass(frozen=True)
class Budget:
    """How much the study runs. `episodes` is the cap per run (runs stop once solved)."""

    seeds: int
    episodes: dict
    transfer_episodes: int
    evaluation_episodes: int
    validation_args: dict
    video_seconds: float
    plan: tuple | None = None  # (task, criterion, agents) rows; None: `PLAN`
    checkpoint_every: int | None = None  # episodes between checkpoints (each one greedily evaluated); None: 10
    left_out: tuple = ()  # (task, agent, why) for the pairs of `PLAN` that this budget's plan leaves out

    def training_plan(self) -> tuple:
        return PLAN if self.plan is None else self.plan


FULL = Budget(
    seeds=10,
    episodes={"cartpole/balance_v0": 1000, "cartpole/balance": 1000, "cartpole/balance_continuous": 1000,
              "f1tenth/lane": 600, "f1tenth/lane_continuous": 600},
    transfer_episodes=300, evaluation_episodes=20,
    validation_args={"cartpole": [], "car": [], "video": []},
    video_seconds=10.0)

# (task, criterion, agents): the paper's setting first, then both systems at 500 steps, Gym's criterion.
PLAN = (
    ("cartpole/balance_v0", "paper", PAPER_AGENTS + DISCRETE_AGENTS),
    ("cartpole/balance", "gym", DISCRETE_AGENTS),
    ("cartpole/balance_continuous", "gym", CONTINUOUS_AGENTS),
    ("f1tenth/lane", "gym", DISCRETE_AGENTS),
    ("f1tenth/lane_continuous", "gym", CONTINUOUS_AGENTS),
)
TRANSFER_SOURCE, TRANSFER_TARGET = "cartpole/balance", "f1tenth/lane"

# The quick plan and caps, from measurements (lockstep, 3 seeds, this 2-core machine; the runs' episodes
# to solve do not depend on the cap or on the checkpoints, so a cap only cuts an unsolved seed short):
#   balance_v0 (paper): the slowest solved seed took 425 episodes (actor-critic:paper); cap 650 (~1.5x)
#   balance (gym):      the slowest solved seed took 373 (reinforce); cap 560
#   balance_continuous: the slowest solved seed took 412 (actor-critic); cap 620
#   lane (gym):         every seed solved, the slowest at 208 (actor-critic); cap 310
#   lane_continuous:    not measured to the end: after ~150-200 episodes a seed, reinforce had solved 1 of 3
#                       seeds and actor-critic none (the first quick study, stopped); cap 350
# linear-reinforce:as-written solved no seed in 600 episodes (greedy return 8.8: it does not learn, by design
# it is the seed's code as written), so the quick plan leaves it out. A greedy evaluation (20 episodes of up
# to 500 steps) costs more than 10 training episodes once a policy balances, so the quick budget
# checkpoints, and evaluates, every 50 episodes instead of 10.
QUICK_LEFT_OUT = (("cartpole/balance_v0", "linear-reinforce:as-written",
                   "solved none of 3 seeds in 600 episodes when measured (it does not learn: the seed's code as"
                   " written); the full study keeps it"),)
QUICK = Budget(
    seeds=3,
    episodes={"cartpole/balance_v0": 650, "cartpole/balance": 560, "cartpole/balance_continuous": 620,
              "f1tenth/lane": 310, "f1tenth/lane_continuous": 350},
    transfer_episodes=30, evaluation_episodes=5,
    validation_args={"cartpole": ["--starts", "50", "--episodes", "100"],
                     "car": ["--quick", "--fuzz-steps", "5000"],
                     "video": ["--width", "640", "--height", "480", "--presets", "antialiased", "--seconds", "4"]},
    video_seconds=4.0,
    plan=tuple((task, criterion, tuple(a for a in agents if (task, a) not in {(t, x) for t, x, _ in QUICK_LEFT_OUT}))
               for task, criterion, agents in PLAN),
    # Above every cap: one checkpoint, at the end, so only the final policy gets its greedy evaluation
    # (20 episodes: 11 s on the lane, 1.4 s on balance, measured), not one every 50 episodes.
    checkpoint_every=1000,
    left_out=QUICK_LEFT_OUT)


ENGINE = "lockstep"  # the study's seeds of one (task, agent) train together (pgmj.training.lockstep)


def run_folder(out: Path, task: str, agent: str, seed: int, kind: str = "train") -> Path:
    return out / "runs" / kind / task.replace("/", "-") / agent.replace(":", "-") / f"seed{seed}"


def _checkpoints(budget) -> dict:
    return {} if budget.checkpoint_every is None else {"checkpoint_every": budget.checkpoint_every}


def training_jobs(out, budget, seeds):
    from pgmj.training.loop import TrainConfig

    jobs = []
    for task, criterion, agents in budget.training_plan():
        for agent in agents:
            for seed in range(seeds):
                config = TrainConfig(task=task, agent=agent, seed=seed, episodes=budget.episodes[task],
                                     criterion=criterion, until_solved=True, engine=ENGINE, **_checkpoints(budget))
                jobs.append((config, run_folder(out, task, agent, seed)))
    return jobs


def transfer_jobs(out, budget, seeds):
    """Fine-tuning from each cart-pole run, and from scratch, on the lane seen as a cart-pole."""
    from pgmj.study.transfer import WRAPPERS
    from pgmj.training.loop import TrainConfig

    jobs = []
    for agent in TRANSFER_AGENTS:
        for seed in range(seeds):
            source = run_folder(out, TRANSFER_SOURCE, agent, seed)
            if not (source / "policy.pt").is_file():
                continue  # its source run failed; reported there
            for kind, init_from in (("finetune", str(source)), ("scratch", None)):
                config = TrainConfig(task=TRANSFER_TARGET, agent=agent, seed=seed,
                                     episodes=budget.transfer_episodes, criterion="gym", until_solved=False,
                                     env_wrapper=WRAPPERS["limits"], init_from=init_from, engine=ENGINE,
                                     **_checkpoints(budget))
                jobs.append((config, run_folder(out, TRANSFER_TARGET, agent, seed, kind)))
    return jobs


class Sections:
    """Each section's result cached as ``OUT/sections/NAME.json``: done once, reused on resume."""

    def __init__(self, out: Path):
        self.folder = out / "sections"
        self.folder.mkdir(parents=True, exist_ok=True)

    def get(self, name, compute):
        path = self.folder / f"{name}.json"
        if path.is_file():
            return json.loads(path.read_text())
        result = compute()
        from pgmj.training.files import atomic_write_text

        atomic_write_text(path, json.dumps(result, indent=2, default=str) + "\n")
        return result


def run_check(name, argv) -> dict:
    """Runs ``pgmj validate NAME ARGV`` in this process; returns its exit status and printed text."""
    module = importlib.import_module(f"pgmj.checks.{name}")
    parser = argparse.ArgumentParser(prog=f"pgmj validate {name}")
    module.add_arguments(parser)
    buffer = io.StringIO()
    start = time.perf_counter()
    try:
        with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
            status = module.run(parser.parse_args(argv))
        error = None
    except SystemExit as exc:  # a bad argument: argparse has written why into the buffer
        status, error = exc.code if isinstance(exc.code, int) else 2, "bad arguments"
    except Exception as exc:  # noqa: BLE001  (a failed check is reported, not fatal)
        status, error = 1, f"{type(exc).__name__}: {exc}"
    return {"status": int(status or 0), "output": buffer.getvalue(), "error": error,
            "seconds": time.perf_counter() - start, "argv": argv}


def add_arguments(parser):
    parser.add_argument("--quick", action="store_true", help="a small budget: 3 seeds, the quick plan and caps (README: its measured duration)")
    parser.add_argument("--seeds", type=int, help="seeds per (task, agent) (default: 3 quick, 10 full)")
    parser.add_argument("--backend", choices=runner.BACKENDS, default="local")
    parser.add_argument("--ray-address", help="an existing Ray cluster (default: RAY_ADDRESS, else a local Ray)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="parallel runs (local processes, or CPUs of a local Ray instance)")
    parser.add_argument("--videos", help="folder for the exported videos (default: OUT/videos, linked from the report)")
    parser.add_argument("--out", required=True, help="the study's folder, e.g. reports/quick")
    parser.add_argument("--tensorboard", metavar="DIR", help="every run's metrics as TensorBoard scalars under DIR")


def run(args) -> int:
    from pgmj.study import study

    budget = QUICK if args.quick else FULL
    seeds = budget.seeds if args.seeds is None else args.seeds
    if seeds <= 0:
        raise ValueError(f"--seeds must be a positive integer, got {seeds}")
    if args.workers <= 0:
        raise ValueError(f"--workers must be a positive integer, got {args.workers}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {str(out)!r} exists and is not a folder")
    videos = out / "videos" if args.videos is None else Path(args.videos)
    if args.tensorboard is not None:
        from pgmj.training.tensorboard_scalars import check_available

        check_available()
    report = study.run_study(out, budget, seeds, args.backend, args.workers, args.ray_address, videos,
                             quick=args.quick, tensorboard=args.tensorboard)
    print(f"wrote {report}")
    failed = study.failed_checks(json.loads((out / "sections" / "validation.json").read_text()))
    if failed:
        print(f"validation FAILED: {', '.join(failed)} (see the report's validation section)")
    return 1 if failed else 0

