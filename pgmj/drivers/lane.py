"""The lane's drivers: a linear state feedback (`LaneKeeper`) and the sign rules the transfer's controls use, with
the one search for the rules' gain k (`tune_k`).

| rule                   | action (``f1tenth/lane``: 0 steers full left, 1 full right)                        |
|------------------------|-------------------------------------------------------------------------------------|
| random                 | 0 or 1 with probability ½ each                                                      |
| constant left / right  | always 0 / always 1                                                                 |
| sign(e_ψ)              | 1 when e_ψ > 0 (heading left of the lane: steer right)                              |
| sign(e_ψ + k·ė_ψ)      | the same with the heading error's rate                                              |
"""

import numpy as np

RULES = ("random", "constant left", "constant right", "sign(e_ψ)", "sign(e_ψ + k·ė_ψ)")
K_GRID = (0.0, 0.05, 0.1, 0.2, 0.4)  # s: the gains `tune_k` tries


class LaneKeeper:
    """A linear state feedback on the lane state (e_y, ė_y, e_ψ, ė_ψ): steer right when it is positive.

    With `pgmj.tasks.f1tenth`'s conventions a positive lane state means left of
    the lane or turning left; discrete action 1 steers right, and the
    continuous φ is −gain·state, clipped to the steering limit.
    """

    def __init__(self, action_spec, gain=(2.0, 0.6, 2.5, 0.3)):
        from pgmj.tasks.f1tenth import CAR
        self.gain = np.asarray(gain)
        self.discrete = hasattr(action_spec, "num_values")
        self.steer_max = CAR.steer_max

    def act(self, observation, greedy=True):
        u = float(self.gain @ observation["state"])
        if self.discrete:
            return 1 if u > 0 else 0
        return np.array([np.clip(-u, -self.steer_max, self.steer_max)])



def rule(name, k=0.0, seed=0):
    """``act(state)`` of a rule on the lane state (e_y, ė_y, e_ψ, ė_ψ): the action index."""
    rng = np.random.default_rng(seed)
    rules = {"random": lambda state: int(rng.integers(2)),
             "constant left": lambda state: 0,
             "constant right": lambda state: 1,
             "sign(e_ψ)": lambda state: int(state[2] > 0),
             "sign(e_ψ + k·ė_ψ)": lambda state: int(state[2] + k * state[3] > 0)}
    if name not in rules:
        raise ValueError(f"unknown control {name!r}; valid: {', '.join(rules)}")
    return rules[name]


def tune_k(score, grid=K_GRID) -> float:
    """The k of `grid` with the highest ``score(k)`` (the first on a tie)."""
    scores = [score(k) for k in grid]
    return grid[int(np.argmax(scores))]
