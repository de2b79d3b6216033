"""The lanes' networks with their weights stacked: one batched forward for every seed of a group.

`Stack` keeps, for each parameter name of the agent, one leaf tensor of shape
(B, ...) whose row i *is* lane i's parameter (the agent's own Parameter is
re-pointed at that row), so the agents' `state_dict`, `load_policy` files and
the sequential code keep working while one op serves all B seeds.

Acting runs in numpy on views of the same memory (no torch dispatch per step);
updates run in torch with `torch.baddbmm` per layer. Each lane's numbers come
from its own slice only: no op mixes lanes (tested: the same seed alone and in
a batch of 4 gives bit-identical metrics).
"""

import math

import numpy as np
import torch
from torch import nn

from pgmj.agents.policies import CategoricalHead, PolicyDiverged

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


class Stack:
    """Parameters P[name] (B, ...) of B agents of one architecture; agent i's parameters are views of row i."""

    def __init__(self, agents):
        self.agents = list(agents)
        self.params, self.arrays = {}, {}
        for name, first in agents[0].named_parameters():
            rows = torch.stack([agent.get_parameter(name).detach() for agent in agents])
            stacked = rows.requires_grad_(first.requires_grad)
            for i, agent in enumerate(agents):
                agent.get_parameter(name).data = stacked.detach()[i]
            self.params[name] = stacked
            self.arrays[name] = stacked.detach().numpy()

    def __len__(self):
        return len(self.agents)

    def finite_rows(self) -> np.ndarray:
        """(B,) bool: lane i's weights are all finite."""
        ok = torch.ones(len(self), dtype=torch.bool)
        for p in self.params.values():
            ok &= torch.isfinite(p.detach()).flatten(1).all(1)
        return ok.numpy()


def linear(x, weight, bias):
    """x (B, T, in) @ W(B, out, in)ᵀ + b (B, out), lane by lane.

    A one-output layer is a sum over the inputs: a batched matrix-vector product's
    kernel (and so its rounding) differs between one lane and several."""
    if weight.shape[1] == 1:
        return (x * weight).sum(-1, keepdim=True) + bias.unsqueeze(1)
    return torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))


def forward(module: nn.Module, prefix: str, x, params):
    """`module` (an `mlp`, a Linear, or a Sequential of them) applied lane by lane with stacked `params`."""
    if isinstance(module, nn.Sequential):
        for index, child in enumerate(module):
            x = forward(child, f"{prefix}{index}.", x, params)
        return x
    if isinstance(module, nn.Linear):
        return linear(x, params[prefix + "weight"], params[prefix + "bias"])
    return module(x)


def forward_numpy(module: nn.Module, prefix: str, x: np.ndarray, arrays) -> np.ndarray:
    """`forward` for one step of every lane, x (B, in), in numpy on the same memory."""
    if isinstance(module, nn.Sequential):
        for index, child in enumerate(module):
            x = forward_numpy(child, f"{prefix}{index}.", x, arrays)
        return x
    if isinstance(module, nn.Linear):
        weight, bias = arrays[prefix + "weight"], arrays[prefix + "bias"]
        if weight.shape[1] == 1:  # as in `linear`
            return (x * weight[:, 0]).sum(-1, keepdims=True) + bias
        return np.matmul(x[:, None, :], weight.transpose(0, 2, 1))[:, 0] + bias
    if isinstance(module, nn.ReLU):
        return np.maximum(x, 0)
    if isinstance(module, nn.Tanh):
        return np.tanh(x)
    raise ValueError(f"lockstep cannot run a {type(module).__name__} layer; use --sequential")


NUMPY_LAYERS = (nn.Sequential, nn.Linear, nn.ReLU, nn.Tanh)  # the modules `forward_numpy` runs


def linear_policy(theta: np.ndarray, observations: np.ndarray) -> tuple:
    """(σ(θᵀs), θᵀs) of every lane: `pgmj.agents.linear.sigmoid_policy`, batched over lanes (theta (B, n))."""
    logits = (theta * observations).sum(-1)
    return 1 / (1 + np.exp(-logits)), logits


def actor_trunk(agent):
    """(the policy's trunk module, its parameter prefix) for reinforce (`trunk`) and the actor-critics."""
    return (agent.trunk, "trunk.") if hasattr(agent, "trunk") else (agent.actor_trunk, "actor_trunk.")


class Actor:
    """Samples every lane's action in one numpy pass: inverse-CDF from each lane's own uniforms (or normals)."""

    def __init__(self, stack: Stack):
        self.stack = stack
        agent = stack.agents[0]
        self.linear_policy = not hasattr(agent, "head")
        self.as_written = getattr(agent, "as_written", False)
        if not self.linear_policy:
            self.trunk, self.prefix = actor_trunk(agent)
            self.head = agent.head
            self.discrete = isinstance(agent.head, CategoricalHead)

    @property
    def noise_shape(self) -> tuple:
        """The per-step random numbers one lane draws: one uniform, or one normal per action dimension."""
        if self.linear_policy or self.discrete:
            return ()
        return (int(np.prod(self.head.shape)),)

    def act(self, observations: np.ndarray, noise: np.ndarray):
        """(env actions, the actions as the score function sees them (B,) or (B, k), finite (B,) bool)."""
        arrays = self.stack.arrays
        if self.linear_policy:
            theta = arrays["theta"]
            if self.as_written:  # the listing: a = 1 if σ(θᵀs) ≥ 0.5, in float64
                pi, _ = linear_policy(theta, observations.astype(np.float64))
                actions = (pi >= 0.5).astype(np.int64)
                return actions, actions.astype(np.float32), np.isfinite(pi)
            pi, logits = linear_policy(theta, observations)
            actions = (noise < pi).astype(np.int64)
            return actions, actions.astype(np.float32), np.isfinite(logits)
        features = forward_numpy(self.trunk, self.prefix, observations, arrays)
        if self.discrete:
            logits = forward_numpy(self.head.logits, "head.logits.", features, arrays)
            finite = np.isfinite(logits).all(1)
            shifted = np.exp(logits - logits.max(1, keepdims=True))
            cdf = np.cumsum(shifted, 1)
            actions = (cdf[:, :-1] < noise[:, None] * cdf[:, -1:]).sum(1)
            return actions, actions, finite
        mean = forward_numpy(self.head.mean, "head.mean.", features, arrays)
        std = np.exp(arrays["head.log_std"])
        finite = np.isfinite(mean).all(1) & np.isfinite(std).all(1)
        u = (mean + std * noise).astype(np.float32)
        env_actions = [self.head.to_env_action(torch.from_numpy(row)) for row in u]
        return env_actions, u, finite

    def greedy(self, observations: np.ndarray):
        """(env actions, finite (B,) bool) of every lane acting greedily, as the agents' ``act(s, greedy=True)``:
        the argmax of the logits, the Gaussian's mean, or 1 where σ(θᵀs) ≥ 0.5 (the listing's own rule
        as written)."""
        arrays = self.stack.arrays
        if self.linear_policy:
            if self.as_written:
                actions, _, finite = self.act(observations, None)  # the listing's rule is greedy already
                return [int(a) for a in actions], finite
            pi, logits = linear_policy(arrays["theta"], observations)
            return [int(a) for a in pi >= 0.5], np.isfinite(logits)
        features = forward_numpy(self.trunk, self.prefix, observations, arrays)
        if self.discrete:
            logits = forward_numpy(self.head.logits, "head.logits.", features, arrays)
            return [int(a) for a in logits.argmax(1)], np.isfinite(logits).all(1)
        mean = forward_numpy(self.head.mean, "head.mean.", features, arrays)
        finite = np.isfinite(mean).all(1) & np.isfinite(arrays["head.log_std"]).all(1)
        return [self.head.to_env_action(torch.from_numpy(row)) for row in mean], finite


def check_finite_lanes(finite: np.ndarray, what: str) -> dict:
    """{lane: PolicyDiverged} for the lanes whose `what` are not finite."""
    return {int(i): PolicyDiverged(f"its {what} are not finite") for i in np.flatnonzero(~finite)}
