"""The race's training throughput: `pgmj train --task f1tenth/race --agent ppo:race` against the race's own step.

    python scripts/bench_race_train.py [--steps 20000]

Both in this process, one after the other, on one core (torch and MuJoCo single-threaded, as the loop runs):

| row            | what runs                                                                             |
|----------------|---------------------------------------------------------------------------------------|
| env alone      | the race's step through the training adapter on its train tracks, zero action (the reference) |
| ppo:race       | the training loop with ppo:race's learning (rollouts of 2048, 10 epochs × 32 minibatches) |

Each row gives steps per wall second and per CPU second of this process (the machine may be shared: the CPU
rate is what one idle core would give), and the ratio to the env alone. The issue's goal: one seed, ≈2M steps,
≤ 10 min on 2 cores, so ≥ 3.3k steps/s with the learning.
"""

import argparse
import os
import tempfile
import time

import numpy as np


def timed(run) -> tuple:
    wall, cpu = time.perf_counter(), time.process_time()
    steps = run()
    return steps, time.perf_counter() - wall, time.process_time() - cpu


def race_env():
    from pgmj.tasks import load
    from pgmj.training.adapters import DmEnvironment
    return DmEnvironment(load("f1tenth", "race", task_kwargs={"track": "train", "random": 0}))


def env_alone(env, steps: int) -> int:
    """`steps` steps of the race (built beforehand: its tracks' generation is start-up, not stepping)."""
    from pgmj.training.adapters import episode_seed

    done, episode = 0, 0
    action = np.array([1.0, 0.0])  # gently ahead: episodes of a few hundred steps
    while done < steps:
        env.reset(episode_seed(0, episode))
        last = False
        while not last and done < steps:
            _, _, _, last = env.step(action)
            done += 1
        episode += 1
    return done


def training(steps: int) -> tuple:
    """(steps, wall s, CPU s) of ppo:race's training up to the first episode's end past `steps` (the loop counts
    episodes: the run's budget is set to that episode when it starts), its start-up (the tracks' generation)
    included, its final greedy evaluation left out."""
    import pgmj.training.loop as loop
    from pgmj.training.config import TrainConfig
    from pgmj.training.train_command import race_defaults

    original, clock = loop.SeedRun.end_episode, {}

    def stop_past_steps(self, *args):
        if sum(row[2] for row in self.rows) + self.length >= steps:
            self.config.episodes = self.episode + 1
        original(self, *args)
        clock["steps"] = sum(row[2] for row in self.rows)
        clock["end"] = time.perf_counter(), time.process_time()

    config = TrainConfig(**race_defaults({"task": "f1tenth/race", "agent": "ppo:race", "episodes": 10**6,
                                          "criterion": "none"}))
    loop.SeedRun.end_episode = stop_past_steps
    try:
        with tempfile.TemporaryDirectory() as folder:
            wall, cpu = time.perf_counter(), time.process_time()
            loop.train(config, os.path.join(folder, "run"), progress=False)
    finally:
        loop.SeedRun.end_episode = original
    return clock["steps"], clock["end"][0] - wall, clock["end"][1] - cpu


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    args = parser.parse_args()
    if args.steps < 2048:
        raise SystemExit(f"--steps must be at least one rollout (2048), got {args.steps}")
    import torch

    torch.set_num_threads(1)
    env = race_env()
    rows = [("env alone", *timed(lambda: env_alone(env, args.steps))), ("ppo:race", *training(args.steps))]
    reference = rows[0][1] / rows[0][3]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores\n")
    print("| row | steps | wall s | CPU s | steps/s (wall) | steps/s (CPU) | ratio to env alone (CPU) |")
    print("|---|---|---|---|---|---|---|")
    for name, steps, wall, cpu in rows:
        print(f"| {name} | {steps:,} | {wall:.1f} | {cpu:.1f} | {steps / wall:,.0f} | {steps / cpu:,.0f} |"
              f" {steps / cpu / reference:.2f} |")
    print(f"\ngoal: ≥ 3,300 steps/s with the learning (2M steps in 10 min); ppo:race at "
          f"{rows[1][1] / rows[1][3]:,.0f} per CPU second")


if __name__ == "__main__":
    main()
