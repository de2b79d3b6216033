"""A saved policy's greedy action in numpy: one observation through the weights without torch's per-call
dispatch, for evaluation's inner loop (`pgmj.training.evaluation.greedy_returns`).

It is lockstep's `pgmj.training.lockstep.nets.Actor.greedy` with one lane: the same layers and the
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

import types

import numpy as np

from pgmj.agents.policies import PolicyDiverged
from pgmj.training.lockstep.nets import NUMPY_LAYERS, Actor, actor_trunk


class GreedyActor:
    """``actor(vector)``: the greedy env action of `agent` for one float32 observation vector."""

    def __init__(self, agent):
        arrays = {name: p.detach().numpy()[None] for name, p in agent.named_parameters()}  # one lane
        self.actor = Actor(types.SimpleNamespace(agents=[agent], arrays=arrays))

    @classmethod
    def of(cls, agent):
        """A GreedyActor for `agent`, or None when its layers are not all ones `forward_numpy` runs."""
        if hasattr(agent, "head") and not all(isinstance(m, NUMPY_LAYERS) for m in actor_trunk(agent)[0].modules()):
            return None
        return cls(agent)

    def __call__(self, vector: np.ndarray):
        actions, finite = self.actor.greedy(vector[None])
        if not finite[0]:
            raise PolicyDiverged("its outputs are not finite")
        return actions[0]
