"""The cross matrix: agents trained on the equations and on MuJoCo, each policy evaluated greedily on every world.

The mission's question, *does replacing the equations change what the agent learns?*, asked directly: train
on one world, act greedily on the others. Declared here before any run:

| what              | value                                                                                   |
|-------------------|-----------------------------------------------------------------------------------------|
| worlds            | `MODELS`: the MuJoCo car (``f1tenth/lane``, slip tyre), the kinematic bicycle and the single track at the limit (``bicycle/lane``, ``model`` ks / stl, `pgmj.tasks.bicycle`; labelled ST: `pgmj.reference.single_track`'s saturating tyre, load transfer and the car's drive servo, not f1tenth_gym's linear ST) |
| settings          | `SETTINGS`: the lane at 2 and 4 m/s (its ``speed``); every world of a setting is trained on and evaluated on, 3 × 3 cells |
| agents            | `AGENTS`: PPO and REINFORCE with a value baseline (`pgmj.agents`, default presets); REINFORCE over actor-critic by measurement (120 episodes, 2 seeds each on KS at 2 and 4 m/s: REINFORCE kept the lane greedily in 4 of 4 at 8–11 CPU s a run, actor-critic 3 of 4 at 7) |
| seeds, caps       | the budget's `pgmj.study.plan.CrossBudget` (FULL: 10 seeds)                             |
| training          | the gym criterion (mean of 100 returns ≥ 475) stops a run; the cap stops it otherwise   |
| evaluation        | greedy, `CrossBudget.evaluation_episodes` episodes from the run's own evaluation starts (`pgmj.training.evaluation`: the same starts on every world) |
| a seed keeps it   | its mean greedy return ≥ `KEEP` (475 of 500, `pgmj.study.transfer.KEEP_LANE`)            |
| per cell          | the seeds kept, k of n, with a Wilson 95% CI (`pgmj.training.stats.wilson_ci`), and the median greedy return |

The race (``f1tenth/race`` against ``bicycle/race``) is left out of the matrix, measured infeasible in a cell's
budget (about 10 CPU s, 15–30 thousand steps, a seed in the lane's cells): 60 episodes of PPO (3.9 thousand steps,
5–6 CPU s) took its progress from 2–3 m an episode to 8–11 m (greedy 7.8 m on KS, 10.3 m on MuJoCo), where a lap
of the default track is 78.1 m and an episode two laps; every episode ended off the track within about 1.3 s.

A world is its task with its ``task_kwargs`` (`World.task_kwargs`: the model and the speed), which the run's
`TrainConfig` carries.
"""

import dataclasses
from pathlib import Path

import numpy as np

from pgmj.study.plan import run_folder
from pgmj.study.transfer import KEEP_LANE
from pgmj.training import pool, stats

MODELS = ("mujoco", "ks", "stl")  # the MuJoCo car, the kinematic bicycle, the single track with saturating tyres
MODEL_TASK = {"mujoco": "f1tenth", "ks": "bicycle", "stl": "bicycle"}  # the domain each is a task of
LANE_DEFAULT_SPEED = 2.0  # m/s: `pgmj.tasks.f1tenth.Lane`'s default, where the MuJoCo lane needs no kwargs
SETTINGS = (("lane", 2.0), ("lane", 4.0))  # (road, speed m/s): each one a 3 × 3 block of the matrix
AGENTS = ("ppo", "reinforce")
TITLE = "Does replacing the equations change what the agent learns? (the cross matrix)"
CRITERION = "gym"
KEEP = KEEP_LANE


@dataclasses.dataclass(frozen=True)
class World:
    """One training world: a model of the car on a road at a speed."""

    road: str
    model: str
    speed: float

    @property
    def name(self) -> str:
        """An identifier: ``lane_ks_4`` (its run folders')."""
        return f"{self.road}_{self.model}_{self.speed:g}".replace(".", "p")

    @property
    def label(self) -> str:
        return {"mujoco": "MuJoCo", "ks": "KS", "stl": "ST"}[self.model]  # ST: the saturating single track

    @property
    def task(self) -> str:
        return f"{MODEL_TASK[self.model]}/{self.road}"

    @property
    def task_kwargs(self) -> dict:
        kwargs = {} if self.model == "mujoco" else {"model": self.model}
        if self.speed != LANE_DEFAULT_SPEED:
            kwargs["speed"] = self.speed
        return kwargs


def setting_key(road: str, speed: float) -> str:
    """The budget's key of a setting: ``lane@2``."""
    return f"{road}@{speed:g}"


def worlds(road: str, speed: float) -> tuple:
    return tuple(World(road, model, speed) for model in MODELS)


def every_world() -> tuple:
    return tuple(world for road, speed in SETTINGS for world in worlds(road, speed))


def train_config(world: World, agent: str, seed: int, episodes: int, checkpoint_every: int | None = None):
    from pgmj.training.config import TrainConfig

    checkpoints = {} if checkpoint_every is None else {"checkpoint_every": checkpoint_every}
    return TrainConfig(task=world.task, agent=agent, seed=seed, episodes=episodes, criterion=CRITERION,
                       until_solved=True, task_kwargs=world.task_kwargs, **checkpoints)


def on_world(config, world: World):
    """The run `config` with its world swapped for `world`: the same seed and budget, so the same evaluation starts."""
    from pgmj.training.config import TrainConfig

    fields = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    return TrainConfig(**{**fields, "task": world.task, "task_kwargs": world.task_kwargs})


def folder(out: Path, world: World, agent: str, seed: int) -> Path:
    return run_folder(out, world.name, agent, seed, kind="cross")


def plan(cross_budget) -> list:
    """[(setting, train world, agent, seed)] of a `pgmj.study.plan.CrossBudget`: every setting it gives a cap for."""
    return [((road, speed), world, agent, seed) for road, speed in SETTINGS
            if setting_key(road, speed) in cross_budget.episodes
            for world in worlds(road, speed) for agent in AGENTS for seed in range(cross_budget.seeds)]


def jobs(out: Path, budget) -> list:
    cross = budget.cross
    return [(train_config(world, agent, seed, cross.episodes[setting_key(*setting)], budget.checkpoint_every),
             folder(out, world, agent, seed)) for setting, world, agent, seed in plan(cross)]


def greedy_on_worlds(run: str, targets: list, episodes: int) -> dict:
    """{world name: mean greedy return} of the policy in `run` on each of `targets` (World fields), from the run's
    own evaluation starts."""
    import torch

    from pgmj.training.config import load_config
    from pgmj.training.evaluation import evaluate
    from pgmj.training.policy_io import load_policy

    torch.set_num_threads(1)  # one process a core
    config, policy = load_config(run), load_policy(run)
    returns = {}
    for fields in targets:
        world = World(**fields)
        returns[world.name] = float(evaluate(policy, on_world(config, world), episodes)["mean"])
    return returns


def evaluate_runs(runs: list, workers: int, episodes: int) -> list:
    """`greedy_on_worlds` of each (folder, targets) in `workers` processes; the results in order."""
    return pool.in_processes([(greedy_on_worlds, (str(run), [dataclasses.asdict(t) for t in targets], episodes))
                              for run, targets in runs], workers, "cross evaluation", "policy")


def cell(returns: list) -> dict:
    """A cell's figures from the seeds' mean greedy returns on its world."""
    kept, n = sum(r >= KEEP for r in returns), len(returns)
    low, high = stats.wilson_ci(kept, n) if n else (float("nan"), float("nan"))
    return {"n": n, "kept": int(kept), "wilson": [low, high],
            "median": float(np.median(returns)) if n else float("nan"), "returns": returns}


def section(out: Path, budget, backend="local", workers=1, ray_address=None) -> dict:
    """Trains every run of the budget's matrix (`pgmj.training.pool`), evaluates each finished policy on every world
    of its setting, and tabulates the cells: a JSON-ready dict."""
    out = Path(out)
    planned = plan(budget.cross)
    results = pool.run_jobs(jobs(out, budget), backend, workers, ray_address, description="cross")
    done = [(item, result) for item, result in zip(planned, results) if result["ok"]]
    from pgmj.training.evaluation import EPISODES

    # A run's own world at the training's evaluation length is the greedy evaluation it wrote (summary.json):
    # the same policy, config and starts (tests/test_cross.py holds them equal), so it is read, not redone.
    own_written = budget.cross.evaluation_episodes == EPISODES
    evaluated = evaluate_runs([(result["folder"], [t for t in worlds(*setting) if not (own_written and t == world)])
                               for (setting, world, _, _), result in done], workers, budget.cross.evaluation_episodes)
    per_run = {}
    for ((setting, world, agent, seed), result), returns in zip(done, evaluated):
        if own_written:
            returns[world.name] = float(result["summary"]["evaluation"]["mean"])
        per_run[(setting_key(*setting), world.name, agent, seed)] = {"solved": bool(result["summary"]["solved"]),
                                                                     "returns": returns}
    cells = []
    for road, speed in SETTINGS:
        key = setting_key(road, speed)
        if key not in budget.cross.episodes:
            continue
        for agent in AGENTS:
            for trained in worlds(road, speed):
                runs = [per_run[(key, trained.name, agent, s)] for s in range(budget.cross.seeds)
                        if (key, trained.name, agent, s) in per_run]
                for target in worlds(road, speed):
                    cells.append({"setting": key, "agent": agent, "trained": trained.name, "evaluated": target.name,
                                  "solved_in_training": sum(r["solved"] for r in runs),
                                  **cell([r["returns"][target.name] for r in runs])})
    failures = [{"folder": r["folder"], "error": r["error"]} for r in results if not r["ok"]]
    return {"cells": cells, "failures": failures, "seeds": budget.cross.seeds,
            "episodes": dict(budget.cross.episodes), "evaluation_episodes": budget.cross.evaluation_episodes}


def _label(name: str) -> str:
    return next(world.label for world in every_world() if world.name == name)


def _cell_text(c: dict) -> str:
    if not c["n"]:
        return "–"
    low, high = c["wilson"]
    return f"{c['kept']}/{c['n']} [{low:.2f}, {high:.2f}] · {c['median']:.0f}"


def findings(part) -> list:
    """The report's lines for the cross matrix (a ``###`` finding with one table a setting); none without it."""
    if not part:
        return []
    lines = [f"### {TITLE}", "",
             f"Each agent trained on each world ({part['seeds']} seeds, the gym criterion stops a run, caps"
             f" {part['episodes']} episodes), then each policy greedy on every world of its setting"
             f" ({part['evaluation_episodes']} episodes from its own evaluation starts). A cell: the seeds whose"
             f" mean greedy return is ≥ {KEEP:.0f} of 500, k/n with a Wilson 95% CI, · the median greedy return."
             " Rows: trained on; columns: evaluated on; \"solved\": the seeds that met the criterion in training.", ""]
    for road, speed in SETTINGS:
        key = setting_key(road, speed)
        for agent in AGENTS:
            rows = [c for c in part["cells"] if c["setting"] == key and c["agent"] == agent]
            if not rows:
                continue
            targets = list(dict.fromkeys(c["evaluated"] for c in rows))
            lines += [f"{agent} on the {road} at {speed:g} m/s:", "",
                      "| trained on | solved | " + " | ".join(f"on {_label(t)}" for t in targets) + " |",
                      "|---|---|" + "---|" * len(targets)]
            for trained in dict.fromkeys(c["trained"] for c in rows):
                mine = {c["evaluated"]: c for c in rows if c["trained"] == trained}
                first = mine[targets[0]]
                lines.append(f"| {_label(trained)} | {first['solved_in_training']}/{first['n']} | "
                             + " | ".join(_cell_text(mine[t]) for t in targets) + " |")
            lines.append("")
    if part["failures"]:
        lines += [f"{len(part['failures'])} runs failed: "
                  + "; ".join(f"{f['folder']}: {f['error']}" for f in part["failures"]), ""]
    return lines


def verdict(part) -> str:
    """One sentence: per (setting, agent), the seeds kept on the world they trained on against the other worlds, and
    the training world whose policies lose the most on the others."""
    if not part or not part.get("cells"):
        return ""
    parts = []
    for road, speed in SETTINGS:
        key = setting_key(road, speed)
        for agent in AGENTS:
            rows = [c for c in part["cells"] if c["setting"] == key and c["agent"] == agent and c["n"]]
            own = {c["trained"]: c for c in rows if c["trained"] == c["evaluated"]}
            other = {}
            for c in rows:
                if c["trained"] != c["evaluated"]:
                    kept, n = other.get(c["trained"], (0, 0))
                    other[c["trained"]] = (kept + c["kept"], n + c["n"])
            if not own or not other:
                continue
            text = (f"{agent} at {speed:g} m/s keeps the lane in {sum(c['kept'] for c in own.values())}/"
                    f"{sum(c['n'] for c in own.values())} evaluations on its own world and"
                    f" {sum(k for k, _ in other.values())}/{sum(n for _, n in other.values())} on the others")
            drop = {w: own[w]["kept"] / own[w]["n"] - other[w][0] / other[w][1] for w in own if w in other}
            worst = max(drop, key=drop.get)
            if drop[worst] > 0:
                text += (f" (trained on {_label(worst)}: {own[worst]['kept']}/{own[worst]['n']} on it,"
                         f" {other[worst][0]}/{other[worst][1]} elsewhere)")
            parts.append(text)
    return ("Trained on MuJoCo's car, the kinematic bicycle or the single track and evaluated greedily on all three: "
            + "; ".join(parts) + ".") if parts else ""
