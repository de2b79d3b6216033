"""Advantage actor-critic: the seed's Keras example exactly (`paper`), and A2C (`tuned`).

Preset ``paper``, the Keras listing line by line: one Dense(128, relu) trunk
shared by a softmax actor head and a linear value head, glorot-uniform kernels
and zero biases, Keras's Adam (lr 0.01, β 0.9/0.999, ε 1e-7); γ 0.99; at the
end of each episode one update on

    G_t = Σ_{k≥t} γ^{k−t} r_{k+1},   G ← (G − mean G) / (std G + ε_f32)     (population std)
    loss = Σ_t −log π(a_t|s_t)·(G_t − V(s_t)) + Σ_t Huber_δ=1(V(s_t), G_t)

where V stays on the tape in the actor term (Keras's ``diff = ret - value``), so
the actor term trains the critic too (`value_in_actor_loss`).

Preset ``tuned``, A2C (Mnih et al. 2016, one worker): separate actor and critic
networks; every `update_every` steps (and at each episode's end) GAE(λ)
advantages on the segment,

    δ_t = r_{t+1} + γ V(s_{t+1}) − V(s_t)    (V(s_T) = 0 only when terminated; a time
    A_t = δ_t + γλ A_{t+1}                    limit or a cut segment bootstraps)

and one gradient step on −Σ A_t log π(a_t|s_t) + c_V Σ (A_t + V_old(s_t) − V(s_t))²
with A and its targets held fixed: no ratio, no clipping, no epochs (that is PPO,
`pgmj.agents.ppo`).
"""

import dataclasses

import torch
from torch import nn
from torch.nn import functional as F

from pgmj.agents.hyper import HyperParameters, hp
from pgmj.agents.keras import adam, glorot_uniform_
from pgmj.agents.policies import ACTIVATIONS, make_head, mlp
from pgmj.agents.seeds import SeedAgent, seed_terms
from pgmj.agents.stacked import forward, linear

_MC = "with --advantage mc (one update at each episode's end, on its Monte-Carlo returns)"
_GAE = "with --advantage gae (the advantage is GAE's, with the value held fixed)"


@dataclasses.dataclass
class Config(HyperParameters):
    hidden: int = hp(128, "units in each hidden layer")
    layers: int = hp(1, "hidden layers")
    activation: str = hp("relu", "hidden activation", choices=("relu", "tanh"))
    shared_trunk: bool = hp(True, "one trunk under both heads (the Keras model) or an actor and a critic network")
    init: str = hp("keras", "keras: glorot-uniform kernels, zero biases; torch: nn.Linear's default",
                   choices=("keras", "torch"))
    optimizer: str = hp("keras", "Adam as Keras computes it (ε outside the bias correction) or torch's",
                        choices=("keras", "torch"))
    lr: float = hp(0.01, "learning rate (the actor's, with separate networks)")
    critic_lr: float = hp(0.01, "the critic network's learning rate")
    adam_eps: float = hp(1e-7, "Adam's ε (Keras 1e-7, torch 1e-8)")
    gamma: float = hp(0.99, "discount γ", bounds="unit")
    advantage: str = hp("mc", "mc: G_t − V(s_t) at each episode's end; gae: GAE(λ) every --update-every steps",
                        choices=("mc", "gae"))
    normalise_returns: bool = hp(True, "normalise G per episode (population std + float32 eps)")
    value_in_actor_loss: bool = hp(True, "keep V on the tape in −log π·(G − V), as Keras's diff = ret - value")
    gae_lambda: float = hp(0.95, "GAE λ", bounds="unit")
    update_every: int = hp(20, "steps per update (and one at each episode's end)")
    normalise_advantages: bool = hp(False, "normalise each segment's advantages")
    critic_loss: str = hp("huber", "per-step critic loss: huber (δ = 1) or mse", choices=("huber", "mse"))
    loss_reduction: str = hp("sum", "sum or mean the per-step terms", choices=("sum", "mean"))
    value_coef: float = hp(1.0, "weight of the critic loss", bounds="non-negative")
    entropy_coef: float = hp(0.0, "weight of the entropy bonus", bounds="non-negative")
    max_grad_norm: float = hp(0.0, "clip the gradient's norm (0: no clipping)", bounds="non-negative")

    def unused(self) -> dict:
        why = {}
        if self.shared_trunk:
            why["critic_lr"] = "with --shared-trunk true (one network, one learning rate)"
        for name in ("gae_lambda", "update_every", "normalise_advantages") if self.advantage == "mc" else \
                ("normalise_returns", "value_in_actor_loss"):
            why[name] = _MC if self.advantage == "mc" else _GAE
        return why


PRESETS = {
    "paper": Config(),
    "tuned": Config(shared_trunk=False, hidden=64, activation="tanh", init="torch", optimizer="torch", lr=3e-3,
                    critic_lr=1e-2, adam_eps=1e-8, advantage="gae", gae_lambda=0.95, update_every=20,
                    critic_loss="mse", loss_reduction="mean", value_coef=1.0, max_grad_norm=0.5),
}
DEFAULT_PRESET = "tuned"


class ActorCritic(SeedAgent):
    name = "actor-critic"
    Config, PRESETS, DEFAULT_PRESET = Config, PRESETS, DEFAULT_PRESET
    LOSS_NAMES = ("policy_loss", "value_loss", "entropy")

    def __init__(self, config: Config, observation_size: int, action_spec):
        super().__init__()
        self.config = config
        self.update_every = config.update_every if config.advantage == "gae" else 0
        activation = ACTIVATIONS[config.activation]
        self.actor_trunk = mlp(observation_size, config.hidden, config.layers, activation)
        self.head = make_head(config.hidden, action_spec)
        self.value = nn.Linear(config.hidden, 1)
        if config.shared_trunk:
            self.critic_trunk, self.critic_prefix = self.actor_trunk, "actor_trunk."
            groups = [{"params": list(self.parameters()), "lr": config.lr}]
        else:
            self.critic_trunk, self.critic_prefix = mlp(observation_size, config.hidden, config.layers, activation), \
                "critic_trunk."
            actor = list(self.actor_trunk.parameters()) + list(self.head.parameters())
            critic = list(self.critic_trunk.parameters()) + list(self.value.parameters())
            groups = [{"params": actor, "lr": config.lr}, {"params": critic, "lr": config.critic_lr}]
        if config.init == "keras":
            glorot_uniform_(self)
        self.optimizer = adam(groups, config.optimizer, config.lr, config.adam_eps)

    def values(self, params, observations):
        """V(s) (B, T) from stacked `params`."""
        features = forward(self.critic_trunk, self.critic_prefix, observations, params)
        return linear(features, params["value.weight"], params["value.bias"]).squeeze(-1)

    def critic_loss(self, segments, values, targets):
        config = self.config
        per_step = F.huber_loss(values, targets, reduction="none", delta=1.0) if config.critic_loss == "huber" \
            else (values - targets) ** 2
        return segments.reduce(per_step, config.loss_reduction)

    @torch.no_grad()
    def gae(self, params, segments, values):
        """(advantages, critic targets) of every seed's segment, with the critic as it is."""
        config = self.config
        bootstrap = self.values(params, segments.next_observations.unsqueeze(1))[:, 0]
        return segments.gae(values, bootstrap, config.gamma, config.gae_lambda, config.normalise_advantages)

    def batch_loss(self, params, segments, agents):
        config = self.config
        log_probs, entropy = self.policy_terms(params, segments)
        values = self.values(params, segments.observations)
        if config.advantage == "mc":
            targets = segments.monte_carlo(config.gamma, config.normalise_returns)
            advantages = targets - (values if config.value_in_actor_loss else values.detach())
        else:
            advantages, targets = self.gae(params, segments, values.detach())
        policy_loss = -segments.reduce(log_probs * advantages, config.loss_reduction)
        value_loss = self.critic_loss(segments, values, targets)
        loss = policy_loss + config.value_coef * value_loss - config.entropy_coef * segments.reduce(
            entropy, config.loss_reduction)
        return loss, seed_terms(segments, policy_loss, value_loss, entropy)
