"""Policy heads as `torch.distributions`, chosen from a dm_env action spec.

| action spec     | head             | distribution                                   | greedy action  |
|-----------------|------------------|------------------------------------------------|----------------|
| DiscreteArray n | `CategoricalHead`| Categorical(logits = W h + b)                  | argmax         |
| BoundedArray    | `GaussianHead`   | Normal(μ = W h + b, σ = exp(log_std)), log_std | μ              |
|                 |                  | a learned state-independent parameter          |                |

The Gaussian acts in a normalised space u ∈ [−1, 1]; `to_env_action` clips u
to [−1, 1] and maps it affinely onto [minimum, maximum], so the action sent to
the environment always respects the spec's bounds. The score function is that
of the unclipped sample u (CleanRL's continuous PPO does the same).

`observation_vector` turns a dm_env observation mapping into the flat vector
the networks read: every array in the spec's order, flattened, concatenated.
"""

import math
from collections.abc import Mapping

import numpy as np
import torch
from dm_env import specs
from torch import nn
from torch.distributions import Categorical, Normal


def observation_vector(observation) -> np.ndarray:
    """A dm_env observation mapping (or an array) as one flat float32 vector, in key order."""
    if type(observation) is dict and len(observation) == 1:  # a task's one observation array: the common case
        (value,) = observation.values()
        return np.asarray(value, dtype=np.float32).ravel()
    if isinstance(observation, Mapping):
        parts = [np.asarray(value, dtype=np.float32).ravel() for value in observation.values()]
        return np.concatenate(parts) if parts else np.zeros(0, np.float32)
    return np.asarray(observation, dtype=np.float32).ravel()


def observation_size(observation_spec) -> int:
    if isinstance(observation_spec, Mapping):
        return int(sum(int(np.prod(spec.shape)) for spec in observation_spec.values()))
    return int(np.prod(observation_spec.shape))


def spec_to_dict(action_spec) -> dict:
    """A JSON/weights_only-safe description of an action spec (stored in policy.pt)."""
    if isinstance(action_spec, specs.DiscreteArray):
        return {"kind": "discrete", "num_values": int(action_spec.num_values)}
    if isinstance(action_spec, specs.BoundedArray):
        shape = tuple(action_spec.shape)
        return {"kind": "bounded", "shape": list(shape),
                "minimum": np.broadcast_to(action_spec.minimum, shape).astype(float).ravel().tolist(),
                "maximum": np.broadcast_to(action_spec.maximum, shape).astype(float).ravel().tolist()}
    raise ValueError(f"pgmj's agents support DiscreteArray and BoundedArray action specs, got {action_spec!r}")


def spec_from_dict(description: dict):
    if description["kind"] == "discrete":
        return specs.DiscreteArray(int(description["num_values"]))
    shape = tuple(description["shape"])
    return specs.BoundedArray(shape, np.float64, np.reshape(description["minimum"], shape),
                              np.reshape(description["maximum"], shape))


class PolicyDiverged(ValueError):
    """The policy's outputs (or weights) are no longer finite numbers."""


class CategoricalHead(nn.Module):
    """π(a|s) = softmax(W h(s) + b)_a for a DiscreteArray spec."""

    discrete = True

    def __init__(self, in_features: int, action_spec: specs.DiscreteArray):
        super().__init__()
        self.num_values = int(action_spec.num_values)
        self.logits = nn.Linear(in_features, self.num_values)

    def forward(self, features: torch.Tensor) -> Categorical:
        return Categorical(logits=self.logits(features), validate_args=False)

    def greedy(self, distribution: Categorical) -> torch.Tensor:
        return distribution.logits.argmax(-1)

    def log_prob(self, distribution, actions):
        return distribution.log_prob(actions)

    def entropy(self, distribution):
        return distribution.entropy()


class GaussianHead(nn.Module):
    """π(u|s) = N(μ(s), diag σ²) with a learned log-std, mapped onto a BoundedArray's box."""

    discrete = False

    def __init__(self, in_features: int, action_spec: specs.BoundedArray, initial_std: float = 0.5):
        super().__init__()
        shape = tuple(action_spec.shape)
        size = int(np.prod(shape))
        minimum = np.broadcast_to(action_spec.minimum, shape).astype(np.float64).ravel()
        maximum = np.broadcast_to(action_spec.maximum, shape).astype(np.float64).ravel()
        if not (np.all(np.isfinite(minimum)) and np.all(np.isfinite(maximum))):
            raise ValueError("the Gaussian policy needs finite action bounds")
        self.shape = shape
        self._centre = (maximum + minimum) / 2
        self._half_range = (maximum - minimum) / 2
        self.mean = nn.Linear(in_features, size)
        self.log_std = nn.Parameter(torch.full((size,), math.log(initial_std)))

    def forward(self, features: torch.Tensor) -> Normal:
        mean = self.mean(features)
        return Normal(mean, self.log_std.exp().expand_as(mean), validate_args=False)

    def greedy(self, distribution: Normal) -> torch.Tensor:
        return distribution.mean

    def to_env_action(self, action) -> np.ndarray:
        """u (numpy, or a tensor) clipped to [−1, 1] and mapped onto the action box."""
        if isinstance(action, torch.Tensor):
            action = action.detach().numpy()
        u = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return np.clip(self._centre + self._half_range * u, self._centre - self._half_range,
                       self._centre + self._half_range).reshape(self.shape)

    def log_prob(self, distribution, actions):
        return distribution.log_prob(actions).sum(-1)

    def entropy(self, distribution):
        return distribution.entropy().sum(-1)


def make_head(in_features: int, action_spec, initial_std: float = 0.5):
    """The distribution head for a task's action spec (`initial_std`: a Gaussian's σ at the start)."""
    if isinstance(action_spec, specs.DiscreteArray):
        return CategoricalHead(in_features, action_spec)
    if isinstance(action_spec, specs.BoundedArray):
        return GaussianHead(in_features, action_spec, initial_std)
    raise ValueError(f"pgmj's agents support DiscreteArray and BoundedArray action specs, got {action_spec!r}")


def mlp(in_features: int, hidden: int, layers: int = 1, activation=nn.ReLU) -> nn.Sequential:
    """`layers` hidden layers of `hidden` units (the paper: one Dense(128, relu))."""
    modules, width = [], in_features
    for _ in range(layers):
        modules += [nn.Linear(width, hidden), activation()]
        width = hidden
    return nn.Sequential(*modules)


ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh}


class Batch:
    """One rollout segment (a whole episode or `update_every` steps of one), as tensors.

    observations (T, d); actions (T,) long or (T, k) float (the unclipped u);
    rewards (T,); next_observation (d,) the observation after the last step;
    last_discount: the dm_env discount of the last step (0 = terminated, so no
    bootstrap; 1 = truncated or cut mid-episode); episode_over: the episode ended.
    """

    __slots__ = ("observations", "actions", "rewards", "next_observation", "last_discount", "episode_over")

    def __init__(self, observations, actions, rewards, next_observation, last_discount, episode_over):
        self.observations = torch.as_tensor(np.asarray(observations, dtype=np.float32))
        self.actions = torch.stack(actions) if isinstance(actions, list) else actions
        self.rewards = torch.as_tensor(np.asarray(rewards, dtype=np.float32))
        self.next_observation = torch.as_tensor(np.asarray(next_observation, dtype=np.float32))
        self.last_discount = float(last_discount)
        self.episode_over = bool(episode_over)

    def __len__(self):
        return len(self.rewards)
