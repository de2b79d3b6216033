"""Benchmark: episodes and wall-clock to solve, on MuJoCo's cart-pole and on Gym's analytic one.

    python scripts/bench_train.py [--seeds 10] [--workers 2] [--out runs/bench_train]
    python scripts/bench_train.py --issue [--seeds 10] [--workers 2] [--episodes 2000]
    python scripts/bench_train.py --profile [--task cartpole/balance_v0] [--agent ppo] [--seeds 25] [--episodes 150]

By default it runs `actor-critic:paper` (the seed's Keras example, the
reference, in the same process pool) and `ppo` (pgmj's best) over the same
seeds with `--workers` processes (torch on one thread each), prints the
episodes-to-solve and wall-clock table with the ppo/paper ratios, then profiles
25 seeds of ppo in this process.

``--profile`` only profiles: `--seeds` seeds of `--agent` on `--task` trained as one batch in this process, the
physics on this thread (as each worker of ``pgmj compare --workers 2`` trains its half of the seeds), and prints
where the CPU time goes: the physics (`mujoco.mj_step`), the rest of the env step (the task's rules and the step's
bookkeeping, `pgmj.tasks.vector.EnvBatch.step`), acting (`pgmj.agents.stacked.ActionSampler.act`), learning (the
agents' updates), checkpoints (`SeedRun.save`), the final greedy evaluations (`finish_runs`) and the rest (the
loop, start-up of the batch); and the env steps per CPU second beside the physics' own rate. Training throughput
against `mujoco.rollout` and an older revision, whole commands: `scripts/bench_throughput.py`.

``--issue`` prints issue 10's table instead: every agent of `ISSUE_AGENTS` over
the seeds on MuJoCo's ``cartpole/balance_v0`` and Gym's analytic
``gym:CartPole-v0`` under the paper criterion, median episodes-to-solve (IQR)
and solved n/N beside the paper's figures, and `linear-reinforce:as-written`'s
mean episode length over its first 100 episodes. Its runs live under
``OUT/issue10`` and are resumed, not redone, when it is started again (about an
hour on 2 cores at 10 seeds).
"""

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from pgmj.training.compare import read_run, run_seeds, summarise
from pgmj.training.stats import censored_median_ci
from pgmj.training.config import TrainConfig
from pgmj.training.run_files import read_metrics

# Issue 10, section 3: (agent, what the paper or its sources report for it).
ISSUE_AGENTS = (
    ("actor-critic:paper", "paper ≈190; Keras example's log 322"),
    ("reinforce:paper", "paper ≈500 (its Monte-Carlo agent, CartPole-v1)"),
    ("linear-reinforce:as-written", "paper ≈500; \"hundreds of time steps\" (CartPole-v1)"),
    ("linear-reinforce:right", ""),
    ("actor-critic:tuned", "A2C: GAE(0.95), one step every 20 steps"),
    ("ppo", ""),
)
ISSUE_TASKS = ("cartpole/balance_v0", "gym:CartPole-v0")
# Runs go seed by seed over every (agent, task), so that a measurement cut short has as many seeds in every cell.
ISSUE_CRITERION = "paper"
FIRST_EPISODES = 100  # linear-reinforce:as-written's mean length is taken over these
# Per-agent caps where the --issue cap (default 2000) would be waste: the listing as written is not expected to
# solve, and its figure is the mean length over its first 100 episodes. Its runs go on to their cap after solving
# (episodes-to-solve is the first crossing either way), so that every seed has its first and last 100 episodes.
ISSUE_CAPS = {"linear-reinforce:as-written": 500}
RUN_TO_CAP = ("linear-reinforce:as-written",)
KERAS_REFERENCES = (190, 322)  # the paper's figure; the Keras example's own log


def sweep(agent, seeds, workers, out, episodes):
    jobs = [(TrainConfig(task="cartpole/balance_v0", agent=agent, seed=seed, episodes=episodes, criterion="paper",
                         until_solved=True), out / agent.replace(":", "-") / f"seed{seed}")
            for seed in range(seeds)]
    return run_seeds(jobs, workers=workers, log=None)


PARTS = ("physics (mj_step)", "env step: rules, bookkeeping", "acting", "learning", "checkpoints",
         "final greedy evaluation")


def profile(task, agent, seeds, episodes):
    """CPU seconds of each of `PARTS` while `seeds` seeds of `agent` train on `task` in this process as one batch
    (the physics on this thread), the whole run's, and its env steps (the greedy evaluation's not counted)."""
    import mujoco

    from pgmj.agents.seeds import SeedAgent
    from pgmj.agents.stacked import ActionSampler
    from pgmj.tasks.vector import EnvBatch
    from pgmj.training import loop
    from pgmj.training.loop import train_seeds

    totals = dict.fromkeys(PARTS, 0.0)
    evaluating = [False]  # the steps and acts of the final evaluations count as the evaluations'
    evaluation = "final greedy evaluation"

    def timed(owner, name, key):
        function = getattr(owner, name)

        def wrapper(*args, **kwargs):
            if evaluating[0]:
                return function(*args, **kwargs)
            start, evaluating[0] = time.process_time(), key == evaluation
            try:
                return function(*args, **kwargs)
            finally:
                evaluating[0] = False
                totals[key] += time.process_time() - start
        setattr(owner, name, wrapper)
        return owner, name, function

    def physics_step(model, data, nstep=1, _step=mujoco.mj_step):
        if evaluating[0]:
            return _step(model, data, nstep)
        start = time.process_time()
        _step(model, data, nstep)
        totals["physics (mj_step)"] += time.process_time() - start

    patched = [timed(EnvBatch, "step", "env step: rules, bookkeeping"), timed(ActionSampler, "act", "acting"),
               timed(SeedAgent, "update", "learning"), timed(loop.SeedRun, "save", "checkpoints"),
               timed(loop, "finish_runs", evaluation), (mujoco, "mj_step", mujoco.mj_step)]
    mujoco.mj_step = physics_step
    folder = Path(tempfile.mkdtemp(prefix="pgmj_profile_"))
    jobs = [(TrainConfig(task=task, agent=agent, seed=seed, episodes=episodes, criterion="none"), folder / f"s{seed}")
            for seed in range(seeds)]
    start = time.process_time()
    try:
        train_seeds(jobs, progress=False, threads=1)
        cpu = time.process_time() - start
        steps = int(sum(read_metrics(out, "length").sum() for _, out in jobs))
    finally:
        for owner, name, function in patched:
            setattr(owner, name, function)
        shutil.rmtree(folder, ignore_errors=True)
    return totals, cpu, steps


def print_profile(task, agent, seeds, episodes):
    totals, cpu, steps = profile(task, agent, seeds, episodes)
    totals["env step: rules, bookkeeping"] -= totals["physics (mj_step)"]  # what the step adds to its physics
    physics = totals["physics (mj_step)"]
    print(f"profile: {seeds} seeds of {agent} on {task}, {episodes} episodes, one process, the physics on its thread: "
          f"{steps} env steps in {cpu:.2f} CPU s, {steps / cpu / 1e3:.1f}k steps per CPU s "
          f"(the physics alone: {steps / physics / 1e3:.1f}k, ratio {physics / cpu:.2f})")
    print(f"| {'part':30} | CPU s  | share  |\n|{'-' * 32}|--------|--------|")
    for key, seconds in [*totals.items(), ("the rest: loop, batch start-up", cpu - sum(totals.values()))]:
        print(f"| {key:30} | {seconds:6.2f} | {100 * seconds / cpu:5.1f}% |")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=None,
                        help="the cap per run (default 1000; 2000 with --issue)")
    parser.add_argument("--out", default="runs/bench_train")
    parser.add_argument("--issue", action="store_true", help="issue 10's table (ISSUE_AGENTS on ISSUE_TASKS)")
    parser.add_argument("--profile", action="store_true", help="only the profile: where a batch's CPU time goes")
    parser.add_argument("--task", default="cartpole/balance_v0", help="--profile's task")
    parser.add_argument("--agent", default="ppo", help="--profile's agent")
    parser.add_argument("--table-only", action="store_true", help="with --issue: print the table of the runs "
                        "finished so far, run nothing")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    if args.profile:
        print_profile(args.task, args.agent, args.seeds, args.episodes or 150)
        return 0
    if args.issue:
        issue_table(args.seeds, args.workers, out / "issue10", args.episodes or 2000, only_table=args.table_only)
        return 0
    episodes = args.episodes or 1000
    for stale in (out / "actor-critic-paper", out / "ppo"):
        shutil.rmtree(stale, ignore_errors=True)  # a benchmark times fresh runs, never resumed ones

    rows = {}
    for agent in ("actor-critic:paper", "ppo"):
        start = time.perf_counter()
        summaries = sweep(agent, args.seeds, args.workers, out, episodes)
        elapsed = time.perf_counter() - start
        median = censored_median_ci([s["episodes_to_solve"] if s["solved"] else None for s in summaries], episodes)
        walls = [s["wall_time_to_solve"] if s["solved"] else np.inf for s in summaries]
        rows[agent] = (median, float(np.median(walls)), elapsed)
    print(f"MuJoCo cartpole/balance_v0, paper criterion (running_reward > 195), "
          f"{args.seeds} seeds, {args.workers} workers, torch threads 1")
    print(f"{'agent':20} {'median episodes [95% CI]':>30} {'solved':>7} {'median wall to solve (s)':>25} "
          f"{'sweep (s)':>10}")
    for agent, (median, wall, elapsed) in rows.items():
        print(f"{agent:20} {str(median):>30} {median.solved:>4}/{args.seeds:<2} {wall:25.2f} {elapsed:10.1f}")
    paper, ppo = rows["actor-critic:paper"], rows["ppo"]
    if not (paper[0].median.censored or ppo[0].median.censored):
        print(f"ratio ppo/paper: episodes {ppo[0].median.value / paper[0].median.value:.2f}, "
              f"wall to solve {ppo[1] / paper[1]:.2f}")

    print()
    print_profile("cartpole/balance_v0", "ppo", 25, 150)
    return 0


def _cell(row):
    """Median episodes-to-solve [bootstrap 95% CI], unsolved seeds censored at the cap (`pgmj.training.stats`), solved n/N."""
    return (f"{row['median_episodes_to_solve']} [{row['median_ci_low']}, {row['median_ci_high']}], "
            f"{row['solved']}/{row['seeds']}")


def episode_lengths(folder) -> list[float]:
    return read_metrics(folder, "length").tolist()


def mean_lengths(folders, which=slice(0, FIRST_EPISODES)) -> tuple[float, float, float]:
    """Each run's mean episode length over `which` of its episodes: (mean over runs, min, max)."""
    means = [float(np.mean(episode_lengths(folder)[which])) for folder in folders]
    return float(np.mean(means)), float(np.min(means)), float(np.max(means))


def issue_folder(out, task, agent):
    return out / task.replace("/", "-").replace(":", "-") / agent.replace(":", "-")


def issue_table(seeds, workers, out, episodes, only_table=False):
    """Issue 10, section 3: every agent on MuJoCo beside Gym, paper criterion, with the paper's figures."""
    jobs = []
    for seed in range(seeds):
        for agent, _ in ISSUE_AGENTS:
            for task in ISSUE_TASKS:
                cap = min(episodes, ISSUE_CAPS.get(agent, episodes))
                config = TrainConfig(task=task, agent=agent, seed=seed, episodes=cap,
                                     criterion=ISSUE_CRITERION, until_solved=agent not in RUN_TO_CAP)
                jobs.append((config, issue_folder(out, task, agent) / f"seed{seed}"))
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    if not only_table:
        run_seeds(jobs, workers=workers, log=print if workers > 1 else None)
    elapsed = time.perf_counter() - start
    print(f"\nepisodes to solve under the paper criterion (running_reward > 195, EMA 0.05 from 0), {seeds} seeds, "
          f"at most {episodes} episodes a run ({', '.join(f'{a} {c}' for a, c in ISSUE_CAPS.items())}): median [bootstrap 95% CI], "
          f"solved n/N; an unsolved seed is censored at its cap (\"> N\")")
    header = f"| {'agent':28} | {'MuJoCo ' + ISSUE_TASKS[0]:34} | {ISSUE_TASKS[1] + ' (analytic)':34} | reference |"
    print(header)
    print("|" + "|".join("-" * (len(part) + 0) for part in header.split("|")[1:-1]) + "|")
    for agent, reference in ISSUE_AGENTS:
        cells = []
        for task in ISSUE_TASKS:
            folders = [issue_folder(out, task, agent) / f"seed{seed}" for seed in range(seeds)]
            finished = [f for f in folders if (f / "summary.json").is_file()]
            cells.append(_cell(summarise(finished)[0]) + ("" if len(finished) == seeds else
                                                           f" ({len(finished)} of {seeds} seeds so far)")
                         if finished else "not run")
        print(f"| {agent:28} | {cells[0]:34} | {cells[1]:34} | {reference} |")
    print()
    for task in ISSUE_TASKS:  # how often one run of the Keras example would have matched the paper or Keras's log
        folders = [issue_folder(out, task, "actor-critic:paper") / f"seed{seed}" for seed in range(seeds)]
        solved = [read_run(f)["summary"]["episodes_to_solve"] for f in folders if (f / "summary.json").is_file()]
        if solved:
            within = {bound: sum(e is not None and e <= bound for e in solved) for bound in KERAS_REFERENCES}
            print(f"actor-critic:paper on {task}: " + ", ".join(f"solved within {bound} episodes in {n}/{len(solved)} "
                                                              f"seeds" for bound, n in within.items()))
    for task in ISSUE_TASKS:
        folders = [issue_folder(out, task, "linear-reinforce:as-written") / f"seed{seed}" for seed in range(seeds)]
        folders = [f for f in folders if (f / "metrics.csv").is_file()]
        if not folders:
            continue
        mean, low, high = mean_lengths(folders)
        last, last_low, last_high = mean_lengths(folders, slice(-FIRST_EPISODES, None))
        longest = max(max(episode_lengths(folder)) for folder in folders)
        print(f"linear-reinforce:as-written on {task}, {len(folders)} seeds: mean episode length over its first "
              f"{FIRST_EPISODES} episodes {mean:.1f} steps (per-seed means {low:.1f}–{high:.1f}), over its last "
              f"{FIRST_EPISODES} {last:.1f} ({last_low:.1f}–{last_high:.1f}); longest episode {longest:g}")
    print(f"({elapsed:.0f} s for the runs not already finished)" if not only_table else "")


if __name__ == "__main__":
    sys.exit(main())
