"""Benchmark: training throughput, env steps per second per core, seeds trained alone beside seeds batched.

    python scripts/bench_throughput.py [--seeds 5] [--episodes 200] [--repeats 2] [--task cartpole/balance]

For every agent of `AGENTS`, in this one process (torch on one thread, so one
core), interleaved and best of `--repeats`: the `--seeds` runs trained one
after another by `pgmj.training.loop.train` (B = 1 each, "alone"), then the same runs
trained together by `pgmj.training.loop.train_seeds` (B = seeds, "batched"): one loop since
issue 23 (before it, "alone" was the sequential engine). Both write their run folders and
checkpoints as usual (criterion none, `--episodes` each), with the same metrics. It prints env
steps/s for each and the ratio batched/alone.

Both paths pay the same fixed costs per run, outside the training loop: the environment and agent
built, the final 20-episode greedy evaluation (`pgmj.training.evaluation`), the run files. At 40
episodes a run those are most of its time (linear-reinforce:right: 1.41x at 40 episodes, 3.36x at
200, measured in one session), so the default is 200 episodes, nearer the study's runs (hundreds of
episodes each).
"""

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch

from pgmj.training.config import TrainConfig
from pgmj.training.loop import train, train_seeds
from pgmj.training.run_files import read_metrics

AGENTS = ("reinforce:baseline", "reinforce:paper", "actor-critic:tuned", "actor-critic:paper", "ppo",
          "linear-reinforce:right", "linear-reinforce:as-written")


def _steps(folders) -> int:
    total = 0
    for folder in folders:
        total += int(read_metrics(folder, "length").sum())
    return total


def measure(agent, task, seeds, episodes, engine, root) -> tuple[float, int]:
    """(env steps/s, env steps) of `seeds` fresh runs of `agent`, `engine` "alone" or "batched"."""
    folder = Path(tempfile.mkdtemp(dir=root))
    jobs = [(TrainConfig(task=task, agent=agent, seed=seed, episodes=episodes, criterion="none"),
             folder / f"seed{seed}") for seed in range(seeds)]
    start = time.perf_counter()
    if engine == "alone":
        for config, out in jobs:
            train(config, out, progress=False)
    else:
        for result in train_seeds(jobs, progress=False):
            if isinstance(result, Exception):
                raise result
    elapsed = time.perf_counter() - start
    steps = _steps(out for _, out in jobs)
    shutil.rmtree(folder, ignore_errors=True)
    return steps / elapsed, steps


def throughput_table(task="cartpole/balance", seeds=5, episodes=200, repeats=2, agents=AGENTS, print=print) -> list:
    torch.set_num_threads(1)
    root = tempfile.mkdtemp(prefix="pgmj_throughput_")
    measure(agents[0], task, 1, 2, "alone", root)  # imports and first-call costs, outside the timings
    measure(agents[0], task, 1, 2, "batched", root)
    rows = []
    print(f"training throughput on {task}: {seeds} seeds × {episodes} episodes, one process, torch threads 1, "
          f"best of {repeats}")
    print(f"| {'agent':28} | {'alone steps/s':>18} | {'batched steps/s':>16} | {'ratio':>6} | "
          f"{'steps alone/batch':>17} |")
    print(f"|{'-' * 30}|{'-' * 20}|{'-' * 18}|{'-' * 8}|{'-' * 19}|")
    for agent in agents:
        best = {"alone": (0.0, 0), "batched": (0.0, 0)}
        for _ in range(repeats):
            for engine in best:
                rate, steps = measure(agent, task, seeds, episodes, engine, root)
                best[engine] = max(best[engine], (rate, steps))
        (old, old_steps), (new, new_steps) = best["alone"], best["batched"]
        rows.append({"agent": agent, "alone": old, "batched": new, "ratio": new / old})
        print(f"| {agent:28} | {old:18.0f} | {new:16.0f} | {new / old:6.2f} | {old_steps:>8}/{new_steps:<8} |",
              flush=True)
    shutil.rmtree(root, ignore_errors=True)
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="cartpole/balance")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--agents", default=",".join(AGENTS))
    args = parser.parse_args(argv)
    throughput_table(args.task, args.seeds, args.episodes, args.repeats, tuple(args.agents.split(",")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
