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

import torch
from torch import nn

from pgmj.agents.actor_critic import ActorCritic
from pgmj.agents.hyper import HyperParameters, hp
from pgmj.agents.keras import adam
from pgmj.agents.policies import ACTIVATIONS, make_head, mlp
from pgmj.agents.seeds import SeedAgent, Segments, seed_terms
from pgmj.agents.stacked import own_params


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


class PPO(SeedAgent):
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
        self.critic_trunk, self.critic_prefix = mlp(observation_size, config.hidden, config.layers, activation), \
            "critic_trunk."
        actor = list(self.actor_trunk.parameters()) + list(self.head.parameters())
        critic = list(self.critic_trunk.parameters()) + list(self.value.parameters())
        self.optimizer = adam([{"params": actor, "lr": config.lr}, {"params": critic, "lr": config.critic_lr}],
                              "torch", config.lr, config.adam_eps)

    values = ActorCritic.values
    critic_loss = ActorCritic.critic_loss
    gae = ActorCritic.gae

    @torch.no_grad()
    def batch_targets(self, params, segments):
        """(advantages, critic targets, old log-probabilities), (B, T) each, fixed for the segment's epochs."""
        advantages, targets = self.gae(params, segments, self.values(params, segments.observations))
        old_log_probs, _ = self.policy_terms(params, segments)
        return advantages, targets, old_log_probs

    def targets(self, batch):
        """`batch_targets` on one seed's `Batch`: (advantages, targets, old log-probabilities), each (T,)."""
        return tuple(value[0] for value in self.batch_targets(own_params(self), Segments.of(batch)))

    def batch_loss(self, params, segments, agents, advantages, targets, old_log_probs):
        config = self.config
        log_probs, entropy = self.policy_terms(params, segments)
        ratio = (log_probs - old_log_probs).clamp(max=LOG_RATIO_MAX).exp()
        surrogate = torch.min(ratio * advantages, ratio.clamp(1 - config.clip_ratio, 1 + config.clip_ratio) * advantages)
        policy_loss = -segments.reduce(surrogate, config.loss_reduction)
        value_loss = self.critic_loss(segments, self.values(params, segments.observations), targets)
        loss = policy_loss + config.value_coef * value_loss - config.entropy_coef * segments.reduce(
            entropy, config.loss_reduction)
        return loss, seed_terms(segments, policy_loss, value_loss, entropy)

    def batch_update(self, seeds, segments):
        fixed = self.batch_targets(seeds.params, segments)
        for _ in range(self.config.epochs):
            loss, terms = self.batch_loss(seeds.params, segments, seeds.agents, *fixed)
            seeds.descend(loss)
        return terms
