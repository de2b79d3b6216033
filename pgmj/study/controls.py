"""The transfer's controls: what simple rules score on the lane, beside what the cart-pole policies score.

| policy                 | action (``f1tenth/lane``: 0 steers full left, 1 full right)                        |
|------------------------|-------------------------------------------------------------------------------------|
| random                 | 0 or 1 with probability ½ each                                                      |
| constant left / right  | always 0 / always 1                                                                 |
| sign(e_ψ)              | 1 when e_ψ > 0 (heading left of the lane: steer right)                              |
| sign(e_ψ + k·ė_ψ)      | the same with the heading error's rate, k tuned per speed on the `TRAINING_LANES`   |

The gain k is chosen from `K_GRID` on two lanes that are not the one evaluated (`TRAINING_LANES`: the default
loop's pinch 0.35 is held out), so the rule is judged on a lane it was not tuned on. An episode keeps the
lane when its return is at least `pgmj.study.transfer.KEEP_LANE` (475 of 500); the outcome is the count
of episodes that did, with a Wilson 95% CI (`pgmj.training.stats.wilson_ci`).
"""

import numpy as np

from pgmj.study.transfer import KEEP_LANE, ZERO_SHOT

POLICIES = ("random", "constant left", "constant right", "sign(e_ψ)", "sign(e_ψ + k·ė_ψ)")
K_GRID = (0.0, 0.05, 0.1, 0.2, 0.4)  # s
TRAINING_LANES = ({"track_pinch": 0.25}, {"track_pinch": 0.45})  # the evaluated lane's 0.35 held out
TUNING_SEED, EVALUATION_SEED = 500, 2000  # the episodes' start states: neither the training nor the zero-shot's


def rule(name, k=0.0, seed=0):
    """``act(state)`` of a control on the lane state (e_y, ė_y, e_ψ, ė_ψ)."""
    rng = np.random.default_rng(seed)
    rules = {"random": lambda state: int(rng.integers(2)),
             "constant left": lambda state: 0,
             "constant right": lambda state: 1,
             "sign(e_ψ)": lambda state: int(state[2] > 0),
             "sign(e_ψ + k·ė_ψ)": lambda state: int(state[2] + k * state[3] > 0)}
    if name not in rules:
        raise ValueError(f"unknown control {name!r}; valid: {', '.join(rules)}")
    return rules[name]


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
    """The k of `K_GRID` with the highest mean return over the `TRAINING_LANES` (the first on a tie)."""
    scores = [np.mean([r for lane in TRAINING_LANES
                       for r in returns(rule("sign(e_ψ + k·ė_ψ)", k), speed, episodes, TUNING_SEED, **lane)])
              for k in K_GRID]
    return K_GRID[int(np.argmax(scores))]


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
