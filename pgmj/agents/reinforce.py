"""Monte-Carlo policy gradient (REINFORCE, Williams 1992), done right.

The paper's pseudo-code, with its two defects fixed (actions are sampled, and
the score function is that of the action taken):

    for each episode τ = (s_0, a_0, r_1, ..., s_{T-1}, a_{T-1}, r_T) with a_t ~ π_θ(·|s_t):
        G_t = Σ_{k≥t} γ^{k−t} r_{k+1}                      (discounted_returns)
        optionally G_t ← (G_t − mean G) / std G             (normalise_returns)
        b_t = 0 | running average of returns | V_φ(s_t)    (baseline)
        θ ← θ + α Σ_t (G_t − b_t) ∇_θ log π_θ(a_t|s_t) + β ∇_θ H[π_θ(·|s_t)]
        φ ← φ − α_V ∇_φ Σ_t (G_t − V_φ(s_t))²              (baseline "value" only)

One update per episode; the episode's log-probabilities come from one batched
forward pass at update time (acting uses a no-grad forward per step).
"""

import numpy as np
import scipy.signal
import torch
from torch import nn

from pgmj.agents.policies import ACTIVATIONS, Batch, make_head, mlp, normalise, reduce


def discounted_cumsum(values, discount: float, initial: float = 0.0) -> np.ndarray:
    """y_t = x_t + discount · y_{t+1}, with y_T = initial, in float64 (one pass of `scipy.signal.lfilter`)."""
    values = np.asarray(values, dtype=np.float64)
    if len(values) == 0:
        return values
    reversed_sum, _ = scipy.signal.lfilter([1.0], [1.0, -discount], values[::-1], zi=[discount * initial])
    return reversed_sum[::-1]


def discounted_returns(rewards, gamma: float, bootstrap: float = 0.0) -> torch.Tensor:
    """G_t = r_{t+1} + γ G_{t+1}, with G_T = bootstrap (0 for Monte-Carlo returns)."""
    rewards = np.asarray(rewards, dtype=np.float32)
    return torch.from_numpy(discounted_cumsum(rewards, gamma, bootstrap).astype(np.float32))


def episode_returns(rewards, config) -> torch.Tensor:
    """The Monte-Carlo targets of every Monte-Carlo agent: G_t, normalised per episode if configured."""
    returns = discounted_returns(rewards, config.gamma)
    return normalise(returns) if config.normalise_returns else returns


class Reinforce(nn.Module):
    """A softmax (or Gaussian) MLP policy trained by Monte-Carlo policy gradient."""

    name = "reinforce"
    LOSS_NAMES = ("policy_loss", "value_loss", "entropy")

    def __init__(self, config, observation_size: int, action_spec):
        super().__init__()
        self.config = config
        self.update_every = 0  # Monte-Carlo: update at the end of each episode only
        activation = ACTIVATIONS[config.activation]
        self.trunk = mlp(observation_size, config.hidden, config.layers, activation)
        self.head = make_head(config.hidden, action_spec)
        groups = [{"params": list(self.trunk.parameters()) + list(self.head.parameters()), "lr": config.lr}]
        if config.baseline == "value":
            self.critic = nn.Sequential(mlp(observation_size, config.hidden, config.layers, activation),
                                        nn.Linear(config.hidden, 1))
            groups.append({"params": list(self.critic.parameters()), "lr": config.critic_lr})
        self.register_buffer("running_baseline", torch.zeros(()))
        self.optimizer = torch.optim.Adam(groups)

    def distribution(self, observations: torch.Tensor):
        return self.head(self.trunk(observations))

    @torch.no_grad()
    def act(self, observation: np.ndarray, greedy: bool = False):
        return self.head.act(self.distribution(torch.as_tensor(observation)), greedy)

    def update(self, batch: Batch) -> dict:
        config = self.config
        returns = episode_returns(batch.rewards, config)
        distribution = self.distribution(batch.observations)
        log_probs = self.head.log_prob(distribution, batch.actions)
        entropy = self.head.entropy(distribution)
        value_loss = torch.zeros(())
        if config.baseline == "value":
            values = self.critic(batch.observations).squeeze(-1)
            value_loss = reduce((returns - values) ** 2, config.loss_reduction)
            advantages = returns - values.detach()
        elif config.baseline == "running":
            advantages = returns - self.running_baseline
            self.running_baseline.mul_(0.9).add_(0.1 * returns.mean())
        else:
            advantages = returns
        policy_loss = -reduce(log_probs * advantages, config.loss_reduction)
        entropy_term = reduce(entropy, config.loss_reduction)
        loss = policy_loss - config.entropy_coef * entropy_term + config.value_coef * value_loss
        self.optimizer.zero_grad()
        loss.backward()
        if config.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(self.parameters(), config.max_grad_norm)
        self.optimizer.step()
        return {"policy_loss": policy_loss.detach().item(), "value_loss": value_loss.detach().item(),
                "entropy": entropy.mean().detach().item()}
