"""Stable-Baselines3's PPO on a Box id's raw bounds against its [-1, 1] variant (`pgmj.tasks.gym_ids.NORMALIZED_IDS`).

    python scripts/bench_normalized_actions.py --env pgmj/CartPoleContinuous-v1 --timesteps 50000 --seeds 3

SB3's defaults (MlpPolicy, a Gaussian of initial std 1, actions clipped to the space), ``make_vec_env`` with
4 envs, the same seeds on both arms; each final policy is then run greedily for 10 episodes from starts no
training episode used. Prints one row a seed and the mean of each arm, the normalised arm's ratio to the raw.
"""

import argparse
import sys
import time

import numpy as np

import pgmj  # noqa: F401  (registers the ids)
from pgmj.tasks.gym_ids import NORMALIZED_IDS
from sb3_ppo import greedy_returns  # scripts/ is on sys.path when run as python scripts/...


def train(env_id: str, seed: int, timesteps: int, episodes: int) -> tuple:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    start = time.perf_counter()
    envs = make_vec_env(env_id, n_envs=4, seed=seed)
    model = PPO("MlpPolicy", envs, seed=seed, verbose=0, device="cpu")
    model.learn(total_timesteps=timesteps)
    return float(np.mean(greedy_returns(model, env_id, episodes))), time.perf_counter() - start


def main(argv=None) -> int:
    raw_ids = {raw: normalized for normalized, raw in NORMALIZED_IDS.items()}
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pgmj/CartPoleContinuous-v1", choices=sorted(raw_ids))
    parser.add_argument("--timesteps", type=int, default=50_000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=10)
    args = parser.parse_args(argv)
    arms = {"raw bounds": args.env, "[-1, 1]": raw_ids[args.env]}
    print(f"SB3 PPO (defaults, 4 envs), {args.timesteps} steps a run; greedy mean return over "
          f"{args.eval_episodes} held-out starts")
    print(f"| seed | {' | '.join(f'{arm} ({env_id})' for arm, env_id in arms.items())} |")
    print("|---|" + "---|" * len(arms))
    results = {arm: [] for arm in arms}
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        row = []
        for arm, env_id in arms.items():
            mean, seconds = train(env_id, seed, args.timesteps, args.eval_episodes)
            results[arm].append(mean)
            row.append(f"{mean:.1f} ({seconds:.0f} s)")
        print(f"| {seed} | {' | '.join(row)} |", flush=True)
    means = {arm: float(np.mean(values)) for arm, values in results.items()}
    raw, normalized = means["raw bounds"], means["[-1, 1]"]
    ratio = normalized / raw if raw else float("nan")
    print(f"| mean | {raw:.1f} | {normalized:.1f} (ratio {ratio:.2f}) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
