"""Proximal policy optimisation (Schulman et al. 2017), clipped surrogate, one worker.

Separate actor and critic networks. Every `update_every` steps (and at each
episode's end) the segment's GAE(λ) advantages and λ-return targets are
computed once with the networks as they are,

    δ_t = r_{t+1} + γ V(s_{t+1}) − V(s_t),  A_t = δ_t + γλ A_{t+1}   (V(s_T) = 0 only when
    R_t = A_t + V_old(s_t)                                          terminated)

then `epochs` Adam steps descend

    −Σ_t min(ρ_t A_t, clip(ρ_t, 1 − ε, 1 + ε) A_t) + c_V Σ_t (V(s_t) − R_t)² − c_H Σ_t H[π(·|s_t)],
    ρ_t = π(a_t|s_t) / π_old(a_t|s_t).

This was pgmj's `actor-critic:tuned` until issue 10; with epochs = 1 it is A2C.

One guard: log ρ_t is clamped at `LOG_RATIO_MAX` before the exp. In float32 exp overflows past
88.7, and a Gaussian policy's log-ratio can pass that within one segment's epochs when its mean
moves several σ for an outlying step (measured: 103 on `cartpole/balance_continuous`, seed 2, at
episode 701, whose next update made every weight NaN). A clamped step's surrogate keeps its value
but passes no gradient, as a clipped one does.
"""

LOG_RATIO_MAX = 20.0  # ρ ≤ 4.9e8: finite in float32 times any advantage the critic can produce

import dataclasses

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from pgmj.agents.hyper import HyperParameters, hp
from pgmj.agents.keras import adam
from pgmj.agents.policies import ACTIVATIONS, Batch, make_head, mlp, reduce
from pgmj.agents.returns import gae_advantages, normalise


@dataclasses.dataclass
class Config(HyperParameters):
    hidden: int = hp(64, "units in each hidden layer (actor and critic)")
    layers: int = hp(1, "hidden layers")
    activation: str = hp("tanh", "hidden activation", choices=("relu", "tanh"))
    lr: float = hp(3e-3, "the actor's Adam learning rate")
    critic_lr: float = hp(1e-2, "the critic's Adam learning rate")
    adam_eps: float = hp(1e-8, "Adam's ε")
    gamma: float = hp(0.99, "discount γ", bounds="unit")
    gae_lambda: float = hp(0.95, "GAE λ", bounds="unit")
    update_every: int = hp(20, "steps per update (and one at each episode's end)")
    epochs: int = hp(4, "Adam steps on each segment")
    clip_ratio: float = hp(0.2, "ε of clip(ρ, 1 − ε, 1 + ε)", bounds="non-negative")
    normalise_advantages: bool = hp(False, "normalise each segment's advantages")
    critic_loss: str = hp("mse", "per-step critic loss: mse or huber (δ = 1)", choices=("mse", "huber"))
    loss_reduction: str = hp("mean", "sum or mean the per-step terms", choices=("sum", "mean"))
    value_coef: float = hp(1.0, "weight of the critic loss", bounds="non-negative")
    entropy_coef: float = hp(0.0, "weight of the entropy bonus", bounds="non-negative")
    max_grad_norm: float = hp(0.5, "clip the gradient's norm (0: no clipping)", bounds="non-negative")


PRESETS = {"default": Config()}
DEFAULT_PRESET = "default"


class PPO(nn.Module):
    name = "ppo"
    Config, PRESETS, DEFAULT_PRESET = Config, PRESETS, DEFAULT_PRESET
    LOSS_NAMES = ("policy_loss", "value_loss", "entropy")

    def __init__(self, config: Config, observation_size: int, action_spec):
        super().__init__()
        self.config = config
        self.update_every = config.update_every
        activation = ACTIVATIONS[config.activation]
        self.actor_trunk = mlp(observation_size, config.hidden, config.layers, activation)
        self.head = make_head(config.hidden, action_spec)
        self.value = nn.Linear(config.hidden, 1)
        self.critic_trunk = mlp(observation_size, config.hidden, config.layers, activation)
        actor = list(self.actor_trunk.parameters()) + list(self.head.parameters())
        critic = list(self.critic_trunk.parameters()) + list(self.value.parameters())
        self.optimizer = adam([{"params": actor, "lr": config.lr}, {"params": critic, "lr": config.critic_lr}],
                              "torch", config.lr, config.adam_eps)

    def distribution(self, observations: torch.Tensor):
        return self.head(self.actor_trunk(observations))

    def values(self, observations: torch.Tensor) -> torch.Tensor:
        return self.value(self.critic_trunk(observations)).squeeze(-1)

    @torch.no_grad()
    def act(self, observation: np.ndarray, greedy: bool = False):
        return self.head.act(self.distribution(torch.as_tensor(observation)), greedy)

    @torch.no_grad()
    def targets(self, batch: Batch):
        """(advantages, critic targets, old log-probabilities), fixed for the segment's epochs."""
        config = self.config
        values = self.values(batch.observations)
        bootstrap = float(self.values(batch.next_observation)) if batch.last_discount > 0 else 0.0
        advantages = gae_advantages(batch.rewards, values, bootstrap, config.gamma, config.gae_lambda)
        targets = advantages + values
        old_log_probs = self.head.log_prob(self.distribution(batch.observations), batch.actions)
        if config.normalise_advantages:
            advantages = normalise(advantages)
        return advantages, targets, old_log_probs

    def loss(self, batch: Batch, advantages, targets, old_log_probs):
        config = self.config
        distribution = self.distribution(batch.observations)
        ratio = (self.head.log_prob(distribution, batch.actions) - old_log_probs).clamp(max=LOG_RATIO_MAX).exp()
        surrogate = torch.min(ratio * advantages,
                              ratio.clamp(1 - config.clip_ratio, 1 + config.clip_ratio) * advantages)
        policy_loss = -reduce(surrogate, config.loss_reduction)
        values = self.values(batch.observations)
        per_step = F.huber_loss(values, targets, reduction="none", delta=1.0) if config.critic_loss == "huber" \
            else (values - targets) ** 2
        value_loss = reduce(per_step, config.loss_reduction)
        entropy = self.head.entropy(distribution)
        loss = policy_loss + config.value_coef * value_loss - config.entropy_coef * reduce(entropy,
                                                                                            config.loss_reduction)
        return loss, {"policy_loss": policy_loss.detach().item(), "value_loss": value_loss.detach().item(),
                      "entropy": entropy.mean().detach().item()}

    def update(self, batch: Batch) -> dict:
        fixed = self.targets(batch)
        for _ in range(self.config.epochs):
            loss, terms = self.loss(batch, *fixed)
            self.optimizer.zero_grad()
            loss.backward()
            if self.config.max_grad_norm > 0:
                nn.utils.clip_grad_norm_(self.parameters(), self.config.max_grad_norm)
            self.optimizer.step()
        return terms
