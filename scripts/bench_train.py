"""Benchmark: episodes and wall-clock to solve, on MuJoCo's cart-pole and on Gym's analytic one.

    python scripts/bench_train.py [--seeds 10] [--workers 2] [--out runs/bench_train] [--issue]

By default it runs the actor-critic `paper` preset (the reference, in the same
process pool) and pgmj's default over the same seeds with `--workers` processes
(torch on one thread each), prints the episodes-to-solve and wall-clock table
with the default/paper ratios, then profiles one seed of the default preset in
this process: where the time goes (env step, acting forward, updates, the rest).

``--issue`` also runs every sweep of `ISSUE_SWEEPS`, each on the MuJoCo task and
on its Gymnasium counterpart where one exists, and prints them side by side
(an hour or more on 2 cores at 10 seeds).
"""

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from pgmj import agents, environments
from pgmj.compare import compare, run_seeds
from pgmj.train import TrainConfig, train

# (MuJoCo task, its Gymnasium counterpart or None, criterion, agents): the figures issue 3 asks for.
ISSUE_SWEEPS = (
    ("cartpole/balance_v0", "gym:CartPole-v0", "paper",
     ("actor-critic:tuned", "actor-critic:paper", "reinforce:tuned", "reinforce:paper", "linear-reinforce")),
    ("cartpole/balance", "gym:CartPole-v1", "gym", ("actor-critic:tuned",)),
    ("cartpole/balance_continuous", None, "paper", ("actor-critic:tuned",)),
    ("cartpole/balance_continuous", None, "gym", ("actor-critic:tuned",)),
)


def sweep(preset, seeds, workers, out, episodes):
    jobs = [(TrainConfig(task="cartpole/balance_v0", agent="actor-critic", preset=preset, seed=seed,
                         episodes=episodes, criterion="paper", until_solved=True), out / preset / f"seed{seed}")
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

    originals = (environments.DmEnvironment.step, agents.ActorCritic.act, agents.ActorCritic.update)
    environments.DmEnvironment.step = timed(originals[0], "env step")
    agents.ActorCritic.act = timed(originals[1], "act (no-grad forward)")
    agents.ActorCritic.update = timed(originals[2], "update (batched)")
    folder = Path(tempfile.mkdtemp(prefix="pgmj_bench_"))
    try:
        summary = train(TrainConfig(seed=seed, episodes=episodes, until_solved=True), folder / "run", progress=False)
    finally:
        environments.DmEnvironment.step, agents.ActorCritic.act, agents.ActorCritic.update = originals
        shutil.rmtree(folder, ignore_errors=True)
    return summary, totals, counts


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--out", default="runs/bench_train")
    parser.add_argument("--issue", action="store_true", help="also run every sweep of ISSUE_SWEEPS")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)  # a benchmark times fresh runs, never resumed ones

    rows = {}
    for preset in ("paper", "tuned"):
        start = time.perf_counter()
        summaries = sweep(preset, args.seeds, args.workers, out, args.episodes)
        elapsed = time.perf_counter() - start
        episodes = [s["episodes_to_solve"] if s["solved"] else np.inf for s in summaries]
        walls = [s["wall_time_to_solve"] if s["solved"] else np.inf for s in summaries]
        rows[preset] = (float(np.median(episodes)), np.quantile(episodes, 0.25), np.quantile(episodes, 0.75),
                        sum(s["solved"] for s in summaries), float(np.median(walls)), elapsed)
    print(f"actor-critic on MuJoCo cartpole/balance_v0, paper criterion (running_reward > 195), "
          f"{args.seeds} seeds, {args.workers} workers, torch threads 1")
    print(f"{'preset':8} {'median ep':>10} {'IQR':>13} {'solved':>7} {'median wall to solve (s)':>25} {'sweep (s)':>10}")
    for preset, (median, low, high, solved, wall, elapsed) in rows.items():
        print(f"{preset:8} {median:10.1f} {low:6.1f}–{high:<6.1f} {solved:>4}/{args.seeds:<2} {wall:25.2f} {elapsed:10.1f}")
    paper, tuned = rows["paper"], rows["tuned"]
    print(f"ratio tuned/paper: episodes {tuned[0] / paper[0]:.2f}, wall to solve {tuned[4] / paper[4]:.2f}")

    summary, totals, counts = profile(0, args.episodes)
    wall = summary["wall_time"]
    print(f"\nprofile, default preset, seed 0, one process: {summary['episodes_to_solve']} episodes, {wall:.2f} s")
    for key, seconds in totals.items():
        print(f"  {key:24} {seconds:7.2f} s {100 * seconds / wall:5.1f}%  {counts[key]:7d} calls "
              f"{1e6 * seconds / max(counts[key], 1):8.1f} µs/call")
    rest = wall - sum(totals.values())
    print(f"  {'loop, metrics, files':24} {rest:7.2f} s {100 * rest / wall:5.1f}%")
    if args.issue:
        issue_table(args.seeds, args.workers, out / "issue", args.episodes)
    return 0


def _cell(row):
    fmt = lambda v: "never" if not np.isfinite(v) else f"{v:g}"
    return (f"{fmt(row['median_episodes_to_solve'])} ({fmt(row['iqr_low'])}–{fmt(row['iqr_high'])}), "
            f"{row['solved']}/{row['seeds']}")


def issue_table(seeds, workers, out, episodes):
    """Every sweep of ISSUE_SWEEPS: median episodes to solve (IQR), solved n/N; MuJoCo beside Gym."""
    print(f"\nepisodes to solve, {seeds} seeds, at most {episodes} episodes: median (IQR), solved")
    print(f"| {'task':28} | {'criterion':9} | {'agent':22} | {'MuJoCo':26} | {'Gym analytic':26} |")
    print(f"|{'-' * 30}|{'-' * 11}|{'-' * 24}|{'-' * 28}|{'-' * 28}|")
    for task, gym_task, criterion, agent_names in ISSUE_SWEEPS:
        pairs = [(name.partition(":")[0], name.partition(":")[2] or "default") for name in agent_names]
        results = {}
        for label, which in (("mujoco", task), ("gym", gym_task)):
            if which is None:
                continue
            folder = out / f"{which.replace('/', '-').replace(':', '-')}-{criterion}"
            rows = compare(which, pairs, seeds, folder, episodes=episodes, criterion=criterion, until_solved=True,
                           workers=workers, log=None)
            results[label] = {(row["agent"], row["preset"]): row for row in rows}
        for key, row in results["mujoco"].items():
            gym = _cell(results["gym"][key]) if "gym" in results else "–"
            print(f"| {task:28} | {criterion:9} | {key[0] + ' ' + key[1]:22} | {_cell(row):26} | {gym:26} |")


if __name__ == "__main__":
    sys.exit(main())
