"""The study's plan: which agents train on which tasks with which budgets (`PLAN`, `Budget`, `FULL`,
`QUICK`), and the training and transfer jobs they make, each in its run folder under ``OUT/runs/``."""

import dataclasses
from pathlib import Path

from pgmj.training.equivalence import SequentialDesign

# Each name says what it runs (pgmj.agents): REINFORCE with a value baseline, A2C, PPO, the linear policy done right.
DISCRETE_AGENTS = ("reinforce", "actor-critic", "ppo", "linear-reinforce")
CONTINUOUS_AGENTS = ("reinforce", "actor-critic", "ppo")  # Gaussian heads; the linear baseline is Bernoulli
PAPER_AGENTS = ("actor-critic:paper", "reinforce:paper", "linear-reinforce:as-written")  # the seed's, as it wrote them
TRANSFER_AGENTS = ("ppo", "linear-reinforce")


@dataclasses.dataclass(frozen=True)
class CrossBudget:
    """The cross matrix's share (`pgmj.study.cross`, which declares its worlds, agents and criteria): seeds per
    (world, agent), the episode cap per setting (``"lane@2"``; a setting without one is left out), and the greedy
    episodes per (policy, world)."""

    seeds: int
    episodes: dict
    evaluation_episodes: int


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
    comparison_seeds: int | None = None  # seeds of each agent on `COMPARISON_TASKS`; None: as every task
    # the comparison's looks (seeds an arm), the first being `comparison_seeds`; None: one look at those seeds
    comparison_looks: tuple | None = None
    cross: CrossBudget | None = None  # the cross matrix (`pgmj.study.cross`); None: none
    # the study's race policies (`pgmj.study.race_policies`, `pgmj.study.race_cross`): `race_seeds` seeds of
    # `RACE_AGENT` on the race's train tracks in each of `race_worlds` (`RACE_WORLDS`), each `race_episodes` episodes
    # (no early stop), its policy kept every `race_checkpoint_every` and chosen among them on the train tracks
    # (`pgmj.study.race_cross.select`); judged on the first `race_tracks` of `pgmj.tasks.race.HELD_OUT_TRACKS` (None:
    # all) from the first `race_starts` of its `EVALUATION_STARTS` (None: all 5) on MuJoCo, the baseline beside them,
    # and the controls (the linear rule, the centreline pure pursuit) where `race_controls`; in the race's cross
    # matrix from the first `race_cross_starts` starts on every world. `race_finetune_seeds` cart-pole PPO policies
    # fine-tuned on the race, and as many from scratch, `race_finetune_episodes` each. The defaults are a tiny
    # training (its first update, ~10 s)
    race_seeds: int = 1
    race_episodes: int = 20
    race_checkpoint_every: int = 10
    race_worlds: tuple = ("mujoco",)
    race_tracks: int | None = None
    race_starts: int | None = None
    race_cross_starts: int = 1
    race_controls: bool = False
    race_finetune_seeds: int = 0
    race_finetune_episodes: int = 20
    race_finetune_every: int = 10  # episodes between the fine-tuning runs' kept policies (chosen on the train tracks)

    def training_plan(self) -> tuple:
        return PLAN if self.plan is None else self.plan

    def seeds_for(self, task: str, seeds: int) -> int:
        """The seeds each agent trains on `task`: `comparison_seeds` on MuJoCo's and Gym's paper cart-poles (the
        comparison that needs them to decide), `seeds` elsewhere."""
        return self.comparison_seeds if self.comparison_seeds and task in COMPARISON_TASKS else seeds

    def comparison_design(self, seeds: int) -> SequentialDesign | None:
        """The MuJoCo–Gym comparison's design (`COMPARISON_DESIGN`) at this budget: its declared looks where they
        start at this budget's comparison seeds, else one look at them (a fixed design: `--comparison-seeds N`,
        `--seeds N`); None where the plan has no comparison."""
        planned = {task for task, _, _ in self.training_plan()}
        if not all(task in planned for task in COMPARISON_TASKS):
            return None
        first = self.seeds_for(COMPARISON_TASKS[0], seeds)
        looks = self.comparison_looks if self.comparison_looks and self.comparison_looks[0] == first else (first,)
        return dataclasses.replace(COMPARISON_DESIGN, looks=tuple(looks))

    def comparison_agents(self) -> tuple:
        """The agents that train on both of `COMPARISON_TASKS`, in the plan's order."""
        rows = {task: agents for task, _, agents in self.training_plan()}
        return tuple(a for a in rows.get(COMPARISON_TASKS[0], ()) if a in rows.get(COMPARISON_TASKS[1], ()))


# The MuJoCo–Gym comparison (issue 32), declared before any run: looks at 50, 100, 200 and 400 seeds an arm; at
# each, TOST at ±10% of Gym's median at the first look and a two-sided Gehan test, each family spending α = 0.05
# over the looks by Lan–DeMets' O'Brien–Fleming-type function, Holm across the agents
# (`pgmj.training.equivalence.decide_sequentially`); an agent gets more seeds only while its verdict is open
# (`pgmj.study.comparison`). At 50 seeds all 7 verdicts were inconclusive (issue 32), and the power simulation asked
# for 40 (actor-critic), 80 (ppo) and more than 200 seeds an arm for the others.
COMPARISON_DESIGN = SequentialDesign(looks=(50, 100, 200, 400), margin_fraction=0.10, alpha=0.05,
                                     spending="obrien-fleming")


FULL = Budget(
    seeds=10,
    episodes={"cartpole/balance_v0": 1000, "gym:CartPole-v0": 1000, "cartpole/balance": 1000,
              "cartpole/balance_continuous": 1000,
              "f1tenth/lane": 600, "f1tenth/lane_continuous": 600},
    transfer_episodes=200, evaluation_episodes=20,
    validation_args={"cartpole": [], "car": [], "video": []},
    video_seconds=10.0,
    # one checkpoint, at the end: each checkpoint's greedy evaluation (20 episodes) costs more than the 10
    # training episodes between checkpoints once a policy balances, and the report reads the final one only
    checkpoint_every=1000,
    # 5 race PPO seeds in each world (issue 31), 600 episodes each with its policy kept every 100 and chosen on the
    # train tracks, judged on all 12 held-out tracks × 5 starts beside the baseline and both controls, and in the
    # race's cross matrix from 2 starts on every world. Measured before (until the laps criterion, at 31b85da, 2
    # loaded cores, 2 workers): the MuJoCo seeds met it at episodes 259-1,232 (82-647 thousand steps, 87-557 s);
    # 600 episodes is about their median (526). 5 cart-pole PPO seeds fine-tuned on the race through the
    # identity view, and 5 from scratch, 300 episodes each, a policy kept every 50 (40 episodes took 11 s,
    # measured; the 10 runs of a first try at c2efdb8, final policies only, 2.9 min with their evaluation: the
    # fine-tuned seeds met the laps criterion early, at episode 14, and then lost it, so the kept policies matter)
    race_seeds=5, race_episodes=600, race_checkpoint_every=100, race_worlds=("mujoco", "ks", "stl"),
    race_cross_starts=2, race_controls=True, race_finetune_seeds=5, race_finetune_episodes=300, race_finetune_every=50,
    # MuJoCo against Gym needs 40–45 seeds an arm to resolve ±10% (issue 22: the published 10 had a power of
    # 0.26, and the design's own simulation asked for 20–150 by agent); 50, declared before the run
    comparison_seeds=50,
    comparison_looks=COMPARISON_DESIGN.looks,
    # The cross matrix, from measurements (lockstep, 2 seeds a group, this 2-core machine under load; CPU s a run at
    # 120 episodes): PPO 21-23 s (MuJoCo@4 23, ST@4 22, KS@4 21), REINFORCE 8-11 s; the greedy policy then kept the
    # lane in 9 of 12 such PPO runs and 4 of 4 REINFORCE, few of them met the gym criterion (which needs 100
    # episodes). 60 runs of each at 120: ~31 CPU-min of training, ~10 of greedy evaluation (2 other worlds x 20
    # episodes a policy), ~20 min on 2 cores.
    cross=CrossBudget(seeds=10, episodes={"lane@2": 120, "lane@4": 120}, evaluation_episodes=20))

# (task, criterion, agents): the paper's setting first, on MuJoCo's cart-pole and on Gym's own (its Euler
# equations, `gymnasium.make("CartPole-v0")`), then both systems at 500 steps, Gym's criterion.
GYM_CARTPOLE = "gym:CartPole-v0"
COMPARISON_TASKS = ("cartpole/balance_v0", GYM_CARTPOLE)  # MuJoCo's RK4 against Gym's Euler, the paper's criterion
PLAN = (
    ("cartpole/balance_v0", "paper", PAPER_AGENTS + DISCRETE_AGENTS),
    (GYM_CARTPOLE, "paper", PAPER_AGENTS + DISCRETE_AGENTS),
    ("cartpole/balance", "gym", DISCRETE_AGENTS),
    ("cartpole/balance_continuous", "gym", CONTINUOUS_AGENTS),
    ("f1tenth/lane", "gym", DISCRETE_AGENTS),
    ("f1tenth/lane_continuous", "gym", CONTINUOUS_AGENTS),
)
TRANSFER_SOURCE, TRANSFER_TARGET = "cartpole/balance", "f1tenth/lane"
# Fine-tuning against scratch where a head start can matter (issue 22): the lane at 4 m/s, where its tightest bend
# needs about 0.69·μ·g and sign(e_ψ + 0.05·ė_ψ) keeps it in 0 of 20 episodes, through the identity view, the view
# that kept it zero-shot there (reports/full at 49c7da7: PPO 4/10 seeds identity, 0/10 limits). At 2 m/s scratch
# solved it in a median 147 episodes and fine-tuning's head start was gone by the last 10 (the same report).
# Declared before the run.
TRANSFER_SPEED, TRANSFER_VIEW = 4.0, "identity"

# The quick plan and caps, from measurements (lockstep, 3 seeds, this 2-core machine; the runs' episodes
# to solve do not depend on the cap or on the checkpoints, so a cap only cuts an unsolved seed short):
#   balance_v0 (paper): the slowest solved seed took 425 episodes (actor-critic:paper); cap 650 (~1.5x)
#   balance (gym):      the slowest solved seed took 373 (reinforce); cap 560
#   balance_continuous: the slowest solved seed took 412 (actor-critic); cap 620
#   lane (gym):         every seed solved, the slowest at 208 (actor-critic); cap 310
#   lane_continuous:    every seed solved, the slowest at 251 (actor-critic; the second quick study); cap 350
# linear-reinforce:as-written solved no seed in 600 episodes (greedy return 8.8: it does not learn, by design
# it is the seed's code as written), so the quick plan leaves it out. A greedy evaluation (20 episodes of up
# to 500 steps) costs more than 10 training episodes once a policy balances, so both budgets checkpoint,
# and evaluate, once per run, at its end.
QUICK_LEFT_OUT = (("cartpole/balance_v0", "linear-reinforce:as-written",
                   "solved none of 3 seeds in 600 episodes when measured (it does not learn: the seed's code as"
                   " written); the full study keeps it"),) + tuple(
    (GYM_CARTPOLE, agent, "Gym's own cart-pole, beside MuJoCo's, is the full study's comparison")
    for agent in PAPER_AGENTS + DISCRETE_AGENTS)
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
               for task, criterion, agents in PLAN if task != GYM_CARTPOLE),
    # Above every cap: one checkpoint, at the end, so only the final policy gets its greedy evaluation
    # (20 episodes: 11 s on the lane, 1.4 s on balance, measured), not one every 50 episodes.
    checkpoint_every=1000,
    left_out=QUICK_LEFT_OUT,
    # the cross matrix's pipeline at 2 m/s: 2 seeds, 60 episodes (80 took 1.1 min of a 10.0-min quick study at
    # 05b94ce, idle; fewer episodes leave the ≤ 10 min goal a margin, and no quick run meets the gym criterion's 100
    # episodes anyway: the quick matrix shows the pipeline, not a verdict)
    cross=CrossBudget(seeds=2, episodes={"lane@2": 60}, evaluation_episodes=5),
    # the race's pipeline: 2 seeds of a tiny training (20 episodes, its first update), judged on the 4 test tracks
    # × 5 starts beside the baseline (~2 s an episode of two laps, loaded); no controls. Measured at 31b85da, loaded:
    # training 17 s, evaluation 22 s on 2 workers
    race_seeds=2, race_episodes=20, race_tracks=4, race_worlds=("mujoco", "ks", "stl"), race_finetune_seeds=2)




def run_folder(out: Path, task: str, agent: str, seed: int, kind: str = "train") -> Path:
    return out / "runs" / kind / task.replace("/", "-").replace(":", "-") / agent.replace(":", "-") / f"seed{seed}"


def _checkpoints(budget) -> dict:
    return {} if budget.checkpoint_every is None else {"checkpoint_every": budget.checkpoint_every}


def comparison_jobs(out, budget, agents, first: int, last: int):
    """The runs of seeds first … last − 1 of `agents` on both of `COMPARISON_TASKS` (a look's new seeds)."""
    from pgmj.training.config import TrainConfig

    return [(TrainConfig(task=task, agent=agent, seed=seed, episodes=budget.episodes[task], criterion=criterion,
                         until_solved=True, **_checkpoints(budget)), run_folder(out, task, agent, seed))
            for task, criterion, planned in budget.training_plan() if task in COMPARISON_TASKS
            for agent in planned if agent in agents for seed in range(first, last)]


# The study's race policies (`pgmj.study.race_policies`, `pgmj.study.race_cross`): pgmj's PPO at its race preset,
# trained as `pgmj train` trains a race (`pgmj.training.train_command.race_defaults`: a train track drawn at each
# reset, the laps criterion recorded) in each world of `RACE_WORLDS`: its task and task_kwargs.
RACE_TASK, RACE_AGENT = "f1tenth/race", "ppo:race"
RACE_WORLDS = {"mujoco": ("f1tenth/race", {}), "ks": ("bicycle/race", {"model": "ks"}),
               "stl": ("bicycle/race", {"model": "stl"})}
RACE_WORLD_LABELS = {"mujoco": "MuJoCo", "ks": "KS", "stl": "ST"}  # ST: the saturating single track, as the lane's


def race_folder(out, world: str, seed: int) -> Path:
    return run_folder(out, f"race-{world}", RACE_AGENT, seed, kind="race")


def race_runs(out, budget) -> list:
    """[(world, TrainConfig, folder)] of the race policies' runs: `budget.race_seeds` seeds of `RACE_AGENT` on the
    train tracks of each of `budget.race_worlds`, `budget.race_episodes` episodes each, every
    `race_checkpoint_every`-th policy kept."""
    from pgmj.training.config import TrainConfig
    from pgmj.training.train_command import race_defaults

    runs = []
    for world in budget.race_worlds:
        task, kwargs = RACE_WORLDS[world]
        for seed in range(budget.race_seeds):
            fields = race_defaults({"task": task, "agent": RACE_AGENT, "seed": seed, "episodes": budget.race_episodes,
                                    "until_solved": False, "keep_policies": True,
                                    "checkpoint_every": budget.race_checkpoint_every, "task_kwargs": dict(kwargs)})
            runs.append((world, TrainConfig(**fields), race_folder(out, world, seed)))
    return runs


def race_jobs(out, budget):
    """`race_runs` as training jobs [(TrainConfig, folder)] (the training section's pool, resumable, in
    seeds.csv)."""
    return [(config, folder) for _, config, folder in race_runs(out, budget)]


def race_finetune_jobs(out, budget, require_source=True):
    """`budget.race_finetune_seeds` cart-pole policies (`TRANSFER_SOURCE`'s ppo) trained on the race's train tracks
    through `pgmj.drivers.centreline.race_as_cartpole` (the identity view, the centreline pure pursuit's
    throttle), and as many seeds from scratch through the same view, `race_finetune_episodes` each; with
    `require_source`, only for the seeds whose cart-pole run finished."""
    from pgmj.training.config import TrainConfig

    jobs = []
    for seed in range(budget.race_finetune_seeds):
        for kind, init_from in starts(out, RACE_FINETUNE_AGENT, seed, require_source):
            config = TrainConfig(task=RACE_TASK, agent=RACE_FINETUNE_AGENT, seed=seed,
                                 episodes=budget.race_finetune_episodes, criterion="laps", until_solved=False,
                                 env_wrapper=RACE_FINETUNE_VIEW, init_from=init_from, task_kwargs={"track": "train"},
                                 keep_policies=True, checkpoint_every=budget.race_finetune_every)
            jobs.append((config, run_folder(out, RACE_TASK, RACE_FINETUNE_AGENT, seed, f"race-{kind}")))
    return jobs


def starts(out, agent: str, seed: int, require_source: bool) -> list:
    """[(kind, init_from)] of a transfer's seed: fine-tuned from `agent`'s `TRANSFER_SOURCE` run of that seed, and
    from scratch; none where `require_source` and the source run did not finish (its failure is reported there)."""
    source = run_folder(out, TRANSFER_SOURCE, agent, seed)
    if require_source and not (source / "policy.pt").is_file():
        return []
    return [("finetune", str(source)), ("scratch", None)]


RACE_FINETUNE_AGENT = "ppo"  # the cart-pole source's agent (default preset), as the lane's transfer
RACE_FINETUNE_VIEW = "pgmj.drivers.centreline:race_as_cartpole"


def training_jobs(out, budget, seeds):
    """Every training run of the study's plan: `budget`'s plan over its seeds, then the race policies (`race_jobs`)."""
    from pgmj.training.config import TrainConfig

    jobs = []
    for task, criterion, agents in budget.training_plan():
        for agent in agents:
            for seed in range(budget.seeds_for(task, seeds)):
                config = TrainConfig(task=task, agent=agent, seed=seed, episodes=budget.episodes[task],
                                     criterion=criterion, until_solved=True, **_checkpoints(budget))
                jobs.append((config, run_folder(out, task, agent, seed)))
    return jobs + race_jobs(out, budget)


def transfer_jobs(out, budget, seeds, require_source=True):
    """Fine-tuning from each cart-pole run, and from scratch, on the lane at `TRANSFER_SPEED` seen as a cart-pole
    through `TRANSFER_VIEW`; with `require_source`, only for the seeds whose cart-pole run finished."""
    from pgmj.study.transfer import WRAPPERS
    from pgmj.training.config import TrainConfig

    jobs = []
    for agent in TRANSFER_AGENTS:
        for seed in range(seeds):
            for kind, init_from in starts(out, agent, seed, require_source):
                config = TrainConfig(task=TRANSFER_TARGET, agent=agent, seed=seed,
                                     episodes=budget.transfer_episodes, criterion="gym", until_solved=False,
                                     env_wrapper=WRAPPERS[TRANSFER_VIEW], init_from=init_from,
                                     task_kwargs={"speed": TRANSFER_SPEED}, **_checkpoints(budget))
                jobs.append((config, run_folder(out, TRANSFER_TARGET, agent, seed, kind)))
    return jobs
