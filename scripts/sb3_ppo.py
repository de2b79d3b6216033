"""Stable-Baselines3's PPO on a pgmj id: pgmj used as any Gymnasium environment is.

    pip install stable-baselines3
    python scripts/sb3_ppo.py --env pgmj/CartPole-v1 --timesteps 100000 --out runs/sb3_ppo.zip

Trains SB3's PPO with its defaults on ``--num-envs`` vectorised copies of the
id (``gymnasium.make_vec``-equivalent ``make_vec_env``), saves the model, then
prints the mean return of ``--eval-episodes`` deterministic episodes. Any
pgmj id works: ``pgmj/F1TenthLane-v0`` (discrete), ``pgmj/CartPoleContinuous-v1``.
"""

import argparse
import sys

import gymnasium
import numpy as np

import pgmj  # noqa: F401  (registers the ids)


def greedy_returns(model, env_id: str, episodes: int) -> list:
    """The returns of `episodes` greedy episodes of an SB3 `model` on `env_id`, from held-out reset seeds 10000, ..."""
    env = gymnasium.make(env_id)
    returns = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=10_000 + episode)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return returns


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="pgmj/CartPole-v1", help="a Gymnasium id (pgmj/...)")
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--num-envs", type=int, default=4)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/sb3_ppo.zip", help="where to save the model")
    args = parser.parse_args(argv)
    if args.env not in gymnasium.registry:
        parser.error(f"unknown id {args.env!r}; pgmj's ids: {', '.join(sorted(pgmj.tasks.gym_ids.GYM_IDS))}")
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.env_util import make_vec_env
    except ImportError:
        print("sb3_ppo: stable-baselines3 is not installed (pip install stable-baselines3)", file=sys.stderr)
        return 2

    envs = make_vec_env(args.env, n_envs=args.num_envs, seed=args.seed)
    model = PPO("MultiInputPolicy" if isinstance(envs.observation_space, gymnasium.spaces.Dict) else "MlpPolicy",
                envs, seed=args.seed, verbose=0, device="cpu")
    model.learn(total_timesteps=args.timesteps)
    model.save(args.out)

    returns = greedy_returns(model, args.env, args.eval_episodes)
    print(f"{args.env}: PPO, {args.timesteps} steps, seed {args.seed}; mean return over {args.eval_episodes} "
          f"greedy episodes: {np.mean(returns):.1f} (min {np.min(returns):.0f}, max {np.max(returns):.0f})")
    print(f"saved {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
