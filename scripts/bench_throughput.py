"""Benchmark: training throughput, env steps per second per core, seeds trained alone beside seeds batched.

    python scripts/bench_throughput.py [--seeds 5] [--episodes 200] [--repeats 2] [--task cartpole/balance]
    python scripts/bench_throughput.py --commands [--reference ababf19] [--comparison]

``--commands`` times users' commands whole, each in a fresh process (imports, set-up and the final
evaluation included), beside the same commands of the code at ``--reference`` (a git revision, checked
out into a temp folder and run with its own PYTHONPATH, in the same venv), interleaved, best of
``--repeats``: ``pgmj train --episodes 1`` (wall) and a 4-seed ``pgmj compare`` of ``reinforce:paper``,
150 episodes on cartpole/balance (env steps/s: the steps of its metrics.csv files over its wall time).
``--comparison`` also times the study's MuJoCo–Gym comparison, 7 agents × 2 cart-poles × 50 seeds to the
paper's criterion (`pgmj.study.plan`), through the study's own pool with 2 workers.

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


COMPARE = ("compare", "--task", "cartpole/balance", "--agents", "reinforce:paper", "--seeds", "4", "--episodes", "150",
           "--criterion", "none", "--workers", "2")


def timed_command(argv, pythonpath, folder) -> tuple[float, int]:
    """(wall s, env steps written under `folder`) of ``python -m pgmj.cli ARGV --out FOLDER``, fresh process."""
    import os
    import subprocess

    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pgmj.cli", *argv, "--out", str(folder)], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    return wall, _steps(path.parent for path in Path(folder).rglob("metrics.csv"))


def checkout(revision, root) -> Path:
    """The tree of `revision` (this repository's) in a folder under `root`."""
    import subprocess

    repo = Path(__file__).resolve().parents[1]
    folder = Path(root) / f"pgmj-{revision}"
    folder.mkdir()
    archive = subprocess.run(["git", "-C", str(repo), "archive", revision], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def commands_table(reference, repeats, comparison, print=print) -> list:
    root = Path(tempfile.mkdtemp(prefix="pgmj_commands_"))
    here = Path(__file__).resolve().parents[1]
    trees = {"this checkout": here, reference: checkout(reference, root)}
    rows = []
    print(f"commands timed whole (fresh processes, best of {repeats}), this checkout against {reference}")
    print("| command | this checkout | " + reference + " | ratio |")
    print("|---|---|---|---|")
    for label, argv, rate in (("pgmj train --episodes 1 (wall s)", ("train", "--episodes", "1"), False),
                              ("pgmj compare, 4 seeds reinforce:paper, 150 episodes (env steps/s)", COMPARE, True)):
        best = {}
        for k in range(repeats):
            for name, tree in trees.items():
                folder = root / f"{name.replace(' ', '-')}-{label[:10].replace(' ', '-')}-{k}"
                wall, steps = timed_command(argv, tree, folder)
                value = steps / wall if rate else wall
                best[name] = max(best.get(name, -1), value) if rate else min(best.get(name, float("inf")), value)
                shutil.rmtree(folder, ignore_errors=True)
        ours, theirs = best["this checkout"], best[reference]
        ratio = ours / theirs if rate else theirs / ours  # > 1: this checkout is faster
        rows.append({"command": label, "ours": ours, "reference": theirs, "speed-up": ratio})
        print(f"| {label} | {ours:.1f} | {theirs:.1f} | {ratio:.2f}× faster |", flush=True)
    if comparison:
        rows.append(time_comparison(root, print))
    shutil.rmtree(root, ignore_errors=True)
    return rows


def time_comparison(root, print=print) -> dict:
    """Wall time of the study's comparison jobs (`plan.COMPARISON_TASKS`, the FULL budget's seeds), 2 workers."""
    from pgmj.study import plan
    from pgmj.training import pool

    jobs = [job for job in plan.training_jobs(Path(root) / "comparison", plan.FULL, plan.FULL.seeds)
            if job[0].task in plan.COMPARISON_TASKS]
    start = time.perf_counter()
    results = pool.run_jobs(jobs, "local", 2, None, description="comparison", evaluate_checkpoints=True)
    wall = time.perf_counter() - start
    failed = sum(not r["ok"] for r in results)
    print(f"| the study's MuJoCo–Gym comparison: {len(jobs)} runs (7 agents × 2 cart-poles × "
          f"{plan.FULL.comparison_seeds} seeds, paper criterion), 2 workers | {wall / 60:.1f} min | goal 15 min | "
          f"{failed} failed |", flush=True)
    return {"command": "comparison", "minutes": wall / 60, "runs": len(jobs), "failed": failed}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--commands", action="store_true", help="time whole commands against --reference")
    parser.add_argument("--reference", default="ababf19", help="the git revision the commands are timed against")
    parser.add_argument("--comparison", action="store_true", help="with --commands: time the study's comparison")
    parser.add_argument("--task", default="cartpole/balance")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--agents", default=",".join(AGENTS))
    args = parser.parse_args(argv)
    if args.commands:
        commands_table(args.reference, args.repeats, args.comparison)
        return 0
    throughput_table(args.task, args.seeds, args.episodes, args.repeats, tuple(args.agents.split(",")))
    return 0


if __name__ == "__main__":
    sys.exit(main())
