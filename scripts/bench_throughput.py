"""Benchmark: training throughput against the physics' own limit, and against the code of a reference revision.

    python scripts/bench_throughput.py [--episodes-scale 1.0] [--reference a0e12d3] [--repeats 1] [--comparison]
                                       [--goals train,compare-ppo,compare-reinforce,compare-lane,vector,compare-4]

Each goal of issue 30 is one row, measured in this one run on this machine, this checkout beside the code at
``--reference`` (today's figure: a git revision checked out into a temp folder and run with its own PYTHONPATH in
the same venv), the commands interleaved, in fresh processes, start-up and the final evaluation included:

| goal              | what is timed                                                                  | goal              |
|-------------------|--------------------------------------------------------------------------------|-------------------|
| compare-ppo       | ``pgmj compare`` of 50 seeds of ``ppo`` on cartpole/balance_v0, 300 episodes   | ≥ 0.5× the limit  |
| compare-reinforce | the same of ``reinforce:paper``                                                | ≥ 0.6× the limit  |
| compare-lane      | 20 seeds of ``ppo`` on f1tenth/lane, 60 episodes                               | ≥ 0.5× the limit  |
| vector            | the native vector env against SyncVectorEnv at 64 envs, lane and cart-pole     | ≥ 1.7×            |
| compare-4         | the 4-seed ``pgmj compare`` of ``reinforce:paper``, 150 episodes, cartpole/balance, against ababf19 too | ≥ 3× ababf19 |
| train             | ``pgmj train --episodes 1`` (wall s)                                           | ≤ 3 s             |
| comparison        | (``--comparison``) the study's MuJoCo–Gym comparison, 7 agents × 2 cart-poles × 50 seeds, 2 workers | ≤ 4 min |
| bicycle           | one env of each ``bicycle`` world (lane: ks, st, stl; race: stl) against the MuJoCo car's same task, steps/s | ≥ 1× the MuJoCo car (not an issue-30 goal: the single env's gap it names) |

Every goal gets a row: one not measured in this run (not in ``--goals``, or the comparison without
``--comparison``) says so in place of its figure.

A command's rate is its env steps (its metrics.csv files) over its wall time. The limit is `mujoco.rollout` of the
same batch (the command's seeds, each the task's start state, its first step's controls) for the task's substeps, with as
many threads as this process may use: physics alone, no rules, no policy, no learning. Beside it, the same ratio per
CPU second (the command's and its workers' user + system time, its forkserver's workers adopted and reaped by
this process, `adopt_orphans`; the rollout threads'): on a machine that others load,
the wall ratio follows their load (the limit, measured just before, can move by 2× from row to row at a load of 8 on
2 cores), the CPU ratio much less; the goal is the wall ratio on an idle machine, which the CPU ratio bounds from above
(a command's idle moments, its fsyncs and its single-process start, cost wall time but no CPU). ``--episodes-scale``
shortens the compare rows' episodes (on a machine shared with others, say so: at 60 episodes instead of 300 the
cart-pole's ratios are lower, the start-up and the short first episodes weighing more). Ratios measured in one run
are robust to the machine's load; the rates themselves are not.
"""

import argparse
import csv
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
CORES = len(os.sched_getaffinity(0))
COMPARES = {  # goal -> (task, agent, seeds, episodes, the goal as a ratio to the limit)
    "compare-ppo": ("cartpole/balance_v0", "ppo", 50, 300, 0.5),
    "compare-reinforce": ("cartpole/balance_v0", "reinforce:paper", 50, 300, 0.6),
    "compare-lane": ("f1tenth/lane", "ppo", 20, 60, 0.5),
}
GOALS = ("train", "compare-ppo", "compare-reinforce", "compare-lane", "vector", "compare-4", "bicycle")
BICYCLE_WORLDS = (("lane", "ks"), ("lane", "st"), ("lane", "stl"), ("race", "stl"))


def checkout(revision, root) -> Path:
    """The tree of `revision` (this repository's) in a folder under `root`."""
    folder = Path(root) / f"pgmj-{revision}"
    if not folder.exists():
        folder.mkdir()
        archive = subprocess.run(["git", "-C", str(HERE), "archive", revision], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(folder)], input=archive, check=True)
    return folder


def steps_under(folder) -> int:
    total = 0
    for path in Path(folder).rglob("metrics.csv"):
        with open(path, newline="") as file:
            total += sum(int(row["length"]) for row in csv.DictReader(file))
    return total


def adopt_orphans():
    """Makes this process the reaper of its descendants' orphans (Linux's PR_SET_CHILD_SUBREAPER): a command's
    forkserver (`pgmj.training.pool.pool_context`) outlives it by the half second of its own exit, and its
    workers are its children, not the command's; adopted and waited for (`reap_orphans`), their CPU time counts
    in `children_cpu` as a spawned worker's did. Elsewhere, nothing (the CPU column then misses them)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0)  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        pass


def reap_orphans():
    """Waits for every child this process has left, the adopted ones included."""
    while True:
        try:
            os.waitpid(-1, 0)
        except ChildProcessError:
            return


def children_cpu() -> float:
    """CPU seconds (user + system) of this process's finished children, their children included."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(argv, tree, folder) -> tuple[float, int, float]:
    """(wall s, env steps under `folder`, CPU s) of ``python -m pgmj.cli ARGV --out FOLDER`` with `tree` on the
    path."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    start, cpu = time.perf_counter(), children_cpu()
    subprocess.run([sys.executable, "-m", "pgmj.cli", *argv, "--out", str(folder)], env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tempfile.gettempdir())
    wall = time.perf_counter() - start
    reap_orphans()  # the command's forkserver, exiting after it
    return wall, steps_under(folder), children_cpu() - cpu


def rollout_limit(task: str, batch: int, seconds: float = 2.0) -> tuple[float, float]:
    """Env steps per wall s and per CPU s of `mujoco.rollout` stepping `batch` copies of `task`'s start state by its
    substeps, CORES threads (a control step of every env a call, as the training loop steps them):
    bench_vector's `rollout_ceiling`."""
    from bench_vector import rollout_ceiling

    run, _ = rollout_ceiling(*task.split("/"), batch, CORES)
    return run(seconds)


VECTOR_SNIPPET = """
import sys, time, gymnasium, numpy as np
import pgmj
rates = []
for mode in ("vector_entry_point", "sync"):
    envs = gymnasium.make_vec(sys.argv[1], num_envs=64, vectorization_mode=mode)
    envs.reset(seed=0)
    envs.action_space.seed(0)
    actions = [envs.action_space.sample() for _ in range(64)]
    best = 0.0
    for _ in range(3):
        steps, start, k = 0, time.perf_counter(), 0
        while time.perf_counter() - start < float(sys.argv[2]):
            envs.step(actions[k % 64])
            steps, k = steps + 64, k + 1
        best = max(best, steps / (time.perf_counter() - start))
    rates.append(best)
    envs.close()
print(rates[0], rates[1])
"""


SINGLE_SNIPPET = """
import sys, time, numpy as np
import pgmj
domain, task, model = sys.argv[1], sys.argv[2], sys.argv[3]
env = pgmj.load(domain, task, task_kwargs={"random": 0, **({"model": model} if model != "-" else {})})
spec = env.action_spec()
rng = np.random.default_rng(0)
actions = [int(rng.integers(spec.num_values)) if not spec.shape else rng.uniform(spec.minimum, spec.maximum)
           for _ in range(64)]
env.reset()
for k in range(20):  # compiled and warm
    env.step(actions[k % 64])
best = 0.0
for _ in range(3):
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < float(sys.argv[4]):
        if env.step(actions[steps % 64]).last():
            env.reset()
        steps += 1
    best = max(best, steps / (time.perf_counter() - start))
print(best)
"""


def single_env_rate(domain, task, model, tree, seconds=1.0) -> float:
    """Steps/s of one env of `domain/task` (`model` for a bicycle world, "-" otherwise), random actions."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    return float(subprocess.run([sys.executable, "-c", SINGLE_SNIPPET, domain, task, model, str(seconds)], env=env,
                                check=True, capture_output=True, text=True, cwd=tempfile.gettempdir()).stdout.split()[-1])


def vector_ratio(gym_id, tree, seconds=1.0) -> tuple[float, float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", VECTOR_SNIPPET, gym_id, str(seconds)], env=env, check=True,
                         capture_output=True, text=True, cwd=tempfile.gettempdir()).stdout.split()
    return float(out[0]), float(out[1])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", default="a0e12d3", help="the revision beside this checkout (today's code)")
    parser.add_argument("--episodes-scale", type=float, default=1.0, help="the compare rows' episodes × this")
    parser.add_argument("--repeats", type=int, default=1, help="best of this many, interleaved")
    parser.add_argument("--goals", default=",".join(GOALS))
    parser.add_argument("--comparison", action="store_true", help="also time the study's MuJoCo–Gym comparison")
    args = parser.parse_args(argv)
    goals = args.goals.split(",")
    unknown = [g for g in goals if g not in GOALS]
    if unknown or not 0 < args.episodes_scale <= 1:
        parser.error(f"unknown goals {unknown}" if unknown else "--episodes-scale must be in (0, 1]")
    adopt_orphans()
    root = Path(tempfile.mkdtemp(prefix="pgmj_throughput_"))
    trees = {"this checkout": HERE, args.reference: checkout(args.reference, root)}
    if "compare-4" in goals and args.reference != "ababf19":
        trees["ababf19"] = checkout("ababf19", root)
    names = list(trees)
    print(f"{CORES} cores; commands in fresh processes, best of {args.repeats}, interleaved; "
          f"compare rows at {args.episodes_scale:g}× their episodes; load average {os.getloadavg()[0]:.1f}")
    print("| goal | " + " | ".join(names) + " | goal |")
    print("|---|" + "---|" * len(names) + "---|")

    def best_of(measure, better=max):
        values = {}
        for _ in range(args.repeats):
            for name in names:
                value = measure(name, trees[name])
                if value is not None:
                    values[name] = better(values.get(name, value), value)
        return values

    def row(label, values, goal, fmt):
        cells = [fmt(values[name]) if name in values else "—" for name in names]
        print(f"| {label} | " + " | ".join(cells) + f" | {goal} |", flush=True)

    def not_run(label, goal, why="not in --goals"):
        print(f"| {label} | " + " | ".join(f"— ({why})" for _ in names) + f" | {goal} |", flush=True)

    if "train" not in goals:
        not_run("`pgmj train --episodes 1` (wall s)", "≤ 3 s")
    for goal in (g for g in COMPARES if g not in goals):
        task, agent, seeds, episodes, target = COMPARES[goal]
        not_run(f"{seeds} seeds of `{agent}` on {task}, {episodes} episodes ÷ the limit", f"≥ {target}×")
    if "vector" not in goals:
        not_run("the lane's and the cart-pole's vector env ÷ SyncVectorEnv, 64 envs", "≥ 1.7×")
    if "compare-4" not in goals:
        not_run("4-seed `pgmj compare` of reinforce:paper, 150 episodes, cartpole/balance (× ababf19)", "≥ 3× ababf19")
    if not args.comparison:
        not_run("the study's MuJoCo–Gym comparison, 7 × 2 × 50 runs, 2 workers (min)", "≤ 4 min",
                "--comparison: about 4–10 min a tree")
    if "train" in goals:
        def train(name, tree):
            folder = root / f"train-{len(list(root.iterdir()))}"
            wall, _, _ = timed(("train", "--episodes", "1", "--no-progress"), tree, folder)
            shutil.rmtree(folder, ignore_errors=True)
            return wall
        row("`pgmj train --episodes 1` (wall s)", best_of(train, min), "≤ 3 s", lambda v: f"{v:.2f} s")
    for goal in (g for g in goals if g in COMPARES):
        task, agent, seeds, episodes, target = COMPARES[goal]
        episodes = max(1, round(episodes * args.episodes_scale))
        argv = ("compare", "--task", task, "--agents", agent, "--seeds", str(seeds), "--episodes", str(episodes),
                "--criterion", "none", "--workers", str(CORES))

        def compare(name, tree):
            if name == "ababf19":
                return None
            folder = root / f"{goal}-{len(list(root.iterdir()))}"
            limit, cpu_limit = rollout_limit(task, seeds)
            wall, steps, cpu = timed(argv, tree, folder)
            shutil.rmtree(folder, ignore_errors=True)
            return steps / wall / limit, steps / wall, limit, steps / cpu / cpu_limit
        values = best_of(compare)
        row(f"{seeds} seeds of `{agent}` on {task}, {episodes} episodes: env steps/s of the command "
            f"÷ `mujoco.rollout` of the batch, {CORES} threads (wall; per CPU second beside it)", values,
            f"≥ {target}×", lambda v: f"{v[0]:.2f}× ({v[1] / 1e3:.1f}k / {v[2] / 1e3:.1f}k); CPU {v[3]:.2f}×")
    if "vector" in goals:
        for gym_id in ("pgmj/F1TenthLane-v0", "pgmj/CartPole-v1"):
            def vector(name, tree):
                if name == "ababf19":
                    return None
                native, sync = vector_ratio(gym_id, tree)
                return native / sync, native, sync
            row(f"{gym_id} vector env ÷ SyncVectorEnv, 64 envs", best_of(vector), "≥ 1.7×",
                lambda v: f"{v[0]:.2f}× ({v[1] / 1e3:.1f}k / {v[2] / 1e3:.1f}k)")
    if "compare-4" in goals:
        argv = ("compare", "--task", "cartpole/balance", "--agents", "reinforce:paper", "--seeds", "4",
                "--episodes", "150", "--criterion", "none", "--workers", str(CORES))

        def compare4(name, tree):
            folder = root / f"compare4-{len(list(root.iterdir()))}"
            wall, steps, _ = timed(argv, tree, folder)
            shutil.rmtree(folder, ignore_errors=True)
            return steps / wall
        values = best_of(compare4)
        if "ababf19" in values:
            values = {name: (value, value / values["ababf19"]) for name, value in values.items()}
            row("4-seed `pgmj compare` of reinforce:paper, 150 episodes, cartpole/balance: env steps/s (× ababf19)",
                values, "≥ 3× ababf19", lambda v: f"{v[0] / 1e3:.1f}k ({v[1]:.2f}×)")
    if "bicycle" in goals:
        for task, model in BICYCLE_WORLDS:
            def bicycle(name, tree):
                if name == "ababf19":
                    return None
                world, car = single_env_rate("bicycle", task, model, tree), single_env_rate("f1tenth", task, "-", tree)
                return world / car, world, car
            row(f"one bicycle/{task} env, model {model} ÷ one f1tenth/{task} env (steps/s)", best_of(bicycle),
                "≥ 1× (the MuJoCo car's)", lambda v: f"{v[0]:.2f}× ({v[1]:.0f} / {v[2]:.0f})")
    if args.comparison:
        def comparison(name, tree):
            if name == "ababf19":
                return None
            env = {**os.environ, "PYTHONPATH": str(tree)}
            code = ("import sys, time; from pathlib import Path; from pgmj.study import plan; "
                    "from pgmj.training import pool; "
                    "jobs = [j for j in plan.training_jobs(Path(sys.argv[1]), plan.FULL, plan.FULL.seeds) "
                    "if j[0].task in plan.COMPARISON_TASKS]; t = time.perf_counter(); "
                    "pool.run_jobs(jobs, 'local', 2, None, description=None, evaluate_checkpoints=True, "
                    "progress=False, report=lambda r: None); print(time.perf_counter() - t)")
            folder = root / f"comparison-{len(list(root.iterdir()))}"  # a fresh one each time: never a resumed run
            out = subprocess.run([sys.executable, "-c", code, str(folder)],
                                 env=env, check=True, capture_output=True, text=True, cwd=tempfile.gettempdir())
            return float(out.stdout.split()[-1]) / 60
        row("the study's MuJoCo–Gym comparison, 7 × 2 × 50 runs, 2 workers (min)", best_of(comparison, min),
            "≤ 4 min", lambda v: f"{v:.1f} min")
    shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
