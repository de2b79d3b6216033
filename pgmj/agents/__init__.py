"""pgmj's agents, one algorithm a file, loaded by name.

| name               | file              | algorithm                                              |
|--------------------|-------------------|--------------------------------------------------------|
| `reinforce`        | reinforce.py      | Monte-Carlo policy gradient, MLP softmax/Gaussian      |
| `actor-critic`     | actor_critic.py   | advantage actor-critic (the paper's Keras preset, GAE) |
| `linear-reinforce` | linear.py         | the paper's σ(θᵀs) policy with 4 weights, done right   |

Every agent is a `torch.nn.Module` built as ``Agent(config, observation_size,
action_spec)`` with an ``optimizer``, ``update_every`` (steps; 0 = at the end
of each episode), ``LOSS_NAMES``, ``act(observation, greedy) -> (env_action,
action_tensor)`` and ``update(batch) -> {loss name: value}``.
"""

from pgmj.agents.actor_critic import ActorCritic
from pgmj.agents.linear import LinearReinforce
from pgmj.agents.reinforce import Reinforce

AGENTS = {"reinforce": Reinforce, "actor-critic": ActorCritic, "linear-reinforce": LinearReinforce}


def agent_class(name: str):
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; valid agents: {', '.join(AGENTS)}")
    return AGENTS[name]


def make_agent(config, observation_size: int, action_spec):
    return agent_class(config.agent)(config, observation_size, action_spec)
