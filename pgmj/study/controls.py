"""The transfer's controls: what simple rules score on the lane, beside what the cart-pole policies score.

The rules are `pgmj.drivers.lane`'s (random, constant left / right, sign(e_ψ), sign(e_ψ + k·ė_ψ)), k tuned per
speed on the `TRAINING_LANES`.

The gain k is chosen from `K_GRID` on two lanes that are not the one evaluated (`TRAINING_LANES`: the default
loop's pinch 0.35 is held out), so the rule is judged on a lane it was not tuned on. An episode keeps the
lane when its return is at least `pgmj.study.transfer.KEEP_LANE` (475 of 500); the outcome is the count
of episodes that did, with a Wilson 95% CI (`pgmj.training.stats.wilson_ci`).
"""

import numpy as np

from pgmj.drivers.lane import K_GRID, RULES, rule
from pgmj.drivers.lane import tune_k as best_k
from pgmj.study.transfer import KEEP_LANE, ZERO_SHOT

POLICIES = RULES  # the rules of `pgmj.drivers.lane`, each scored here
TRAINING_LANES = ({"track_pinch": 0.25}, {"track_pinch": 0.45})  # the evaluated lane's 0.35 held out
TUNING_SEED, EVALUATION_SEED = 500, 2000  # the episodes' start states: neither the training nor the zero-shot's


def returns(act, speed, episodes, seed, **lane_kwargs) -> list[float]:
    """The returns of `episodes` episodes of ``f1tenth/lane`` at `speed`, acting by `act(state)`."""
    from pgmj.tasks import load

    env = load("f1tenth", "lane", task_kwargs={"speed": speed, "random": seed, **lane_kwargs})
    out = []
    for _ in range(episodes):
        timestep, total = env.reset(), 0.0
        while not timestep.last():
            timestep = env.step(act(timestep.observation["state"]))
            total += timestep.reward
        out.append(total)
    return out


def tune_k(speed, episodes) -> float:
    """The k of `K_GRID` with the highest mean return over the `TRAINING_LANES` (`pgmj.drivers.lane.tune_k`)."""
    return best_k(lambda k: np.mean([r for lane in TRAINING_LANES
                                     for r in returns(rule("sign(e_ψ + k·ė_ψ)", k), speed, episodes, TUNING_SEED,
                                                      **lane)]), K_GRID)


def measure(episodes: int, tuning_episodes: int) -> list[dict]:
    """Each control at each zero-shot speed (`transfer.ZERO_SHOT`) on the default lane: its returns, the episodes
    that kept the lane, and the k it was tuned to."""
    rows = []
    for speed, _ in ZERO_SHOT:
        k = tune_k(speed, tuning_episodes)
        for name in POLICIES:
            got = returns(rule(name, k, seed=EVALUATION_SEED), speed, episodes, EVALUATION_SEED)
            rows.append({"policy": name, "speed": speed, "k": k if name == "sign(e_ψ + k·ė_ψ)" else None,
                         "returns": got, "kept": int(sum(r >= KEEP_LANE for r in got)), "episodes": episodes})
    return rows
