"""Returns and advantages, the targets every agent learns from (one home for each formula).

    G_t = r_{t+1} + γ G_{t+1},  G_T = bootstrap                       (discounted_returns)
    A_t = Σ_k (γλ)^k δ_{t+k},   δ_t = r_{t+1} + γ V(s_{t+1}) − V(s_t)  (gae_advantages)

Both are one discounted cumulative sum, `discounted_cumsum`: the float64 recurrence
y_t = x_t + c·y_{t+1}, vectorised over seeds (rows) and looping over the steps. It gives the
bits of ``scipy.signal.lfilter([1], [1, −c], x[::-1])[::-1]`` (tests/test_agents.py checks it),
without scipy's 1.7 s import. The results come back in the rewards' dtype.
"""

import numpy as np
import torch

FLOAT32_EPS = float(np.finfo(np.float32).eps)  # the Keras example's eps: np.finfo(np.float32).eps


def discounted_cumsum(values, discount: float, initial=0.0) -> np.ndarray:
    """y_t = x_t + discount · y_{t+1} along the last axis, with y_T = initial (a number, or one a row), in float64.

    Rows are independent: a row's result does not depend on the others (padding a row with zeros after its
    end leaves it unchanged when `initial` is 0)."""
    values = np.asarray(values, dtype=np.float64)
    out = np.empty_like(values)
    if values.shape[-1] == 0:
        return out
    running = np.asarray(initial, dtype=np.float64)
    running = discount * running  # lfilter's initial state zi = [discount · initial]
    for t in range(values.shape[-1] - 1, -1, -1):
        running = values[..., t] + running
        out[..., t] = running
        running = discount * running
    return out


def _dtype(values):
    return values.dtype if isinstance(values, torch.Tensor) else torch.float32


def _numpy(rewards):
    return rewards.detach().numpy() if isinstance(rewards, torch.Tensor) else np.asarray(rewards, dtype=np.float32)


def discounted_returns(rewards, gamma: float, bootstrap: float = 0.0) -> torch.Tensor:
    """G_t = r_{t+1} + γ G_{t+1}, with G_T = bootstrap (0 for Monte-Carlo returns)."""
    return torch.from_numpy(discounted_cumsum(_numpy(rewards), gamma, bootstrap)).to(_dtype(rewards))


def normalised_returns(rewards, gamma: float) -> torch.Tensor:
    """(G − mean G) / (std G + ε), population std, ε = float32 eps, computed in float64 as numpy does in the
    Keras example; a one-step episode gives 0."""
    returns = discounted_cumsum(_numpy(rewards), gamma)
    return torch.from_numpy((returns - np.mean(returns)) / (np.std(returns) + FLOAT32_EPS)).to(_dtype(rewards))


def monte_carlo_targets(rewards, gamma: float, normalise: bool) -> torch.Tensor:
    """The Monte-Carlo targets of every Monte-Carlo agent: G_t, normalised per episode if asked."""
    return normalised_returns(rewards, gamma) if normalise else discounted_returns(rewards, gamma)


def gae_advantages(rewards: torch.Tensor, values: torch.Tensor, bootstrap_value: float,
                   gamma: float, lam: float) -> torch.Tensor:
    """A_t = Σ_k (γλ)^k δ_{t+k}, δ_t = r_{t+1} + γ V(s_{t+1}) − V(s_t); V(s_T) = bootstrap_value."""
    next_values = torch.cat([values[1:], torch.tensor([bootstrap_value], dtype=values.dtype)])
    deltas = rewards + gamma * next_values - values
    return torch.from_numpy(discounted_cumsum(deltas.numpy(), gamma * lam)).to(values.dtype)


def normalise(values: torch.Tensor, eps: float = FLOAT32_EPS) -> torch.Tensor:
    """(x − mean) / (std + eps) with the population std (advantage normalisation)."""
    if len(values) < 2:
        return values - values.mean()
    return (values - values.mean()) / (values.std(unbiased=False) + eps)
