"""The paper's minimal baseline: a linear-sigmoid policy π(a=1|s) = σ(θᵀs), done right.

The paper's code picks a = [π ≥ 0.5] and updates θ regardless of the action;
here a ~ Bernoulli(π) and the score function is that of the action taken:

    ∇_θ log π(a|s) = (a − σ(θᵀs)) · s                (seed eq., a ∈ {0, 1})
    θ ← θ + α Σ_t G_t (a_t − π_t) s_t                 (plain gradient ascent, SGD)

θ has one weight per observation entry (4 on the cart-pole) and no bias.
Autograd through `torch.distributions.Bernoulli` gives the same gradient; a
test checks it against the analytic form above.
"""

import numpy as np
import torch
from dm_env import specs
from torch import nn
from torch.distributions import Bernoulli

from pgmj.agents.policies import Batch, reduce
from pgmj.agents.reinforce import episode_returns


def linear_sigmoid_score(theta: torch.Tensor, state: torch.Tensor, action: float) -> torch.Tensor:
    """The analytic ∇_θ log π(a|s) = (a − σ(θᵀs))·s."""
    return (action - torch.sigmoid(theta @ state)) * state


class LinearReinforce(nn.Module):
    """REINFORCE with π(a=1|s) = σ(θᵀs) on a two-action DiscreteArray task."""

    name = "linear-reinforce"
    LOSS_NAMES = ("policy_loss", "entropy")

    def __init__(self, config, observation_size: int, action_spec):
        super().__init__()
        if not (isinstance(action_spec, specs.DiscreteArray) and action_spec.num_values == 2):
            raise ValueError("linear-reinforce needs a task with two discrete actions "
                             f"(a DiscreteArray(2)), got {action_spec!r}")
        self.config = config
        self.update_every = 0
        self.theta = nn.Parameter(torch.zeros(observation_size))
        self.optimizer = torch.optim.SGD([self.theta], lr=config.lr)

    def distribution(self, observations: torch.Tensor) -> Bernoulli:
        return Bernoulli(logits=observations @ self.theta, validate_args=False)

    @torch.no_grad()
    def act(self, observation: np.ndarray, greedy: bool = False):
        distribution = self.distribution(torch.as_tensor(observation))
        action = (distribution.probs >= 0.5).float() if greedy else distribution.sample()
        return int(action.item()), action

    def update(self, batch: Batch) -> dict:
        config = self.config
        returns = episode_returns(batch.rewards, config)
        distribution = self.distribution(batch.observations)
        log_probs = distribution.log_prob(batch.actions)
        policy_loss = -reduce(log_probs * returns, config.loss_reduction)
        self.optimizer.zero_grad()
        policy_loss.backward()
        self.optimizer.step()
        return {"policy_loss": policy_loss.detach().item(), "entropy": distribution.entropy().mean().detach().item()}
