"""Environment step rate: pgmj's cart-pole against dm_control's suite, Gymnasium and raw mujoco.

    python scripts/bench_env.py [--steps 50000] [--repeats 3]

Every row is measured in this process, on the same random action sequence,
with episode resets counted. The ratio column is against dm_control's suite
``cartpole/balance``; the goal is pgmj ≥ 3×. Best of --repeats runs.
"""

import argparse
import time

import pgmj.tasks.base  # noqa: F401  (first: it prepares the headless GL backend before dm_control is imported)

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from dm_control import suite  # noqa: E402

from pgmj.tasks.models import model_path  # noqa: E402


def _rate(step_once, reset, steps, repeats):
    best = 0.0
    for _ in range(repeats):
        reset()
        start = time.perf_counter()
        for i in range(steps):
            step_once(i)
        best = max(best, steps / (time.perf_counter() - start))
    return best


def dm_rate(env, actions, steps, repeats):
    def step_once(i):
        if env.step(actions[i]).last():
            env.reset()
    return _rate(step_once, env.reset, steps, repeats)


def gym_rate(env, actions, steps, repeats):
    def step_once(i):
        _, _, terminated, truncated, _ = env.step(actions[i])
        if terminated or truncated:
            env.reset()
    return _rate(step_once, lambda: env.reset(seed=0), steps, repeats)


def raw_mujoco_rate(steps, repeats, substeps):
    model = mujoco.MjModel.from_xml_path(str(model_path("cartpole.xml")))
    data = mujoco.MjData(model)
    ctrl = np.where(np.random.default_rng(0).random(steps) < 0.5, -10.0, 10.0)

    def step_once(i):
        data.ctrl[0] = ctrl[i]
        mujoco.mj_step(model, data, substeps)
    return _rate(step_once, lambda: mujoco.mj_resetData(model, data), steps, repeats)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    discrete = rng.integers(0, 2, size=args.steps)
    dm_actions = rng.uniform(-1, 1, size=(args.steps, 1))  # the suite's cart-pole takes [-1, 1]

    env = pgmj.load("cartpole", "balance", task_kwargs={"random": 0})
    substeps = env._n_sub_steps
    rows = [
        ("dm_control suite cartpole/balance (reference)",
         dm_rate(suite.load("cartpole", "balance", task_kwargs={"random": 0}), dm_actions, args.steps,
                 args.repeats)),
        ("pgmj cartpole/balance (dm_env)", dm_rate(env, discrete, args.steps, args.repeats)),
        ("pgmj/CartPole-v1 (Gymnasium via Shimmy)",
         gym_rate(gymnasium.make("pgmj/CartPole-v1"), discrete, args.steps, args.repeats)),
        ("Gymnasium CartPole-v1 (analytic)", gym_rate(gymnasium.make("CartPole-v1"), discrete, args.steps,
                                                      args.repeats)),
        (f"raw mujoco.mj_step x{substeps} on models/cartpole.xml", raw_mujoco_rate(args.steps, args.repeats,
                                                                                  substeps)),
    ]
    reference = rows[0][1]
    print(f"{args.steps} control steps, best of {args.repeats}; ratio against dm_control's suite\n")
    print(f"| {'environment':<50} | {'steps/s':>9} | {'ratio':>6} |")
    print(f"|{'-' * 52}|{'-' * 11}|{'-' * 8}|")
    for name, rate in rows:
        print(f"| {name:<50} | {rate:9.0f} | {rate / reference:5.2f}x |")


if __name__ == "__main__":
    main()
