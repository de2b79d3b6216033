"""Benchmark: episodes and wall-clock to the paper criterion on MuJoCo cartpole/balance_v0.

    python scripts/bench_train.py [--seeds 10] [--workers 2] [--out runs/bench_train]

Runs the actor-critic `paper` preset (the reference, in the same process pool)
and pgmj's default over the same seeds with `--workers` processes (torch on one
thread each), prints the episodes-to-solve and wall-clock table with the
default/paper ratios, then profiles one seed of the default preset in this
process: where the time goes (env step, acting forward, updates, the rest).
"""

import argparse
import dataclasses
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from pgmj import agents, train as train_module
from pgmj.compare import run_seeds
from pgmj.train import TrainConfig, train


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

    originals = (train_module.DmEnvironment.step, agents.ActorCritic.act, agents.ActorCritic.update)
    train_module.DmEnvironment.step = timed(originals[0], "env step")
    agents.ActorCritic.act = timed(originals[1], "act (no-grad forward)")
    agents.ActorCritic.update = timed(originals[2], "update (batched)")
    folder = Path(tempfile.mkdtemp(prefix="pgmj_bench_"))
    try:
        summary = train(TrainConfig(seed=seed, episodes=episodes, until_solved=True), folder / "run", progress=False)
    finally:
        train_module.DmEnvironment.step, agents.ActorCritic.act, agents.ActorCritic.update = originals
        shutil.rmtree(folder, ignore_errors=True)
    return summary, totals, counts


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--out", default="runs/bench_train")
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
