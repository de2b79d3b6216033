"""The paper's linear policy π(a=1|s) = σ(θᵀs): as its numpy listing is written, and done right.

Preset ``right`` (the default), REINFORCE on the same 4 weights (no bias),
θ = 0 at the start, a ~ Bernoulli(π), one SGD step per episode:

    ∇_θ log π(a|s) = (a − σ(θᵀs)) · s                (a ∈ {0, 1})
    θ ← θ + α Σ_t G_t (a_t − π_t) s_t                 (G normalised per episode)

Preset ``as-written``, the seed's `mc_policy_gradient` line by line, its
defects kept: θ ~ U[0, 1)⁴; the action is deterministic, a = 1 if π ≥ 0.5; the
episode stores (s_{t+1}, a_t, π_t, r_{t+1}), the *next* observation; after the
episode, for each stored step in order,

    θ += lr · (1 − π_t) · (−s_{t+1}) · r_{t+1}        (lr 0.02)

which ignores the action taken and the return. It runs in float64 numpy, as
the listing does.
"""

import dataclasses

import numpy as np
import torch
from dm_env import specs
from torch import nn
from torch.distributions import Bernoulli
from torch.nn import functional as F

from pgmj.agents.hyper import HyperParameters, hp
from pgmj.agents.optim import Optimizer
from pgmj.agents.seeds import SeedAgent


@dataclasses.dataclass
class Config(HyperParameters):
    rule: str = hp("score-function", "score-function: REINFORCE done right; as-written: the seed's numpy listing",
                   choices=("score-function", "as-written"))
    lr: float = hp(0.1, "step size: SGD's, or the listing's lr")  # right: 0.01 measured too slow, 1.0 unstable
    gamma: float = hp(0.99, "discount γ", bounds="unit")
    normalise_returns: bool = hp(True, "normalise G per episode (population std + float32 eps)")

    def unused(self) -> dict:
        if self.rule == "as-written":
            return {name: "with --rule as-written (the listing uses neither)" for name in ("gamma", "normalise_returns")}
        return {}


PRESETS = {"right": Config(), "as-written": Config(rule="as-written", lr=0.02)}
DEFAULT_PRESET = "right"


def linear_sigmoid_score(theta: torch.Tensor, state: torch.Tensor, action: float) -> torch.Tensor:
    """The analytic ∇_θ log π(a|s) = (a − σ(θᵀs))·s."""
    return (action - torch.sigmoid(theta @ state)) * state


def sigmoid_policy(theta: np.ndarray, observation: np.ndarray) -> float:
    """The listing's `pi = 1 / (1 + np.exp(-np.dot(theta, start_observation)))`."""
    policy = np.dot(theta, observation)
    return 1 / (1 + np.exp(-policy))


class LinearReinforce(SeedAgent):
    """π(a=1|s) = σ(θᵀs) on a two-action DiscreteArray task."""

    name = "linear-reinforce"
    Config, PRESETS, DEFAULT_PRESET = Config, PRESETS, DEFAULT_PRESET
    LOSS_NAMES = ("policy_loss", "entropy")

    def __init__(self, config: Config, observation_size: int, action_spec):
        super().__init__()
        if not (isinstance(action_spec, specs.DiscreteArray) and action_spec.num_values == 2):
            raise ValueError("linear-reinforce needs a task with two discrete actions "
                             f"(a DiscreteArray(2)), got {action_spec!r}")
        self.config = config
        self.update_every = 0
        self.as_written = config.rule == "as-written"
        if self.as_written:  # the listing's θ = np.random.rand(4), here from torch's seeded generator
            self.theta = nn.Parameter(torch.rand(observation_size, dtype=torch.float64), requires_grad=False)
            self.optimizer = None  # the listing's update is plain numpy arithmetic
            self.LOSS_NAMES = ()  # nor has it a loss
        else:
            self.theta = nn.Parameter(torch.zeros(observation_size))
            self.optimizer = Optimizer([self.theta], "sgd", lr=config.lr)

    def distribution(self, observations: torch.Tensor) -> Bernoulli:
        """π(·|s) of one seed's observations."""
        return Bernoulli(logits=observations.to(self.theta.dtype) @ self.theta, validate_args=False)

    def batch_loss(self, params, segments, agents):
        """−Σ_t G_t log π(a_t|s_t) of every seed (θ (B, n)); Bernoulli's log-probability and entropy as
        binary cross-entropies with logits."""
        config = self.config
        returns = segments.monte_carlo(config.gamma, config.normalise_returns)
        theta = params["theta"]
        logits = (segments.observations.to(theta.dtype) * theta.unsqueeze(1)).sum(-1)  # as `sigmoid_policies`
        actions = segments.actions.to(logits.dtype)
        log_probs = -F.binary_cross_entropy_with_logits(logits, actions, reduction="none")
        entropy = F.binary_cross_entropy_with_logits(logits, torch.sigmoid(logits), reduction="none")
        policy_loss = -segments.reduce(log_probs * returns, "sum")
        entropies = segments.reduce(entropy.detach(), "mean").tolist()
        return policy_loss, [{"policy_loss": p, "entropy": h} for p, h in zip(policy_loss.detach().tolist(), entropies)]

    def batch_update(self, seeds, segments):
        if not self.as_written:
            return super().batch_update(seeds, segments)
        lr = self.config.lr
        for i, agent in enumerate(seeds.agents):  # the listing's numpy loop, seed by seed, in float64
            n = segments.lengths[i]
            theta = agent.theta.detach().numpy()  # shares memory with the stacked weights
            states = segments.observations[i, :n].numpy().astype(np.float64)
            next_observations = np.vstack([states[1:], segments.next_observations[i].numpy().astype(np.float64)[None]])
            pis = np.array([sigmoid_policy(theta, state) for state in states])  # π_t as stored during the episode
            rewards = segments.rewards[i, :n].numpy().astype(np.float64)
            terms = (lr * (1 - pis))[:, None] * -next_observations * rewards[:, None]
            # the listing's `theta += term` step by step is a running sum: cumulative, in the same order
            theta[:] = np.cumsum(np.vstack([theta[None], terms]), axis=0)[-1]
        return [{} for _ in seeds.agents]
