"""A saved policy's greedy action in numpy: one observation through the weights without torch's per-call
dispatch, for evaluation's inner loop (`pgmj.training.evaluation.greedy_returns`).

The forward is `pgmj.training.lockstep.nets.forward_numpy` with one lane: the same layers and the
same float32 weights as the agent's own ``act(observation, greedy=True)``, whose action it returns:

| policy                           | greedy action                                   |
|----------------------------------|-------------------------------------------------|
| categorical head                 | argmax of the logits (the first, on a tie)      |
| Gaussian head                    | the mean, mapped onto the action box            |
| linear-reinforce (right)         | 1 where σ(θᵀs) ≥ 0.5                            |
| linear-reinforce (as written)    | the listing's own float64 rule                  |

A test steps whole episodes with both: the discrete actions are equal, the Gaussian's means equal to
float32 rounding (numpy's matmul and torch's sum in different orders: ~1 ulp, so a continuous
evaluation can drift from ``act``'s by rounding). Non-finite outputs raise `PolicyDiverged`, as
``act`` does.
"""

import numpy as np
import torch

from pgmj.agents.linear import sigmoid_policy
from pgmj.agents.policies import CategoricalHead, PolicyDiverged
from pgmj.training.lockstep.nets import actor_trunk, forward_numpy


class GreedyActor:
    """``actor(vector)``: the greedy env action of `agent` for one float32 observation vector."""

    def __init__(self, agent):
        self.arrays = {name: p.detach().numpy()[None] for name, p in agent.named_parameters()}
        self.linear_policy = not hasattr(agent, "head")
        self.as_written = getattr(agent, "as_written", False)
        if not self.linear_policy:
            self.trunk, self.prefix = actor_trunk(agent)
            self.head = agent.head
            self.discrete = isinstance(agent.head, CategoricalHead)

    @classmethod
    def of(cls, agent):
        """A GreedyActor for `agent`, or None when its layers are not ones `forward_numpy` runs."""
        if hasattr(agent, "head"):
            trunk, _ = actor_trunk(agent)
            if any(not isinstance(m, (torch.nn.Linear, torch.nn.ReLU, torch.nn.Tanh))
                   for m in trunk.modules() if not isinstance(m, torch.nn.Sequential)):
                return None
        return cls(agent)

    def __call__(self, vector: np.ndarray):
        arrays = self.arrays
        if self.linear_policy:
            if self.as_written:
                pi = sigmoid_policy(arrays["theta"][0], np.asarray(vector, dtype=np.float64))
                if not np.isfinite(pi):
                    raise PolicyDiverged("its outputs are not finite")
                return 1 if pi >= 0.5 else 0
            logit = np.float32((arrays["theta"][0] * vector).sum())
            if not np.isfinite(logit):
                raise PolicyDiverged("its outputs are not finite")
            return int(np.float32(1) / (np.float32(1) + np.exp(-logit)) >= 0.5)
        features = forward_numpy(self.trunk, self.prefix, vector[None], arrays)
        if self.discrete:
            logits = forward_numpy(self.head.logits, "head.logits.", features, arrays)[0]
            if not np.isfinite(logits).all():
                raise PolicyDiverged("its outputs are not finite")
            return int(np.argmax(logits))
        mean = forward_numpy(self.head.mean, "head.mean.", features, arrays)[0]
        if not (np.isfinite(mean).all() and np.isfinite(arrays["head.log_std"]).all()):
            raise PolicyDiverged("its outputs are not finite")
        return self.head.to_env_action(torch.from_numpy(mean))
