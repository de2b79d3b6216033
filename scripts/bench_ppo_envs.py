"""ppo:race's training throughput at N envs a seed: `pgmj train --task f1tenth/race --agent ppo:race --envs N`.

    python scripts/bench_ppo_envs.py [--seconds 40] [--envs 1 4 8] [--steps STEPS]

All rows in this process, one after the other, seed 0, each trained for about `--seconds` of wall time (or, with
`--steps`, that many env steps), to the first episode's end past it, torch single-threaded as the loop runs it,
its start-up (the tracks) included and its final greedy evaluation left out. For each N two rows:

| row               | rollout                                                                              |
|-------------------|--------------------------------------------------------------------------------------|
| N envs, 2048 each | the preset as it is: `rollout_steps` is steps an env, so a rollout of N·2048 steps    |
| N envs, 2048 in all | `rollout_steps` = `update_every` = 2048/N: CleanRL's batch of 2048 (num_envs·num_steps) |

(at N = 1 they are one row). steps: every env step taken (each reaches an update in its round), with the
agent's own count of the steps it learnt from beside it. The ratio is to N = 1 in the same process, per CPU
second (the machine may be shared: the CPU rate is what one idle core would give). With `--steps`, each row also
gives its last 50 races: the share finished and the mean return (one seed: an indication, not a verdict).
"""

import argparse
import csv
import os
import tempfile
import time

RACE_BATCH = 2048  # ppo:race's rollout_steps (and update_every) at one env


def training(envs: int, hyper_parameters: dict, seconds: float | None, steps: int | None) -> tuple:
    """(steps taken, steps learnt from, wall s, CPU s, metrics rows) of ppo:race at `envs` envs, to the first
    episode's end past `seconds` of wall time, or past `steps` steps taken."""
    import pgmj.training.loop as loop
    from pgmj.agents.ppo import PPO
    from pgmj.training.config import TrainConfig
    from pgmj.training.train_command import race_defaults

    original_end, original_update, clock = loop.SeedRun.end_episode, PPO.update, {"taken": 0}

    def update(self, batch):
        clock["taken"] += int(batch.lengths.sum())
        return original_update(self, batch)

    def stop_past_budget(self, *args):
        if (clock["taken"] >= steps) if steps else (time.perf_counter() - clock["wall"] >= seconds):
            self.config.episodes = self.episode + 1
        original_end(self, *args)
        clock["steps"], clock["learnt"] = clock["taken"], float(self.agent.env_steps)
        clock["end"] = time.perf_counter(), time.process_time()

    config = TrainConfig(**race_defaults({"task": "f1tenth/race", "agent": "ppo:race", "episodes": 10**6,
                                          "criterion": "none", "envs": envs, "hyper_parameters": hyper_parameters}))
    loop.SeedRun.end_episode, PPO.update = stop_past_budget, update
    try:
        with tempfile.TemporaryDirectory() as folder:
            clock["wall"], cpu = time.perf_counter(), time.process_time()
            loop.train(config, os.path.join(folder, "run"), progress=False)
            with open(os.path.join(folder, "run", "metrics.csv"), newline="") as file:
                rows = list(csv.DictReader(file))
    finally:
        loop.SeedRun.end_episode, PPO.update = original_end, original_update
    return clock["steps"], clock["learnt"], clock["end"][0] - clock["wall"], clock["end"][1] - cpu, rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=40.0)
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 4, 8])
    parser.add_argument("--steps", type=int, default=None, help="train each row to this many env steps instead")
    args = parser.parse_args()
    if any(n < 1 or RACE_BATCH % n or RACE_BATCH // n < 32 for n in args.envs):
        raise SystemExit(f"--envs must divide {RACE_BATCH} into rollouts of at least 32 steps (the preset's "
                         f"minibatches), got {args.envs}")
    if args.steps is not None and args.steps < RACE_BATCH:
        raise SystemExit(f"--steps must be at least one rollout ({RACE_BATCH}), got {args.steps}")
    import torch

    torch.set_num_threads(1)
    rows = []
    for n in sorted(set(args.envs) | {1}):
        rows.append((f"{n} env{'s' if n > 1 else ''}, {RACE_BATCH} each", n * RACE_BATCH,
                     *training(n, {}, args.seconds, args.steps)))
        if n > 1:
            per_env = {"rollout_steps": RACE_BATCH // n, "update_every": RACE_BATCH // n}
            rows.append((f"{n} envs, {RACE_BATCH} in all", RACE_BATCH, *training(n, per_env, args.seconds, args.steps)))
    reference = rows[0][2] / rows[0][5]
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores\n")
    learning = " finished (last 50) | return (last 50) |" if args.steps else ""
    print("| row | rollout (steps) | steps taken | steps learnt from | wall s | CPU s | steps/s (wall) | "
          f"steps/s (CPU) | ratio to 1 env (CPU) |{learning}")
    print("|---|---|---|---|---|---|---|---|---|" + ("---|---|" if args.steps else ""))
    for name, batch, steps, learnt, wall, cpu, metrics in rows:
        last = metrics[-50:]
        races = (f" {sum(float(r['finished']) for r in last) / len(last):.2f} |"
                 f" {sum(float(r['return']) for r in last) / len(last):.1f} |") if args.steps else ""
        print(f"| {name} | {batch:,} | {steps:,} | {learnt:,.0f} | {wall:.1f} | {cpu:.1f} | {steps / wall:,.0f} | "
              f"{steps / cpu:,.0f} | {steps / cpu / reference:.2f} |{races}")


if __name__ == "__main__":
    main()
