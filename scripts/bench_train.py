"""Benchmark: episodes and wall-clock to solve, on MuJoCo's cart-pole and on Gym's analytic one.

    python scripts/bench_train.py [--seeds 10] [--workers 2] [--out runs/bench_train]
    python scripts/bench_train.py --issue [--seeds 10] [--workers 2] [--episodes 2000]
    python scripts/bench_train.py --throughput   # issue 14's table (scripts/bench_throughput.py), also printed last

By default it runs `actor-critic:paper` (the seed's Keras example, the
reference, in the same process pool) and `ppo` (pgmj's best) over the same
seeds with `--workers` processes (torch on one thread each), prints the
episodes-to-solve and wall-clock table with the ppo/paper ratios, then profiles
one seed of ppo in this process: where the time goes (env step, acting
forward, updates, the rest).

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

from pgmj.training import adapters as environments
from pgmj.agents import PPO
from pgmj.training.compare import read_run, run_seeds, summarise
from pgmj.training.stats import censored_median_ci
from pgmj.training.config import TrainConfig
from pgmj.training.loop import train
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


def profile(seed, episodes):
    """Times env.step, agent.act and agent.update inside one in-process training run."""
    totals = {"env step": 0.0, "act (no-grad forward)": 0.0, "update (batched)": 0.0}
    counts = {key: 0 for key in totals}

    def timed(function, key):
        def wrapper(*args, **kwargs):
            start = time.perf_counter()
            result = function(*args, **kwargs)
            totals[key] += time.perf_counter() - start
            counts[key] += 1
            return result
        return wrapper

    originals = (environments.DmEnvironment.step, PPO.act, PPO.update)
    environments.DmEnvironment.step = timed(originals[0], "env step")
    PPO.act = timed(originals[1], "act (no-grad forward)")
    PPO.update = timed(originals[2], "update (batched)")
    folder = Path(tempfile.mkdtemp(prefix="pgmj_bench_"))
    try:
        summary = train(TrainConfig(agent="ppo", seed=seed, episodes=episodes, until_solved=True), folder / "run",
                        progress=False)
    finally:
        environments.DmEnvironment.step, PPO.act, PPO.update = originals
        shutil.rmtree(folder, ignore_errors=True)
    return summary, totals, counts


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=None,
                        help="the cap per run (default 1000; 2000 with --issue)")
    parser.add_argument("--out", default="runs/bench_train")
    parser.add_argument("--issue", action="store_true", help="issue 10's table (ISSUE_AGENTS on ISSUE_TASKS)")
    parser.add_argument("--throughput", action="store_true",
                        help="only issue 14's table: env steps/s, seeds alone beside seeds batched, every agent")
    parser.add_argument("--table-only", action="store_true", help="with --issue: print the table of the runs "
                        "finished so far, run nothing")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    if args.throughput:  # issue 14: seeds alone beside batched (scripts/bench_throughput.py)
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from bench_throughput import throughput_table

        throughput_table()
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

    summary, totals, counts = profile(0, episodes)
    wall = summary["wall_time"]
    print(f"\nprofile, ppo, seed 0, one process: {summary['episodes_to_solve']} episodes, {wall:.2f} s")
    for key, seconds in totals.items():
        print(f"  {key:24} {seconds:7.2f} s {100 * seconds / wall:5.1f}%  {counts[key]:7d} calls "
              f"{1e6 * seconds / max(counts[key], 1):8.1f} µs/call")
    rest = wall - sum(totals.values())
    print(f"  {'loop, metrics, files':24} {rest:7.2f} s {100 * rest / wall:5.1f}%")
    print()
    return main(["--throughput"])  # issue 14: seeds alone beside batched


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
