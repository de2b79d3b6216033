"""``pgmj tasks``: every task rolled out with a uniformly random policy, as a table.

    pgmj tasks [--episodes 3] [--seed 0] [--task DOMAIN/TASK ...]

| column      | meaning                                                     |
|-------------|-------------------------------------------------------------|
| steps       | mean episode length in control steps                        |
| return      | mean undiscounted return                                    |
| ended by    | how the episodes ended: termination (discount 0) or time limit |
| steps/s     | environment steps per second of the rollout                 |
"""

import collections
import time

import numpy as np
from dm_env import specs

from pgmj import tasks


def random_action(spec, rng):
    """A uniformly random action valid for `spec`."""
    if isinstance(spec, specs.DiscreteArray):
        return int(rng.integers(spec.num_values))
    return rng.uniform(np.broadcast_to(spec.minimum, spec.shape), np.broadcast_to(spec.maximum, spec.shape))


def roll_out(domain, task, episodes=3, seed=0):
    """Mean steps and return of random-policy episodes, and how they ended."""
    env = tasks.load(domain, task, task_kwargs={"random": seed})
    rng = np.random.default_rng(seed)
    spec = env.action_spec()
    lengths, returns, endings = [], [], collections.Counter()
    start = time.perf_counter()
    for _ in range(episodes):
        timestep = env.reset()
        steps, total = 0, 0.0
        while not timestep.last():
            timestep = env.step(random_action(spec, rng))
            steps += 1
            total += timestep.reward
        lengths.append(steps)
        returns.append(total)
        endings["termination" if timestep.discount == 0 else "time limit"] += 1
    elapsed = time.perf_counter() - start
    return {"task": f"{domain}/{task}", "steps": float(np.mean(lengths)), "return": float(np.mean(returns)),
            "ended by": ", ".join(f"{k} {v}" for k, v in sorted(endings.items())),
            "steps/s": sum(lengths) / elapsed}


def add_arguments(parser):
    parser.add_argument("--episodes", type=int, default=3, help="episodes per task (default 3)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--task", action="append", metavar="DOMAIN/TASK",
                        help="only this task (repeatable); default: all of them")


def run(args):
    if args.episodes <= 0:
        raise ValueError(f"--episodes must be a positive integer, got {args.episodes}")
    chosen = [tasks.parse_task(name) for name in args.task] if args.task else tasks.ALL_TASKS
    rows = [roll_out(domain, task, args.episodes, args.seed) for domain, task in chosen]
    print(f"Random policy, {args.episodes} episodes per task, seed {args.seed}\n")
    print("| task                          | steps  | return   | ended by                   | steps/s |")
    print("|-------------------------------|--------|----------|----------------------------|---------|")
    for row in rows:
        print(f"| {row['task']:<29} | {row['steps']:6.1f} | {row['return']:8.2f} | {row['ended by']:<26} |"
              f" {row['steps/s']:7.0f} |")
    return 0
