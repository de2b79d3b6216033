"""Per-seed weights stacked, one batched forward for every seed, and the one action sampler.

`Stack` keeps, for each parameter name of an agent, one leaf tensor of shape
(B, ...) whose row i *is* seed i's parameter (the agent's own Parameter is
re-pointed at that row), so each agent's `state_dict` and policy files keep
working while one op serves all B seeds. Buffers (PPO's running observation and return statistics) are
stacked the same way, so that they too are updated for every seed in one op and saved in each agent's
`state_dict`. Stacked weights with `torch.baddbmm`
per layer are the lockstep engine's (issue 14), kept because their rounding per
seed is tested not to depend on B (a one-output layer is a sum, see `linear`);
`torch.func.functional_call` + `vmap` has not been measured against them.

`ActionSampler` acts in numpy on views of the same memory (no torch dispatch
per step): inverse-CDF sampling from each seed's own uniforms (or normals),
and the greedy action (argmax, the Gaussian's mean, σ(θᵀs) ≥ 0.5). An agent's
own ``act`` is this sampler with one seed. No op mixes seeds: the same seed
alone and in a batch of 4 gives bit-identical numbers (tests/test_lockstep.py).
"""

import math

import numpy as np
import torch
from torch import nn

from pgmj.agents.policies import PolicyDiverged

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))
STATISTICS_EPS = 1e-8  # Gymnasium's NormalizeObservation/NormalizeReward ε under the square root
OBSERVATION_CLIP = 10.0  # ppo_continuous_action.py's clip of the normalised observation


def normalised_observations(observations: np.ndarray, mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    """clip((s − μ)/√(σ² + ε), ±`OBSERVATION_CLIP`) in float64, as float32: the one normalisation, in acting
    (`ActionSampler`) and in PPO's loss."""
    scaled = (observations.astype(np.float64) - mean) / np.sqrt(var + STATISTICS_EPS)
    return np.clip(scaled, -OBSERVATION_CLIP, OBSERVATION_CLIP).astype(np.float32)


class Stack:
    """Parameters P[name] (B, ...) of B agents of one architecture; agent i's parameters are views of row i."""

    def __init__(self, agents):
        self.agents = list(agents)
        self.params, self.arrays = {}, {}
        for name, first in agents[0].named_parameters():
            stacked = torch.stack([agent.get_parameter(name).detach() for agent in agents])
            stacked.requires_grad_(first.requires_grad)
            for i, agent in enumerate(agents):
                agent.get_parameter(name).data = stacked.detach()[i]
            self.params[name] = stacked
            self.arrays[name] = stacked.detach().numpy()
        self.buffers = {}
        for name, _ in agents[0].named_buffers():
            stacked = torch.stack([agent.get_buffer(name) for agent in agents])
            for i, agent in enumerate(agents):
                module_name, _, leaf = name.rpartition(".")
                setattr(agent.get_submodule(module_name), leaf, stacked[i])  # a registered buffer: re-pointed
            self.buffers[name] = stacked
            self.arrays[name] = stacked.numpy()

    def __len__(self):
        return len(self.agents)

    def names(self) -> dict:
        """{id(stacked parameter): name}."""
        return {id(p): name for name, p in self.params.items()}

    def finite_rows(self) -> np.ndarray:
        """(B,) bool: seed i's weights are all finite."""
        ok = torch.ones(len(self), dtype=torch.bool)
        for p in self.params.values():
            ok &= torch.isfinite(p.detach()).flatten(1).all(1)
        return ok.numpy()


def own_params(agent) -> dict:
    """One agent's parameters as a stack of one seed, {name: (1, ...)}: views, so gradients reach the agent's own."""
    return {name: p.unsqueeze(0) for name, p in agent.named_parameters()}


def own_buffers(agent) -> dict:
    """One agent's buffers as a stack of one seed, {name: (1, ...)}: views of its own."""
    return {name: b.unsqueeze(0) for name, b in agent.named_buffers()}


def own_arrays(agent) -> dict:
    """One agent's parameters and buffers as numpy views {name: (1, ...)} (what `ActionSampler` reads)."""
    arrays = {name: p.detach().numpy()[None] for name, p in agent.named_parameters()}
    return arrays | {name: b.numpy()[None] for name, b in agent.named_buffers()}


def linear(x, weight, bias):
    """x (B, T, in) @ W(B, out, in)ᵀ + b (B, out), seed by seed.

    A one-output layer is a sum over the inputs: a batched matrix-vector product's
    kernel (and so its rounding) differs between one seed and several."""
    if weight.shape[1] == 1:
        return (x * weight).sum(-1, keepdim=True) + bias.unsqueeze(1)
    return torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))


def forward(module: nn.Module, prefix: str, x, params):
    """`module` (an `mlp`, a Linear, or a Sequential of them) applied seed by seed with stacked `params`."""
    if isinstance(module, nn.Sequential):
        for index, child in enumerate(module):
            x = forward(child, f"{prefix}{index}.", x, params)
        return x
    if isinstance(module, nn.Linear):
        return linear(x, params[prefix + "weight"], params[prefix + "bias"])
    return module(x)


def forward_numpy(module: nn.Module, prefix: str, x: np.ndarray, arrays) -> np.ndarray:
    """`forward` for one step of every seed, x (B, in), in numpy on the same memory."""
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
    raise ValueError(f"pgmj's agents run Linear, ReLU and Tanh layers, not {type(module).__name__}")


def sigmoid_policies(theta: np.ndarray, observations: np.ndarray) -> tuple:
    """(σ(θᵀs), θᵀs) of every seed (theta (B, n)): `pgmj.agents.linear.sigmoid_policy`, batched."""
    logits = (theta * observations).sum(-1)
    with np.errstate(over="ignore"):  # exp(−θᵀs) → inf past θᵀs ≈ −709: σ = 1/(1 + inf) = 0, as torch.sigmoid gives
        return 1 / (1 + np.exp(-logits)), logits


class ActionSampler:
    """Every seed's action in one numpy pass, from `arrays` {name: (B, ...)} of one agent architecture."""

    def __init__(self, agent, arrays):
        self.arrays = arrays
        self.linear_policy = not hasattr(agent, "head")
        self.as_written = getattr(agent, "as_written", False)
        if not self.linear_policy:
            self.trunk, self.prefix = agent.policy_trunk()
            self.head = agent.head
            self.discrete = agent.head.discrete

    @property
    def noise_shape(self) -> tuple:
        """The per-step random numbers one seed draws: one uniform, or one normal per action dimension."""
        if self.linear_policy or self.discrete:
            return ()
        return (int(np.prod(self.head.shape)),)

    def draw(self, rng: np.random.Generator, steps: int) -> np.ndarray:
        """`steps` steps of one seed's noise from its own generator."""
        return rng.random(steps) if self.noise_shape == () else rng.standard_normal((steps,) + self.noise_shape)

    def act(self, observations: np.ndarray, noise: np.ndarray | None):
        """(env actions, the actions as the score function sees them (B,) or (B, k), finite (B,) bool).
        `noise` None: the greedy actions."""
        arrays = self.arrays
        if "obs_mean" in arrays:  # the agent normalises what it sees (PPO's normalise_observations)
            observations = normalised_observations(observations, arrays["obs_mean"], arrays["obs_var"])
        if self.linear_policy:
            theta = arrays["theta"]
            if self.as_written:  # the listing: a = 1 if σ(θᵀs) ≥ 0.5, in float64, greedy or not
                pi, _ = sigmoid_policies(theta, observations.astype(np.float64))
                actions = (pi >= 0.5).astype(np.int64)
                return actions, actions.astype(np.float32), np.isfinite(pi)
            pi, logits = sigmoid_policies(theta, observations)
            actions = (pi >= 0.5 if noise is None else noise < pi).astype(np.int64)
            return actions, actions.astype(np.float32), np.isfinite(logits)
        features = forward_numpy(self.trunk, self.prefix, observations, arrays)
        if self.discrete:
            logits = forward_numpy(self.head.logits, "head.logits.", features, arrays)
            finite = np.isfinite(logits).all(1)
            if noise is None:
                actions = logits.argmax(1)
            else:
                shifted = np.exp(logits - logits.max(1, keepdims=True))
                cdf = np.cumsum(shifted, 1)
                actions = (cdf[:, :-1] < noise[:, None] * cdf[:, -1:]).sum(1)
            return actions, actions, finite
        mean = forward_numpy(self.head.mean, "head.mean.", features, arrays)
        std = np.exp(arrays["head.log_std"])
        finite = np.isfinite(mean).all(1) & np.isfinite(std).all(1)
        u = mean if noise is None else (mean + std * noise).astype(np.float32)
        return [self.head.to_env_action(row) for row in u], u, finite


def act_alone(agent, observation, greedy: bool):
    """An agent's own ``act``: `ActionSampler` with one seed, its noise drawn from torch's generator (which
    the run's seed seeded). Returns (env action, the action as a tensor); `PolicyDiverged` if not finite."""
    sampler = ActionSampler(agent, own_arrays(agent))
    noise = None
    if not greedy and not sampler.as_written:
        noise = (torch.rand(1, dtype=torch.float64) if sampler.noise_shape == () else
                 torch.randn((1,) + sampler.noise_shape, dtype=torch.float64)).numpy()
    env_actions, actions, finite = sampler.act(np.asarray(observation, dtype=np.float32)[None], noise)
    if not finite[0]:
        raise PolicyDiverged("its outputs are not finite")
    action = actions[0]
    return (int(env_actions[0]) if np.ndim(env_actions[0]) == 0 else env_actions[0]), torch.as_tensor(action)


def greedy_actor(agent):
    """``act(observation vector) -> env action``: the agent's greedy action, its `ActionSampler` built once (a
    fixed policy's; the evaluations' inner loop). `PolicyDiverged` if not finite."""
    sampler = ActionSampler(agent, own_arrays(agent))

    def act(observation):
        env_actions, _, finite = sampler.act(np.asarray(observation, dtype=np.float32)[None], None)
        if not finite[0]:
            raise PolicyDiverged("its outputs are not finite")
        return int(env_actions[0]) if np.ndim(env_actions[0]) == 0 else env_actions[0]

    return act


def diverged_seeds(finite: np.ndarray, what: str) -> dict:
    """{seed index: PolicyDiverged} for the seeds whose `what` are not finite."""
    return {int(i): PolicyDiverged(f"its {what} are not finite") for i in np.flatnonzero(~finite)}
