"""Policy files: `load_policy` (a run folder, a policy.pt or a checkpoint.pt) and the checks that a saved
file fits the agent it is loaded into, each failure one sentence (ValueError)."""

import dataclasses
import math
from pathlib import Path

import torch

from pgmj.agents import make_agent
from pgmj.agents.policies import observation_vector, spec_from_dict
from pgmj.training.config import TrainConfig, fingerprint, identity_differences, without_engine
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
        self._greedy = None  # the greedy actor, its sampler built at the first greedy act (the weights are fixed)

    def act(self, observation, greedy: bool = True):
        """The env action for `observation`: greedy (argmax, or the Gaussian's mean) through a sampler built once
        (`pgmj.agents.stacked.greedy_actor`), or sampled from the agent's own generator."""
        if greedy:
            if self._greedy is None:
                from pgmj.agents.stacked import greedy_actor

                self._greedy = greedy_actor(self.agent)
            return self._greedy(self.vector(observation))
        action, _ = self.agent.act(self.vector(observation), greedy=False)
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


def non_finite_parameter(module) -> str | None:
    """The name of `module`'s first parameter with a NaN or an infinity in it, or None."""
    for name, parameter in module.named_parameters():
        if not bool(torch.isfinite(parameter).all()):
            return name
    return None


def load_agent_state(agent, state, path, what="agent"):
    """agent.load_state_dict, with one sentence for missing, unexpected, misshapen or non-finite weights."""
    try:
        agent.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError, KeyError, ValueError) as error:
        detail = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise ValueError(f"{path}: the saved weights do not fit this {what} ({detail.rstrip('.:')})") from None
    broken = non_finite_parameter(agent)
    if broken is not None:
        raise ValueError(f"{path}: the saved weights {broken} are not finite, so no policy can go on from them; "
                         "start the run again in a new folder")


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def check_checkpoint(checkpoint: dict, config, columns, path):
    """That `checkpoint` (its keys checked by `require_keys`) is run `config`'s and that its entries have their
    types: one sentence otherwise (a foreign checkpoint, an optimiser or metrics of the wrong type, ...).
    `columns`: metrics.csv's columns for this agent, the length of each metrics row."""
    stored, current = checkpoint["config"], dataclasses.asdict(config)
    if not isinstance(stored, dict):
        raise ValueError(f"{path} holds no run configuration: it is not a complete pgmj checkpoint")
    stored = without_engine(stored, path)
    differences = identity_differences(stored, current)
    if differences or checkpoint.get("fingerprint", fingerprint(stored)) != fingerprint(current):
        raise ValueError(f"{path} belongs to another run ({'; '.join(differences) or 'its fingerprint differs'}); "
                         f"move it away to start this run afresh, or resume the run it belongs to")
    rows = checkpoint["metrics"]
    if not isinstance(rows, list) or any(not isinstance(row, (list, tuple)) for row in rows):
        raise ValueError(f"{path}: its metrics are not a list of rows")
    for index, row in enumerate(rows):
        if len(row) != len(columns) or not all(map(_is_number, row)) or row[0] != index + 1:
            raise ValueError(f"{path}: its metrics row {index + 1} is not {len(columns)} finite numbers "
                             f"({', '.join(columns)}) of episode {index + 1}")
    for key, valid, what in (("running_reward", _is_number, "a finite number"),
                             ("wall_time", lambda v: _is_number(v) and v >= 0, "a non-negative number"),
                             ("finished", lambda v: isinstance(v, bool), "true or false"),
                             ("solved_at", lambda v: v is None or (isinstance(v, int) and not isinstance(v, bool)
                                                                   and 1 <= v <= len(rows)),
                              f"none or an episode from 1 to {len(rows)}"),
                             ("optimizer", lambda v: isinstance(v, dict), "a mapping (the optimiser's state)"),
                             ("torch_rng", lambda v: isinstance(v, torch.Tensor) and v.dtype == torch.uint8,
                              "a byte tensor (torch's random state)")):
        if not valid(checkpoint[key]):
            raise ValueError(f"{path}: its {key} is not {what}, got {type(checkpoint[key]).__name__}")


def agent_from_file(path):
    path = policy_file(path)
    saved = load_pgmj_file(path, "pgmj-policy|pgmj-checkpoint")
    require_keys(saved, POLICY_KEYS, path)
    try:
        # a policy's weights act the same whichever engine (before issue 23) trained them
        config = TrainConfig(**{k: v for k, v in saved["config"].items() if k != "engine"})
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
