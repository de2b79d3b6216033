"""Monte-Carlo policy gradient (REINFORCE, Williams 1992) with an MLP policy.

The paper's pseudo-code, done right (actions sampled, the score function of the
action taken):

    for each episode τ = (s_0, a_0, r_1, ..., s_{T-1}, a_{T-1}, r_T) with a_t ~ π_θ(·|s_t):
        G_t = Σ_{k≥t} γ^{k−t} r_{k+1}, optionally normalised per episode
        b_t = 0 | a running average of past returns | V_φ(s_t)                 (--baseline)
        θ ← θ + α Σ_t (G_t − b_t) ∇_θ log π_θ(a_t|s_t) + β ∇_θ Σ_t H[π_θ(·|s_t)]
        φ ← φ − α_V ∇_φ c_V Σ_t (G_t − V_φ(s_t))²                             (baseline value)

Presets: ``paper``, the Keras example's network and optimiser (Dense(128, relu),
glorot-uniform, Keras's Adam lr 0.01 ε 1e-7, normalised returns, summed terms)
with REINFORCE's loss and no critic; ``baseline``, a learned value baseline V_φ
(a second network), mean-reduced terms, torch's Adam.
"""

import dataclasses

import torch
from torch import nn

from pgmj.agents.hyper import HyperParameters, hp
from pgmj.agents.keras import adam, glorot_uniform_
from pgmj.agents.policies import ACTIVATIONS, make_head, mlp
from pgmj.agents.seeds import SeedAgent, seed_terms
from pgmj.agents.stacked import forward

RUNNING_BASELINE_DECAY = 0.9  # b ← 0.9 b + 0.1 mean G


@dataclasses.dataclass
class Config(HyperParameters):
    hidden: int = hp(128, "units in each hidden layer")
    layers: int = hp(1, "hidden layers")
    activation: str = hp("relu", "hidden activation", choices=("relu", "tanh"))
    init: str = hp("keras", "keras: glorot-uniform kernels, zero biases; torch: nn.Linear's default",
                   choices=("keras", "torch"))
    optimizer: str = hp("keras", "Adam as Keras computes it (ε outside the bias correction) or torch's",
                        choices=("keras", "torch"))
    lr: float = hp(0.01, "the policy's learning rate")
    adam_eps: float = hp(1e-7, "Adam's ε (Keras 1e-7, torch 1e-8)")
    gamma: float = hp(0.99, "discount γ", bounds="unit")
    normalise_returns: bool = hp(True, "normalise G per episode (population std + float32 eps)")
    baseline: str = hp("none", "none, running (average of past returns) or value (a learned V_φ)",
                       choices=("none", "running", "value"))
    critic_lr: float = hp(0.01, "the value baseline's learning rate")
    value_coef: float = hp(1.0, "weight of the value baseline's loss", bounds="non-negative")
    loss_reduction: str = hp("sum", "sum or mean the per-step terms", choices=("sum", "mean"))
    entropy_coef: float = hp(0.0, "weight of the entropy bonus", bounds="non-negative")
    max_grad_norm: float = hp(0.0, "clip the gradient's norm (0: no clipping)", bounds="non-negative")

    def unused(self) -> dict:
        if self.baseline == "value":
            return {}
        return {name: f"with --baseline {self.baseline} (no value network)" for name in ("critic_lr", "value_coef")}

    def check(self):
        if self.baseline == "running" and self.normalise_returns:
            raise ValueError("--baseline running does nothing with --normalise-returns true (normalised returns "
                             "have mean 0 in every episode); give --normalise-returns false")


PRESETS = {
    "paper": Config(),
    "baseline": Config(init="torch", optimizer="torch", adam_eps=1e-8, baseline="value", critic_lr=0.01,
                       loss_reduction="mean"),
}
DEFAULT_PRESET = "baseline"


class Reinforce(SeedAgent):
    """A softmax (or Gaussian) MLP policy trained by Monte-Carlo policy gradient."""

    name = "reinforce"
    Config, PRESETS, DEFAULT_PRESET = Config, PRESETS, DEFAULT_PRESET
    LOSS_NAMES = ("policy_loss", "value_loss", "entropy")

    def __init__(self, config: Config, observation_size: int, action_spec):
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
        if config.baseline == "running":
            self.register_buffer("running_baseline", torch.zeros(()))
        if config.init == "keras":
            glorot_uniform_(self)
        self.optimizer = adam(groups, config.optimizer, config.lr, config.adam_eps)

    def policy_trunk(self):
        return self.trunk, "trunk."

    def batch_loss(self, params, segments, agents):
        config = self.config
        returns = segments.monte_carlo(config.gamma, config.normalise_returns)
        log_probs, entropy = self.policy_terms(params, segments)
        value_loss = torch.zeros(len(segments), dtype=returns.dtype)
        if config.baseline == "value":
            values = forward(self.critic, "critic.", segments.observations, params).squeeze(-1)
            value_loss = segments.reduce((returns - values) ** 2, config.loss_reduction)
            advantages = returns - values.detach()
        elif config.baseline == "running":
            advantages = returns - torch.stack([agent.running_baseline for agent in agents]).unsqueeze(1)
        else:
            advantages = returns
        policy_loss = -segments.reduce(log_probs * advantages, config.loss_reduction)
        loss = policy_loss - config.entropy_coef * segments.reduce(entropy, config.loss_reduction) \
            + config.value_coef * value_loss
        return loss, seed_terms(segments, policy_loss, value_loss, entropy)

    def batch_update(self, seeds, segments):
        terms = super().batch_update(seeds, segments)
        if self.config.baseline == "running":  # b ← decay·b + (1 − decay)·mean G, after the step that used b
            for agent, row, n in zip(seeds.agents, segments.returns(self.config.gamma), segments.lengths):
                mean = torch.from_numpy(row[:n]).to(agent.running_baseline.dtype).mean()
                agent.running_baseline.mul_(RUNNING_BASELINE_DECAY).add_((1 - RUNNING_BASELINE_DECAY) * mean)
        return terms
