"""pgmj's agents, one algorithm a file, loaded by name; ``NAME:PRESET`` picks a preset.

| name               | file            | algorithm                                                   | presets (default first)   |
|--------------------|-----------------|-------------------------------------------------------------|---------------------------|
| `reinforce`        | reinforce.py    | Monte-Carlo policy gradient, MLP softmax/Gaussian policy    | baseline, paper           |
| `actor-critic`     | actor_critic.py | advantage actor-critic: A2C (GAE, one step a segment); the  | tuned, paper              |
|                    |                 | seed's Keras example exactly (`paper`)                      |                           |
| `ppo`              | ppo.py          | proximal policy optimisation, clipped surrogate, GAE; the   | default, race             |
|                    |                 | race's is CleanRL's ppo_continuous_action.py (`race`)       |                           |
| `linear-reinforce` | linear.py       | the paper's σ(θᵀs) policy, 4 weights: REINFORCE done right, | right, as-written         |
|                    |                 | or the seed's numpy listing as written                      |                           |

Every agent is a `torch.nn.Module` with class attributes ``Config`` (its
hyper-parameter dataclass, `pgmj.agents.hyper`), ``PRESETS`` and
``DEFAULT_PRESET``, built as ``Agent(config, observation_size, action_spec)``
with an ``optimizer`` (None when it has none), ``update_every`` (steps; 0 = at
the end of each episode), ``LOSS_NAMES``, ``act(observation, greedy) ->
(env_action, action_tensor)`` and ``update(batch) -> {loss name: value}``.
"""

from pgmj.agents.actor_critic import ActorCritic
from pgmj.agents.hyper import resolve
from pgmj.agents.linear import LinearReinforce
from pgmj.agents.ppo import PPO
from pgmj.agents.reinforce import Reinforce

AGENTS = {agent.name: agent for agent in (Reinforce, ActorCritic, PPO, LinearReinforce)}


def agent_class(name: str):
    if name not in AGENTS:
        raise ValueError(f"unknown agent {name!r}; valid agents: {', '.join(AGENTS)}")
    return AGENTS[name]


def make_agent(name: str, config, observation_size: int, action_spec):
    """Agent `name` with its Config `config`, for a task's observation size and action spec."""
    return agent_class(name)(config, observation_size, action_spec)


__all__ = ["AGENTS", "agent_class", "make_agent", "resolve"]
