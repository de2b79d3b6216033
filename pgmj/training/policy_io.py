"""Policy files: `load_policy` (a run folder, a policy.pt or a checkpoint.pt) and the checks that a saved
file fits the agent it is loaded into, each failure one sentence (ValueError)."""

import dataclasses
from pathlib import Path

from pgmj.agents import make_agent
from pgmj.agents.policies import observation_vector, spec_from_dict
from pgmj.training.config import TrainConfig
from pgmj.training.files import load_pgmj_file

# ---------------------------------------------------------------------------------------------------------------------
# Policies: load_policy
# ---------------------------------------------------------------------------------------------------------------------

class Policy:
    """A trained agent's policy: `act(observation, greedy=True)` gives an action valid for `task`'s spec."""

    def __init__(self, agent, config: dict, observation_size: int, action_spec):
        self.agent = agent
        self.config = config
        self.task = config["task"]
        self.observation_size = observation_size
        self.action_spec = action_spec

    def act(self, observation, greedy: bool = True):
        action, _ = self.agent.act(self.vector(observation), greedy=greedy)
        return action

    def vector(self, observation):
        """`observation` as the flat float32 vector the agent reads, or ValueError if it has the wrong size."""
        vector = observation_vector(observation)
        if vector.shape != (self.observation_size,):
            raise ValueError(f"the policy expects {self.observation_size} observation values, got {vector.size}")
        return vector


def policy_file(path) -> Path:
    path = Path(path)
    return path / "policy.pt" if path.is_dir() else path


POLICY_KEYS = ("agent", "config", "observation_size", "action_spec")
CHECKPOINT_KEYS = POLICY_KEYS + ("optimizer", "torch_rng", "metrics", "running_reward", "solved_at", "wall_time",
                                 "finished")


def require_keys(saved: dict, keys, path):
    missing = [key for key in keys if key not in saved]
    if missing:
        raise ValueError(f"{path} lacks {', '.join(missing)}: it is not a complete pgmj file")


def load_agent_state(agent, state, path, what="agent"):
    """agent.load_state_dict, with one sentence for missing, unexpected or misshapen weights."""
    try:
        agent.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError, KeyError) as error:
        detail = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ValueError(f"{path}: the saved weights do not fit this {what} ({detail.rstrip('.:')})") from None


def agent_from_file(path):
    path = policy_file(path)
    saved = load_pgmj_file(path, "pgmj-policy|pgmj-checkpoint")
    require_keys(saved, POLICY_KEYS, path)
    try:
        config = TrainConfig(**saved["config"])
        action_spec = spec_from_dict(saved["action_spec"])
        observation_size = int(saved["observation_size"])
    except (TypeError, KeyError, ValueError) as error:
        raise ValueError(f"{path} holds an invalid run configuration ({error})") from None
    agent = make_agent(config.agent, config.agent_config, observation_size, action_spec)
    load_agent_state(agent, saved["agent"], path, f"{config.agent}:{config.preset} agent")
    return agent, saved, config


def load_policy(path) -> Policy:
    """The policy in a run folder, a policy.pt or a checkpoint.pt."""
    agent, saved, config = agent_from_file(path)
    return Policy(agent, dataclasses.asdict(config), int(saved["observation_size"]),
                  spec_from_dict(saved["action_spec"]))
