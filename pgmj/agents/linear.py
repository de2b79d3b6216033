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

from pgmj.agents.hyper import HyperParameters, hp
from pgmj.agents.policies import Batch, PolicyDiverged
from pgmj.agents.returns import monte_carlo_targets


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


class LinearReinforce(nn.Module):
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
            self.optimizer = torch.optim.SGD([self.theta], lr=config.lr)

    def distribution(self, observations: torch.Tensor) -> Bernoulli:
        return Bernoulli(logits=observations.to(self.theta.dtype) @ self.theta, validate_args=False)

    @torch.no_grad()
    def act(self, observation: np.ndarray, greedy: bool = False):
        if self.as_written:
            pi = sigmoid_policy(self.theta.numpy(), np.asarray(observation, dtype=np.float64))
            if not np.isfinite(pi):
                raise PolicyDiverged("its outputs are not finite")
            action = 1 if pi >= 0.5 else 0
            return action, torch.tensor(float(action))
        distribution = self.distribution(torch.as_tensor(observation))
        if not bool(torch.isfinite(distribution.logits).all()):
            raise PolicyDiverged("its outputs are not finite")
        action = (distribution.probs >= 0.5).float() if greedy else distribution.sample()
        return int(action.item()), action

    def update(self, batch: Batch) -> dict:
        return self._update_as_written(batch) if self.as_written else self._update_score_function(batch)

    def _update_score_function(self, batch: Batch) -> dict:
        config = self.config
        returns = monte_carlo_targets(batch.rewards, config.gamma, config.normalise_returns)
        distribution = self.distribution(batch.observations)
        policy_loss = -(distribution.log_prob(batch.actions) * returns).sum()
        self.optimizer.zero_grad()
        policy_loss.backward()
        self.optimizer.step()
        return {"policy_loss": policy_loss.detach().item(), "entropy": distribution.entropy().mean().detach().item()}

    @torch.no_grad()
    def _update_as_written(self, batch: Batch) -> dict:
        theta = self.theta.numpy()  # shares memory: `theta +=` updates the parameter in place
        states = batch.observations.numpy().astype(np.float64)
        next_observations = np.vstack([states[1:], batch.next_observation.numpy().astype(np.float64)[None]])
        rewards = batch.rewards.numpy().astype(np.float64)
        pis = [sigmoid_policy(theta, state) for state in states]  # π_t as stored during the episode
        lr = self.config.lr
        for observation, pi, reward in zip(next_observations, pis, rewards):
            theta += lr * (1 - pi) * np.transpose(-observation) * reward
        return {}
