"""Advantage actor-critic: the paper's Keras preset and pgmj's faster one.

Preset ``paper`` (the seed's Keras example, exactly): a shared Dense(128, relu)
trunk with a softmax actor head and a linear value head; Adam, lr 0.01; γ 0.99;
at the end of each episode

    G_t = Σ_{k≥t} γ^{k−t} r_{k+1},   G ← (G − mean G) / (std G + ε)
    loss = Σ_t −log π(a_t|s_t)·(G_t − V(s_t)) + Σ_t Huber(V(s_t), G_t)

and one Adam step.

Preset ``tuned`` (pgmj's default): separate actor and critic networks, an
update every `update_every` steps (so several per episode), GAE(λ) advantages

    δ_t = r_{t+1} + γ V(s_{t+1}) − V(s_t)     (V(s_T) = 0 only when terminated,
    A_t = δ_t + γλ A_{t+1}                     the time limit bootstraps)

and `epochs` Adam steps per segment on the clipped surrogate
min(ρ_t A_t, clip(ρ_t, 1 ± ε) A_t), ρ_t = π(a_t|s_t)/π_old(a_t|s_t). With
epochs = 1, ρ = 1 and the gradient is exactly the advantage actor-critic's
Σ A_t ∇log π(a_t|s_t). Acting is one no-grad actor forward per step; values and
log-probabilities of a segment come from one batched forward at update time.
"""

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from pgmj.agents.policies import ACTIVATIONS, Batch, make_head, mlp, normalise, reduce
from pgmj.agents.reinforce import discounted_cumsum, episode_returns


def gae_advantages(rewards: torch.Tensor, values: torch.Tensor, bootstrap_value: float,
                   gamma: float, lam: float) -> torch.Tensor:
    """A_t = Σ_k (γλ)^k δ_{t+k}, δ_t = r_{t+1} + γ V(s_{t+1}) − V(s_t); V(s_T) = bootstrap_value."""
    next_values = torch.cat([values[1:], torch.tensor([bootstrap_value], dtype=values.dtype)])
    deltas = rewards + gamma * next_values - values
    return torch.from_numpy(discounted_cumsum(deltas.numpy(), gamma * lam).astype(np.float32))


class ActorCritic(nn.Module):
    name = "actor-critic"
    LOSS_NAMES = ("policy_loss", "value_loss", "entropy")

    def __init__(self, config, observation_size: int, action_spec):
        super().__init__()
        self.config = config
        self.update_every = int(config.update_every)
        activation = ACTIVATIONS[config.activation]
        self.actor_trunk = mlp(observation_size, config.hidden, config.layers, activation)
        self.head = make_head(config.hidden, action_spec)
        self.value = nn.Linear(config.hidden, 1)
        if config.shared_trunk:
            self.critic_trunk = self.actor_trunk
            self.optimizer = torch.optim.Adam(self.parameters(), lr=config.lr)
        else:
            self.critic_trunk = mlp(observation_size, config.hidden, config.layers, activation)
            actor = list(self.actor_trunk.parameters()) + list(self.head.parameters())
            critic = list(self.critic_trunk.parameters()) + list(self.value.parameters())
            self.optimizer = torch.optim.Adam([{"params": actor, "lr": config.lr},
                                               {"params": critic, "lr": config.critic_lr}])

    def distribution(self, observations: torch.Tensor):
        return self.head(self.actor_trunk(observations))

    def values(self, observations: torch.Tensor) -> torch.Tensor:
        return self.value(self.critic_trunk(observations)).squeeze(-1)

    @torch.no_grad()
    def act(self, observation: np.ndarray, greedy: bool = False):
        return self.head.act(self.distribution(torch.as_tensor(observation)), greedy)

    def _critic_loss(self, values, targets):
        if self.config.critic_loss == "huber":
            return reduce(F.huber_loss(values, targets, reduction="none"), self.config.loss_reduction)
        return reduce((values - targets) ** 2, self.config.loss_reduction)

    def update(self, batch: Batch) -> dict:
        if self.config.advantage == "mc":
            return self._update_monte_carlo(batch)
        return self._update_gae(batch)

    def _step(self, loss):
        self.optimizer.zero_grad()
        loss.backward()
        if self.config.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(self.parameters(), self.config.max_grad_norm)
        self.optimizer.step()

    def _update_monte_carlo(self, batch: Batch) -> dict:
        """The Keras example: normalised Monte-Carlo returns, one step per episode."""
        config = self.config
        returns = episode_returns(batch.rewards, config)
        distribution = self.distribution(batch.observations)
        log_probs = self.head.log_prob(distribution, batch.actions)
        entropy = self.head.entropy(distribution)
        values = self.values(batch.observations)
        policy_loss = -reduce(log_probs * (returns - values.detach()), config.loss_reduction)
        value_loss = self._critic_loss(values, returns)
        entropy_term = reduce(entropy, config.loss_reduction)
        self._step(policy_loss + config.value_coef * value_loss - config.entropy_coef * entropy_term)
        return {"policy_loss": policy_loss.detach().item(), "value_loss": value_loss.detach().item(),
                "entropy": entropy.mean().detach().item()}

    def _update_gae(self, batch: Batch) -> dict:
        config = self.config
        with torch.no_grad():
            values = self.values(batch.observations)
            bootstrap = 0.0
            if batch.last_discount > 0:
                bootstrap = float(self.values(batch.next_observation))
            advantages = gae_advantages(batch.rewards, values, bootstrap, config.gamma, config.gae_lambda)
            targets = advantages + values
            old_log_probs = self.head.log_prob(self.distribution(batch.observations), batch.actions)
        if config.normalise_advantages:
            advantages = normalise(advantages)
        for _ in range(config.epochs):
            distribution = self.distribution(batch.observations)
            log_probs = self.head.log_prob(distribution, batch.actions)
            ratio = (log_probs - old_log_probs).exp()
            surrogate = torch.min(ratio * advantages,
                                  ratio.clamp(1 - config.clip_ratio, 1 + config.clip_ratio) * advantages)
            policy_loss = -reduce(surrogate, config.loss_reduction)
            value_loss = self._critic_loss(self.values(batch.observations), targets)
            entropy = self.head.entropy(distribution)
            entropy_term = reduce(entropy, config.loss_reduction)
            self._step(policy_loss + config.value_coef * value_loss - config.entropy_coef * entropy_term)
        return {"policy_loss": policy_loss.detach().item(), "value_loss": value_loss.detach().item(),
                "entropy": entropy.mean().detach().item()}
